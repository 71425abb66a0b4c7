"""``brake-jitter --target bus``: a run whose bus went away or whose log could not be written
is no measurement. Its row says why (``wall``), it does not pass its criteria, and the command
line ends with an ``error:`` line and exit code 1, as brake-ecu and brake-plant report these.

In-process runs on python-can's ``virtual`` bus with no ECU on it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import pytest

import tools.campaign.trace
import vbus.cli_common
from dbc.codec import Codec
from dbc.frame import Frame
from tests.helpers.buses import GoneAfter
from tools.campaign.cases import case_log_path, run_sim
from tools.campaign.criteria import evaluate, load_criteria
from tools.campaign.records import WallStats
from tools.jitter import cli as jitter
from tools.jitter.records import RUNNING
from vbus.wall import BUS_GONE

SMALL = ["--roads", "dry", "--speeds", "50", "--periods", "10", "--jitters", "0", "--faults", ""]
# No ECU on these buses: each case starts at once, with no standstill before it.
BUS = ["--target", "bus", "-i", "virtual", "--max-s", "0.2", "--no-figure",
       "--pause-s", "0", "--wait-ecu-s", "0"]  # fmt: skip


def _wall(**faults: object) -> WallStats:
    whole = WallStats(
        ticks=10, late_ticks=0, lateness_p50_ns=0, lateness_p99_ns=0,
        stop_reason="finished", stop_detail="", log_error=None, log_unwritten=0,
    )  # fmt: skip
    return dataclasses.replace(whole, **faults)


@pytest.mark.parametrize(
    "faults",
    [
        {"stop_reason": BUS_GONE, "stop_detail": "every receive failed for 2.0 s"},
        {"log_error": "[Errno 28] No space left on device", "log_unwritten": 7},
        {"trace_samples_beyond_limit": 1},
    ],
)
def test_a_run_that_lost_its_bus_or_its_log_does_not_pass(faults: dict[str, object]) -> None:
    (case,) = jitter.build_cases(jitter.build_parser().parse_args(SMALL))
    criteria = load_criteria(None)
    rec = run_sim(case)
    rec.wall = _wall()
    whole = evaluate(case, rec, criteria)
    assert whole.passed and "fail" not in dataclasses.astuple(whole.verdicts)
    rec.wall = _wall(**faults)
    broken = evaluate(case, rec, criteria)
    # The same figures and verdicts: only the run's fault keeps it from passing.
    assert broken.verdicts == whole.verdicts and broken.metrics == whole.metrics
    assert not broken.passed
    assert broken.wall == rec.wall and rec.wall.run_fault() is not None


def _errors(err: str) -> list[str]:
    return [line for line in err.splitlines() if "error:" in line]


def test_a_case_whose_log_failed_says_so_in_its_row_and_the_exit_code(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    template = str(tmp_path / "run.log")
    (case,) = jitter.build_cases(jitter.build_parser().parse_args([*SMALL, "--target", "bus"]))
    # /dev/full: every write that reaches the device fails with ENOSPC, as on a full disk.
    os.symlink("/dev/full", case_log_path(template, 0, case))
    out = tmp_path / "out"
    argv = [*SMALL, *BUS, "-c", "jitter-log-full", "--log", template, "--out", str(out)]
    rc = jitter.main(argv)
    err = capsys.readouterr().err
    assert rc == 1
    (row,) = json.loads((out / "results.json").read_text(encoding="utf-8"))["cases"]
    assert "No space left on device" in row["wall"]["log_error"]
    assert row["wall"]["log_unwritten"] > 0 and row["wall"]["stop_reason"] == "max duration"
    assert not row["passed"]
    (line,) = _errors(err)
    assert line.startswith(f"brake-jitter: error: --log {template}: 1 case(s) not logged whole")
    assert f"the first {case.key}: " in line and "No space left on device" in line


def test_a_bus_that_is_gone_ends_the_campaign_with_the_reason(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(vbus.cli_common, "open_bus_from_args", lambda _args: GoneAfter("g", 0.0))
    out = tmp_path / "out"
    # Two cases; the bus is gone in the first, so the second never runs. --max-s is above the
    # 2 s the runner waits before it calls the bus gone.
    argv = [*SMALL[:-3], "0,5", *SMALL[-2:], *BUS, "--max-s", "30", "--out", str(out)]
    rc = jitter.main(argv)
    err = capsys.readouterr().err
    assert rc == 1
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert (doc["cases_requested"], doc["cases_run"], doc["stopped_by"]) == (2, 1, BUS_GONE)
    (row,) = doc["cases"]
    assert row["wall"]["stop_reason"] == BUS_GONE and not row["passed"]
    assert row["wall"]["stop_detail"].startswith("every receive failed for 2.0 s")
    (line,) = _errors(err)
    assert line.startswith("brake-jitter: error: bus gone: every receive failed for 2.0 s")


def test_a_bus_campaign_killed_mid_run_leaves_every_finished_case(tmp_path: Path) -> None:
    # results.json is saved as cases finish: a SIGKILL (the OOM killer, a closed laptop lid's
    # power cut) at any point of a campaign of hours loses none of the finished rows.
    out = tmp_path / "out"
    speeds = ",".join(str(v) for v in range(40, 140, 10))  # 10 cases of --max-s 0.5 s each
    argv = [*SMALL[:2], "--speeds", speeds, *SMALL[4:], *BUS, "--max-s", "0.5"]
    child = subprocess.Popen(
        [sys.executable, "-m", "tools.jitter", *argv, "-c", "jitter-kill", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=Path(__file__).resolve().parents[3],
    )
    results = out / "results.json"
    try:
        deadline = time.monotonic() + 120
        while not results.exists() and child.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        child.kill()
    finally:
        child.wait(timeout=30)
    doc = json.loads(results.read_text(encoding="utf-8"))  # whole: replaced atomically
    assert doc["cases_requested"] == 10
    assert 1 <= doc["cases_run"] == len(doc["cases"]) < 10
    assert doc["stopped_by"] == RUNNING
    assert doc["cases"][0]["key"] == "bus_dry_40kmh_T10_J0"


def _bad_crc(frame: Frame) -> Frame:
    """The frame with its E2E CRC byte flipped: what a DUT of another DBC or data id sends."""
    data = bytearray(frame.data)
    data[0] ^= 0xFF
    return Frame(frame.arbitration_id, bytes(data))


def _failed_beside_a_dut(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    channel: str,
    period_s: float,
    frame_at: Callable[[int], Frame],
    *argv: str,
    in_which: str,
) -> tuple[dict[str, Any], str]:
    """One bus case with a DUT on ``channel`` sending ``frame_at(k)`` every ``period_s``, which
    brake-jitter must fail (exit 1) and name in one warning, ``1 case(s) in which <in_which>,
    the first <key>: <detail>``: the case's row of results.json, and the detail."""
    done = threading.Event()

    def dut() -> None:
        with can.Bus(interface="virtual", channel=channel) as bus:
            k = 0
            while not done.wait(period_s):
                frame = frame_at(k)
                bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                                     is_extended_id=False))  # fmt: skip
                k += 1

    sender = threading.Thread(target=dut, daemon=True)
    sender.start()
    out = tmp_path / "out"
    try:
        rc = jitter.main([*SMALL, *BUS, *argv, "-c", channel, "--out", str(out)])
    finally:
        done.set()
        sender.join(timeout=10)
    assert rc == 1
    (row,) = json.loads((out / "results.json").read_text(encoding="utf-8"))["cases"]
    (warning,) = [line for line in capsys.readouterr().err.splitlines() if in_which in line]
    named = f"brake-jitter: warning: 1 case(s) in which {in_which}, the first {row['key']}: "
    assert warning.startswith(named), warning
    return row, warning.removeprefix(named)


