"""brake-plant's report of a run: a stop still running when the run ends (``--timeout-s``,
SIGINT, SIGTERM) is a NOT COMPLETED line and a ``completed: false`` entry with the reason, as a
stop that ran out of ``--max-stop-s`` is; ``--results`` records the WHEEL_SPEED period used.

The runs are on python-can's ``virtual`` bus inside this process, with no ECU: the hydraulics
follow the driver and a stop from 200 km/h lasts seconds, far longer than the runs here.
"""

from __future__ import annotations

import json
import os
import signal
import threading
from pathlib import Path
from typing import Any

import can
import pytest

from dbc.codec import Codec
from plant.config import PlantConfig
from tools.common import output
from tools.nodes import plant_cli

MS = 1_000_000


def _run(tmp_path: Path, channel: str, *flags: str) -> tuple[int, dict[str, Any]]:
    results = tmp_path / "plant.json"
    argv = ["-i", "virtual", "-c", channel, "--wait-ecu-s", "0", "--speed-kmh", "200"]
    rc = plant_cli.main([*argv, *flags, "--results", str(results)])
    return rc, json.loads(results.read_text(encoding="utf-8"))


def test_a_stop_cut_by_the_run_timeout_is_reported_not_completed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, results = _run(tmp_path, "results-timeout", "--timeout-s", "0.2")
    out = capsys.readouterr().out.splitlines()
    assert rc == plant_cli.EXIT_INCOMPLETE
    assert len(out) == 1 and out[0].startswith("stop 1: NOT COMPLETED (--timeout-s reached): ")
    (stop,) = results["stops"]
    assert stop["completed"] is False and stop["stopping_distance_m"] is None
    assert stop["incomplete_reason"] == "--timeout-s reached"
    assert stop["distance_at_end_m"] > 0.0 and stop["speed_at_end_m_s"] > 0.0
    assert results["completed"] == 0 and results["stop_reason"] == "max duration"


def test_results_record_the_dbc_wheel_speed_period_when_no_flag_gives_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, results = _run(tmp_path, "results-period-default", "--timeout-s", "0.05")
    capsys.readouterr()
    dbc_period_ns = Codec().period_ns("WHEEL_SPEED")
    assert dbc_period_ns is not None
    assert results["settings"]["wheel_speed_period_ms"] == dbc_period_ns / MS


def test_results_record_the_wheel_speed_period_given(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flags = ("--timeout-s", "0.05", "--wheel-speed-period-ms", "5")
    _, results = _run(tmp_path, "results-period-5", *flags)
    capsys.readouterr()
    assert results["settings"]["wheel_speed_period_ms"] == 5.0


def _signal_once_braking(channel: str, signum: int, failures: list[str]) -> None:
    """Send ``signum`` to this process at the plant's first WHEEL_SPEED: the stop has started
    (with --wait-ecu-s 0 nothing is published before it) and lasts far longer than this takes."""
    wheel_speed_id = Codec().frame_id("WHEEL_SPEED")
    with can.Bus(interface="virtual", channel=channel) as bus:
        for _ in range(1000):
            msg = bus.recv(timeout=30.0)
            if msg is None:
                break
            if msg.arbitration_id == wheel_speed_id:
                os.kill(os.getpid(), signum)
                return
    failures.append("the plant published no WHEEL_SPEED")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT])
def test_a_stop_cut_by_a_signal_is_reported_and_the_exit_is_128_plus_the_signal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], signum: signal.Signals
) -> None:
    channel = f"results-{signum.name}"
    failures: list[str] = []
    helper = threading.Thread(target=_signal_once_braking, args=(channel, signum, failures))
    helper.start()
    try:
        rc, results = _run(tmp_path, channel, "--timeout-s", "30")
    finally:
        helper.join(timeout=60)
    assert failures == []
    captured = capsys.readouterr()
    out = captured.out.splitlines()
    assert rc == 128 + signum
    assert len(out) == 1
    assert out[0].startswith(f"stop 1: NOT COMPLETED (stopped by {signum.name}): ")
    (stop,) = results["stops"]
    assert stop["completed"] is False
    assert stop["incomplete_reason"] == f"stopped by {signum.name}"
    assert results["stop_reason"] == "stopped"
    assert "brake-plant: stopped: 0 of 1 stops completed" in captured.err


