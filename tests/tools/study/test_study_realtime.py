"""Timing extraction of ``brake-study --realtime`` on synthetic logs with closed-form timing.

The logs are written with python-can's candump writer (send/receive flags included) and read
back through :func:`tools.study.realtime_timing.read_records`, as the real run does.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from tests.helpers.cli import usage_error_lines
from tests.helpers.loop_logs import Entry, LoopDelays, add_sample, wheel_speed, write_log
from tests.process.real_car import CAR_FLAGS
from tools.common.records import ABSENT, RESULTS_MAX_BYTES
from tools.common.stop import Stop
from tools.study import cli as study
from tools.study import realtime as study_realtime
from tools.study import realtime_output, report_realtime
from tools.study.realtime_cases import DEFAULT_CASES, case_head, on_car, parse_cases
from tools.study.realtime_output import splice_section
from tools.study.realtime_timing import (
    Record,
    match_delays,
    period_jitter,
    read_records,
    response_latencies,
    send_lateness,
    stop_windows,
    timing_of_window,
)
from tools.study.realtime_twin import measured_profile, twin_configs
from vbus.input_file import NOT_REGULAR
from vbus.presets import profile_from_dict

MS = 1_000_000
T = 10 * MS
BASE_NS = 1_000 * 1_000_000_000  # 1000 s: a candump stamp keeps every microsecond exactly
N = 20
SKIPPED = 7  # the sender skips this slot
LOST = 12  # this sample never reaches the ECU
WS_DELAY, ECU_LAT, CMD_DELAY = MS // 2, MS // 5, MS // 10
DELAYS = LoopDelays(WS_DELAY, ECU_LAT, CMD_DELAY)


def _ws(codec: Codec, k: int) -> Frame:
    return wheel_speed(codec, k, float(k), 20.0)


def _send_time(k: int) -> int:
    return BASE_NS + k * T + (k % 2) * MS  # odd samples 1 ms late: gaps 11, 9, 11, ...


@pytest.fixture
def logs(tmp_path: Path) -> tuple[list[Record], list[Record]]:
    codec = Codec()
    plant: list[Entry] = []
    ecu: list[Entry] = []
    for k in range(N):
        if k == SKIPPED:
            continue
        add_sample(plant, ecu, codec, _send_time(k), _ws(codec, k), k, DELAYS, lost=k == LOST)
    write_log(tmp_path / "plant.log", plant)
    write_log(tmp_path / "ecu.log", ecu)
    return read_records(tmp_path / "plant.log", codec), read_records(tmp_path / "ecu.log", codec)


def test_the_log_round_trip_keeps_directions_and_stamps(
    logs: tuple[list[Record], list[Record]],
) -> None:
    plant, ecu = logs
    sent = [r for r in plant if r.name == "WHEEL_SPEED"]
    assert all(not r.is_rx for r in sent) and len(sent) == N - 1
    assert [r.t_ns for r in sent][:3] == [_send_time(0), _send_time(1), _send_time(2)]
    assert all(r.is_rx for r in ecu if r.name == "WHEEL_SPEED")


def test_period_jitter_of_alternating_gaps_and_one_skipped_slot() -> None:
    times = [_send_time(k) for k in range(N) if k != SKIPPED]
    out = period_jitter(times, T)
    # 18 gaps: 17 of 11 or 9 ms (|gap - T| = 1 ms) and the 20 ms one across the skipped slot.
    assert out.gaps == N - 2
    assert out.jitter.p50_s == pytest.approx(1e-3)
    assert out.late == 1
    assert out.period_s in (pytest.approx(9e-3), pytest.approx(11e-3))


def test_send_lateness_against_the_grid() -> None:
    times = [_send_time(k) for k in range(N) if k != SKIPPED]
    late, skipped = send_lateness(times, T)
    assert skipped == 1
    assert late == [(k % 2) * MS for k in range(N) if k != SKIPPED]


def test_delays_latencies_and_losses_in_closed_form(
    logs: tuple[list[Record], list[Record]],
) -> None:
    plant, ecu = logs
    ws_tx = [r for r in plant if r.name == "WHEEL_SPEED"]
    ws_rx = [r for r in ecu if r.name == "WHEEL_SPEED"]
    delays, lost = match_delays(ws_tx, ws_rx)
    assert delays == [WS_DELAY] * (N - 2)
    assert [ws_tx[i].t_ns for i in lost] == [_send_time(LOST)]
    cmd_tx = [r.t_ns for r in ecu if r.name != "WHEEL_SPEED"]
    lat, unanswered = response_latencies([r.t_ns for r in ws_rx], cmd_tx)
    assert lat == [ECU_LAT] * (N - 2) and unanswered == 0

    window = timing_of_window(plant, ecu, BASE_NS, _send_time(N - 1), T)
    w = window.timing
    assert (w.ws_sent_n, w.ws_lost, w.ws_skipped) == (N - 1, 1, 1)
    assert (w.cmd_sent_n, w.cmd_lost) == (N - 2, 0)
    assert w.ws_delay.p50_s == pytest.approx(WS_DELAY / 1e9)
    assert w.ws_delay.p99_s == pytest.approx(WS_DELAY / 1e9)
    assert w.ecu_latency.p50_s == pytest.approx(ECU_LAT / 1e9)
    assert w.cmd_delay.p50_s == pytest.approx(CMD_DELAY / 1e9)
    loop = (WS_DELAY + ECU_LAT + CMD_DELAY) / 1e9
    assert w.loop_latency.p50_s == pytest.approx(loop)
    assert w.loop_latency.n == N - 2  # the lost sample has no answer
    assert w.late_commands == 0
    # At the ECU the lost sample and the skipped slot each make one 2 T gap.
    assert w.ws_received.late == 2
    assert w.unanswered_samples == 0
    # The percentiles are those of the samples the case pools over its stops.
    assert window.samples_ns["ws_delay"] == delays
    assert window.samples_ns["ecu_latency"] == lat


def test_the_profile_of_measured_timing_is_a_valid_vbus_profile() -> None:
    def p(p50_ms: float, p99_ms: float) -> dict[str, float | int]:
        return {"n": 100, "p50_s": p50_ms / 1e3, "p99_s": p99_ms / 1e3}

    pooled = {
        "ws_sent_period_s": 0.0100004, "ws_sent_n": 98, "ws_skipped": 2, "ws_lost": 1,
        "cmd_sent_n": 97, "cmd_lost": 0, "ws_lateness": p(0.05, 2.05), "ws_delay": p(0.1, 0.6),
        "ecu_latency": p(0.3, 1.3), "cmd_delay": p(0.02, 0.12),
        "twin_jitter_quantiles_ns": {"WHEEL_SPEED": [0, 0, 30_000, 2_500_000],
                                     "BRAKE_PRESSURE_CMD": [0, 0, 0]},
    }  # fmt: skip
    data = measured_profile(pooled, "sim-measured-x", seed=3)
    ws = data["messages"]["WHEEL_SPEED"]
    assert ws["period_ns"] == 10_000_000  # rounded to the microsecond
    assert ws["latency_ns"] == 150_000  # p50 lateness + p50 delay
    assert ws["jitter"] == {"kind": "empirical", "quantiles_ns": [0, 0, 30_000, 2_500_000]}
    assert ws["drop"] == pytest.approx(1 / 98)  # lost on the bus over sent; skipped slots not
    cmd = data["messages"]["BRAKE_PRESSURE_CMD"]
    assert cmd["latency_ns"] == 20_000 and "jitter" not in cmd  # an all-zero table: no jitter
    assert data["ecu"]["processing_ns"] == 300_000
    profile = profile_from_dict(data, name="sim-measured-x")
    assert profile.message("WHEEL_SPEED").period_ns == 10_000_000
    assert profile.message("WHEEL_SPEED").jitter.bound_ns == 2_500_000


def test_stop_windows_split_on_a_pause_and_on_distance_falling() -> None:
    codec = Codec()

    def ps(t_ns: int, distance: float) -> Record:
        frame = codec.encode("PLANT_STATE", {"TrueSlip": 0.1, "BrakeTorque": 500,
                                             "Distance": distance, "RoadMu": 0.85,
                                             "TrueVehicleSpeed": 10.0})  # fmt: skip
        return Record(t_ns, "PLANT_STATE", False, frame.data)

    recs = [ps(k * T, k * 0.1) for k in range(5)]
    recs += [ps(10 * T + k * T, 0.5 + k) for k in range(3)]  # 60 ms later: no gap, distance on
    recs += [ps(13 * T + k * T, k * 0.1) for k in range(4)]  # distance restarts: a new stop
    recs += [ps(2_000 * MS + k * T, k * 0.1) for k in range(2)]  # after a pause
    assert [len(w) for w in stop_windows(recs, codec)] == [8, 4, 2]


def test_parse_cases_defaults_and_errors() -> None:
    assert parse_cases(None) == list(DEFAULT_CASES)
    (case,) = parse_cases("fblpid:icy")
    assert (case.actuator, case.speed_kmh, case.tau_s) == ("fast", 40.0, 0.03)
    assert parse_cases("fbl:dry:table2:60")[0].tau_s == 0.3
    for bad in ("pid:dry", "fbl:wet", "fbl:dry:slow", "fbl:dry:fast:x", "fbl:dry:fast:2"):
        with pytest.raises(study_realtime.RealtimeError):
            parse_cases(bad)


@pytest.mark.parametrize(
    "text", ["fbl:dry,fbl:dry", "fbl:dry, fbl:dry:fast:80", "fbl:icy:fast:40,fbl:icy"]
)
def test_a_case_given_twice_is_refused(text: str) -> None:
    # Its rows would share one key, its logs one name (the second stop's overwriting the
    # first's), and the report would pool both cases' stops against each twin.
    with pytest.raises(study_realtime.RealtimeError, match=r"again .*give each once"):
        parse_cases(text)


def test_splice_section_replaces_an_earlier_real_bus_section() -> None:
    text = "# R\n\n## A\n\na\n\n## Real bus\n\nold\n\n## Z\n\nz\n"
    out = splice_section(text, "## Real bus\n\nnew\n")
    assert "old" not in out and "new" in out and out.index("## Z") > out.index("new")
    assert splice_section("# R\n", "## Real bus\n\nx\n").endswith("## Real bus\n\nx\n")


def test_a_bad_interface_is_one_line_and_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = study.main(["--realtime", "-i", "no_such_bus", "-c", "x", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert len(err) == 1 and err[0].startswith("brake-study: error: ") and "no_such_bus" in err[0]
    assert not (tmp_path / "results.json").exists()


def test_an_in_process_interface_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--realtime", "-i", "virtual", "-c", "x", "--out", str(tmp_path / "out")]
    assert "does not cross processes" in usage_error_lines(capsys, study.main, argv)[-1]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "flags"),
    [
        (["--cases", "fbl:dry"], "--cases"),
        (["--stops", "1"], "--stops"),
        (
            ["--wheel-sensor", "tone-wheel", "--hydraulics", "valves"],
            "--wheel-sensor, --hydraulics",
        ),
        (["-i", "socketcan", "-c", "vcan0"], "-i/--interface, -c/--channel"),
        (["-b", "500000"], "-b/--bitrate"),
        (["--bus-config", "can.ini"], "--bus-config"),
        (["--realtime", "--quick"], "--quick"),
        (["--realtime", "--config", "x.json"], "--config"),
        (["--realtime", "--workers", "1"], "--workers"),
        (["--realtime", "--no-figures"], "--no-figures"),
    ],
)
def test_flags_of_the_other_mode_are_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], flags: str
) -> None:
    """A flag that would do nothing in this mode is a usage error, before anything runs."""
    out = tmp_path / "out"
    err = usage_error_lines(capsys, study.main, [*argv, "--out", str(out)])
    mode = "not with --realtime" if "--realtime" in argv else "only with --realtime"
    assert err[-1] == f"brake-study: error: {flags}: {mode}"
    assert not out.exists()


def test_the_shared_bus_flags_reach_the_ecu_and_plant_processes() -> None:
    args = study.build_parser().parse_args(
        ["--realtime", "-i", "pcan", "-c", "PCAN_USBBUS1", "-b", "500000", "--bus-config", "f.ini"]
    )
    flags = study_realtime.bus_flags(args)
    assert flags == ["-i", "pcan", "-c", "PCAN_USBBUS1", "-b", "500000", "--bus-config", "f.ini"]
    # Both CLIs take exactly these flags (vbus.cli_common.add_bus_arguments).
    from tools.nodes import ecu_cli, plant_cli

    for cli in (ecu_cli, plant_cli):
        parsed = cli.build_parser().parse_args(flags)
        assert (parsed.interface, parsed.channel, parsed.bitrate, parsed.bus_config) == (
            "pcan",
            "PCAN_USBBUS1",
            500000,
            "f.ini",
        )
    assert study_realtime.bus_flags(study.build_parser().parse_args(["--realtime"])) == []


def _car_cases(argv: list[str]) -> list[Stop]:
    args = study.build_parser().parse_args(["--realtime", "--cases", "fbl:dry,fblpid:icy", *argv])
    return on_car(parse_cases(args.cases), args.wheel_sensor, args.vehicle_speed, args.hydraulics)


@pytest.mark.parametrize("argv", [[], CAR_FLAGS, ["--vehicle-speed", "estimated"]])
def test_the_car_flags_reach_both_processes_and_the_twin_alike(
    tmp_path: Path, argv: list[str]
) -> None:
    """What brake-plant and brake-ecu parse from their argv is what the twin's plant and ECU
    are configured with, for every case; a flag not given keeps the ideal car's value."""
    from tools.nodes import ecu_cli, plant_cli

    given = dict(zip(argv[::2], argv[1::2], strict=True))
    expected = {
        "wheel_sensor": given.get("--wheel-sensor", "ideal"),
        "vehicle_speed": given.get("--vehicle-speed", "measured"),
        "hydraulics": given.get("--hydraulics", "lag"),
    }
    for case in _car_cases(argv):
        paths = study_realtime.case_paths(case, tmp_path)
        ecu_cmd, plant_cmd = study_realtime.case_commands(case, [], 2, paths, python="py")
        assert ecu_cmd[:3] == ["py", "-m", "ecu"] and plant_cmd[:3] == ["py", "-m", "plant"]
        plant_args = plant_cli.build_parser().parse_args(plant_cmd[3:])
        ecu_args = ecu_cli.build_parser().parse_args(ecu_cmd[3:])
        plant_config, ecu_config = twin_configs(case, T)
        for name, value in expected.items():
            assert getattr(plant_args, name) == getattr(plant_config, name) == value
        assert ecu_args.vehicle_speed == ecu_config.vehicle_speed == expected["vehicle_speed"]
        # the row names the car only when it is not the ideal one; the ideal keys stay as before
        head = case_head(case, "realtime", "x")
        base = f"{case.controller}_{case.road}_tau0.03_{case.speed_kmh:g}kmh"
        if argv:
            assert head.real_car != ABSENT
            assert {k: getattr(head.real_car, k) for k in expected} == expected
            assert head.case.startswith(base + "_") and head.case == base + case.real_car_suffix
        else:
            assert head.real_car is ABSENT and head.case == base
            assert "real_car" not in head.to_json()
        # the report gives the lag's τ only where the lag runs
        label = report_realtime.case_label(head)
        assert ("τ=0.03 s" in label) == (expected["hydraulics"] == "lag"), label
        assert ("valves" in label) == (expected["hydraulics"] == "valves"), label


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--workers", "0"], "argument --workers: must be at least 1, got '0'"),
        (["--realtime", "--stops", "0"], "argument --stops: must be at least 1, got '0'"),
    ],
)
def test_a_count_out_of_range_is_an_argument_error(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    # As brake-jitter's --workers and brake-plant's --stops: argparse's usage, one line, exit 2.
    err = usage_error_lines(capsys, study.main, argv)
    assert err[-1] == f"brake-study: error: {message}"


HOSTILE_RESULTS = {
    "not JSON": ("{not json", "is not JSON"),
    "an array": ("[1, 2]", "is not a JSON object"),
    "runs not a list": ('{"runs": 3}', "'runs' is not a list of objects"),
    "a run not an object": ('{"runs": [1]}', "'runs' is not a list of objects"),
    "not UTF-8": (b"\xff\xfe{}", "is not UTF-8"),
    # More brackets than json's recursion allows: a RecursionError, not a ValueError.
    "nested too deeply": ("[" * 100_000 + "]" * 100_000, "is not JSON"),
}


@pytest.mark.parametrize("kind", ["fifo", "device", "huge"])
def test_a_results_json_that_is_no_file_to_read_whole_is_one_line_before_any_run(
    tmp_path: Path, kind: str
) -> None:
    # A FIFO would block the read for ever, a link to /dev/zero never end, a huge (sparse) file
    # be read whole: in a subprocess, its address space limited, a timeout guarding a hang.
    results = tmp_path / "results.json"
    if kind == "fifo":
        os.mkfifo(results)
    elif kind == "device":
        results.symlink_to("/dev/zero")
    else:
        with results.open("wb") as handle:
            handle.truncate(200 << 20)
    code = (
        "import resource, sys\n"
        "resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))\n"
        "from tools.study.cli import main\nsys.exit(main(sys.argv[1:]))"
    )
    argv = ["--realtime", "-i", "no_such_bus", "-c", "x", "--out", str(tmp_path)]
    done = subprocess.run(
        [sys.executable, "-c", code, *argv],
        capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL, check=False,
    )  # fmt: skip
    reason = f"larger than {RESULTS_MAX_BYTES >> 20} MiB" if kind == "huge" else NOT_REGULAR
    assert (done.returncode, done.stderr) == (
        1,
        f"brake-study: error: {results}: cannot read it ({reason})\n",
    )


def test_a_report_md_that_is_not_utf8_is_one_line_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The run's section is spliced into it after the last case: a traceback then, the report
    # unwritten, had it not been refused first.
    report = tmp_path / "report.md"
    report.write_bytes(b"# Study\n\xff\xfe\n")
    rc = study.main(["--realtime", "-i", "no_such_bus", "-c", "x", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert (rc, err) == (
        1,
        [f"brake-study: error: {report}: is not UTF-8: not a report; move it away"],
    )
    with pytest.raises(study_realtime.RealtimeError, match="is not UTF-8"):
        realtime_output.existing_report(report)


@pytest.mark.parametrize("case", sorted(HOSTILE_RESULTS))
def test_an_unusable_results_json_in_out_is_one_line_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    # It would be merged with the rows only after every real run: refused before the first.
    content, problem = HOSTILE_RESULTS[case]
    results = tmp_path / "results.json"
    if isinstance(content, bytes):
        results.write_bytes(content)
    else:
        results.write_text(content, encoding="utf-8")
    before = results.read_bytes()
    rc = study.main(["--realtime", "-i", "no_such_bus", "-c", "x", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1, err
    assert err[0].startswith(f"brake-study: error: {results}: ") and problem in err[0], err
    assert results.read_bytes() == before  # left as it was, for the user to look at
    with pytest.raises(study_realtime.RealtimeError, match=problem):
        realtime_output.merge_results(results, [], study_realtime.RealtimeMeta(
            interface="x", channel=None, stops_per_case=1, timeout_factor=1.0, seed=1,
            wall_time_s=0.0, cases=[]))  # fmt: skip