def test_an_ecu_whose_commands_the_plant_refuses_is_named_not_judged_as_braking(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A DUT that answers every WHEEL_SPEED period with a BRAKE_PRESSURE_CMD whose CRC does not
    # fit (another DBC, another data id). The row counts them received and all rejected, and
    # a warning says that the plant took none of them: its no_lock verdict judges the driver,
    # not that ECU's control.
    bad = _bad_crc(
        Codec().encode(
            "BRAKE_PRESSURE_CMD", {"PressureCmd": 10.0, "AbsActive": 1, "PressureCmdInvalid": 0}, 0
        )
    )
    row, detail = _failed_beside_a_dut(
        tmp_path,
        capsys,
        "jitter-refused",
        0.01,
        lambda _: bad,
        in_which="the plant took none of the ECU's commands",
    )
    metrics = row["metrics"]
    assert metrics["commands_received"] > 0 and metrics["commands_accepted"] == 0
    assert metrics["commands_rejected"]["crc"] == metrics["commands_received"]
    assert detail.startswith(f"{metrics['commands_received']} received, rejected {{'crc': ")


def test_a_command_flood_past_the_trace_bound_is_counted_and_never_passes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # A peer flooding consistent commands (no SecOC) every 1 ms: each one taken adds a sample.
    # Past the bound (lowered here) the samples are counted, the case flagged, not passed.
    monkeypatch.setattr(tools.campaign.trace, "TRACE_SAMPLES_MAX", 100)
    codec = Codec()
    forged = [
        codec.encode(
            "BRAKE_PRESSURE_CMD", {"PressureCmd": 0.0, "AbsActive": 1, "PressureCmdInvalid": 0}, k
        )
        for k in range(15)
    ]
    row, detail = _failed_beside_a_dut(
        tmp_path,
        capsys,
        "jitter-trace-flood",
        0.001,
        lambda k: forged[k % 15],
        in_which="the plant's trace outgrew its bound",
    )
    assert row["metrics"]["commands_accepted"] > 0 and not row["passed"]
    beyond = row["wall"]["trace_samples_beyond_limit"]
    assert beyond > 0 and detail == (
        f"{beyond} samples past the 100 kept: not judged on the whole trace"
    )


def test_an_ecu_whose_status_frames_all_fail_their_checks_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A DUT that sends its ECU_STATUS every 100 ms with a CRC that does not fit (another DBC,
    # another data id). The row tells them from an ECU that sent none (status_frames 0 but
    # status_refused counted), and a warning says that statuses came and were refused.
    codec = Codec()
    signals = {"EcuState": "STANDBY", "Controller": "FBLPID", "FaultRxTimeout": 0, "FaultCrc": 0,
               "FaultCounter": 0, "FaultRange": 0, "RejectedFrames": 0, "SlipEstimate": 0.0,
               "AuthFailures": 0, "FaultSinceLastStatus": 0}  # fmt: skip
    row, detail = _failed_beside_a_dut(
        tmp_path,
        capsys,
        "jitter-status-refused",
        0.1,
        lambda k: _bad_crc(codec.encode("ECU_STATUS", signals, k)),
        "--max-s",
        "0.5",
        in_which="every ECU_STATUS received failed its checks",
    )
    metrics = row["metrics"]
    assert metrics["status_frames"] == 0 and metrics["status_refused"] >= 3
    assert detail.startswith(f"{metrics['status_refused']} refused; ")


def test_a_case_whose_wait_for_a_ready_ecu_ran_out_says_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # No ECU: the car stands parked for the pause and the wait, then the stop starts anyway.
    out = tmp_path / "out"
    waits = ["--pause-s", "0.1", "--wait-ecu-s", "0.2"]  # after BUS's: argparse takes the last
    rc = jitter.main([*SMALL, *BUS, *waits, "-c", "jitter-unready", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1
    (row,) = json.loads((out / "results.json").read_text(encoding="utf-8"))["cases"]
    assert row["wall"]["ecu_ready_at_start"] is False
    assert row["wall"]["stop_started_s"] >= 0.3
    (warning,) = [line for line in err.splitlines() if "no ECU ready" in line]
    assert warning == (
        "brake-jitter: warning: 1 case(s) started with no ECU ready when the wait for it ran "
        f"out, the first {row['key']}"
    )
    # A case in which the ECU sent no command at all is named too: its verdicts judge the
    # driver braking alone.
    assert row["metrics"]["commands_received"] == 0
    (silent,) = [line for line in err.splitlines() if "sent no BRAKE_PRESSURE_CMD" in line]
    assert silent == (
        f"brake-jitter: warning: 1 case(s) in which the ECU sent no BRAKE_PRESSURE_CMD, the "
        f"first {row['key']}: their verdicts judge the driver braking alone"
    )
    # Told to start at once (BUS: --pause-s 0 --wait-ecu-s 0), it does, and says nothing.
    rc = jitter.main([*SMALL, *BUS, "-c", "jitter-unready", "--out", str(tmp_path / "now")])
    (row,) = json.loads((tmp_path / "now" / "results.json").read_text(encoding="utf-8"))["cases"]
    assert row["wall"]["stop_started_s"] < 0.1
    assert "no ECU ready" not in capsys.readouterr().err