# ------------------------------------------------------------------ StopSeries in node time
def _series(**config: Any) -> tuple[plant_cli.StopSeries, list[plant_cli.StopResult]]:
    seen: list[plant_cli.StopResult] = []
    series = plant_cli.StopSeries(
        PlantConfig(**config), stops=2, pause_ns=0, wait_ecu_ns=0, codec=Codec(),
        on_result=seen.append,
    )  # fmt: skip
    return series, seen


def _tick_until(series: plant_cli.StopSeries, end_ns: int) -> list[int]:
    """Tick at every deadline up to ``end_ns``; the times WHEEL_SPEED frames went out."""
    wheel_speed_id = Codec().frame_id("WHEEL_SPEED")
    sent: list[int] = []
    now = 0
    while now <= end_ns:
        frames = series.on_tick(now)
        sent += [now for f in frames if f.arbitration_id == wheel_speed_id]
        deadline = series.next_deadline_ns()
        if deadline is None:
            break
        now = deadline
    return sent


def test_a_stop_out_of_max_stop_time_says_so() -> None:
    series, seen = _series(max_duration_ns=50 * MS)
    _tick_until(series, 50 * MS)
    assert [r.incomplete_reason for r in seen] == ["--max-stop-s reached"]
    assert not seen[0].completed and seen[0].stopping_distance_m is None
    line = plant_cli.result_line(seen[0], 30.0, None)
    assert line.startswith("stop 1: NOT COMPLETED (--max-stop-s reached): ")


def test_end_records_the_stop_in_progress_once_and_stops_the_series() -> None:
    series, seen = _series()
    _tick_until(series, 30 * MS)
    assert series.running is not None and seen == []
    series.end("stopped by SIGINT")
    assert [(r.index, r.completed, r.incomplete_reason) for r in seen] == [
        (1, False, "stopped by SIGINT")
    ]
    assert series.finished and series.running is None and series.next_deadline_ns() is None
    series.end("--timeout-s reached")  # nothing more was running
    assert len(seen) == 1


def test_end_while_waiting_records_nothing() -> None:
    seen: list[plant_cli.StopResult] = []
    series = plant_cli.StopSeries(
        PlantConfig(), stops=1, pause_ns=0, wait_ecu_ns=5_000 * MS, codec=Codec(),
        on_result=seen.append,
    )  # fmt: skip
    _tick_until(series, 100 * MS)
    series.end("--timeout-s reached")
    assert seen == [] and series.results == []


def test_the_series_publishes_wheel_speed_at_the_period_it_reports() -> None:
    series, _ = _series(wheel_speed_period_ns=5 * MS)
    assert series.wheel_speed_period_ns == 5 * MS
    sent = _tick_until(series, 100 * MS)
    assert sent == list(range(0, 101 * MS, 5 * MS))


def test_a_second_plant_saving_into_one_results_file_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """While one brake-plant holds its --results file (its lock file beside it, as a run does),
    another given the same file is refused before it runs, the first's results left whole.
    Before, both saved after every stop, each replacing the other's file without a word (a
    90 km/h run's results replaced by a 50 km/h one's)."""
    results = tmp_path / "plant.json"
    results.write_text('{"the first run": "still saving"}\n', encoding="utf-8")
    argv = ["-i", "virtual", "-c", "claimed", "--wait-ecu-s", "0", "--timeout-s", "0.1"]
    with output.claimed_output_file(results, "--results"):
        rc = plant_cli.main([*argv, "--results", str(results)])
    assert rc == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"brake-plant: error: --results {results}: another run is writing these results; wait "
        "for it to end or write them elsewhere"
    )
    assert results.read_text(encoding="utf-8") == '{"the first run": "still saving"}\n'
    # Released when the holder ended: the next run saves its own.
    rc, saved = _run(tmp_path, "claimed-after", "--timeout-s", "0.1")
    assert rc == plant_cli.EXIT_INCOMPLETE and saved["stops"][0]["completed"] is False
    assert output.results_lock_path(results).is_file()  # left beside it, empty
    assert output.results_lock_path(results).read_bytes() == b""
