"""brake-plant names what its stop lines alone do not tell: another sender on the plant's own
ids, an ECU that never commands, an ECU whose commands stop mid-stop, and the plant's own
schedule running late.

On python-can's ``virtual`` bus inside this process (it delivers no echo of a frame to its
sender), with a device under test in a thread.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

import vbus.wall
from dbc.frame import Frame
from tests.helpers.bus_dut import CODEC, command, dut_on, spoofed_wheel_speed, warnings_of
from tools.nodes import plant_cli
from vbus.secoc_store import create_key_file

PREFIX = "brake-plant: warning: "


def _run(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    channel: str,
    frames: Callable[[int], Frame | None] | None,
    period_s: float = 0.005,
    timeout_s: str = "0.4",
) -> tuple[int, dict[str, Any], list[str], list[str]]:
    """brake-plant's exit code, --results, stdout lines and warnings beside a DUT."""
    results = tmp_path / "plant.json"
    argv = ["-i", "virtual", "-c", channel, "--wait-ecu-s", "0", "--speed-kmh", "200",
            "--timeout-s", timeout_s, "--results", str(results)]  # fmt: skip
    with dut_on(channel, frames, period_s):
        rc = plant_cli.main(argv)
    out, err = capsys.readouterr()
    doc = json.loads(results.read_text(encoding="utf-8"))
    return rc, doc, out.splitlines(), warnings_of(err, PREFIX)


def test_a_spoofer_on_the_plants_ids_is_counted_and_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A DUT sending valid WHEEL_SPEED frames every 5 ms: none is the plant's (the virtual bus
    # echoes nothing), so every one that arrived is counted, per stop and for the run.
    _, doc, out, warnings = _run(tmp_path, capsys, "watch-spoof", spoofed_wheel_speed)
    (stop,) = doc["stops"]
    assert stop["foreign_on_own_ids"] > 10
    assert doc["foreign_on_own_ids"] == stop["foreign_on_own_ids"]
    assert f"frames on our ids from another sender {stop['foreign_on_own_ids']}" in out[0]
    (named,) = [w for w in warnings if "on the ids the plant sends" in w]
    assert named.startswith(f"{doc['foreign_on_own_ids']} frames on the ids the plant sends ")
    assert "spoofer" in named


def test_an_ecu_that_never_commands_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # No ECU at all, and one sending its commands on a 29-bit id: the plant took none.
    for channel, frames in [("watch-silent", None),
                            ("watch-extended", lambda k: Frame(0x10000A0, command(k).data,
                                                               True))]:  # fmt: skip
        _, doc, _, warnings = _run(tmp_path, capsys, channel, frames, timeout_s="0.2")
        assert doc["stops"][0]["commands_accepted"] == 0
        assert doc["foreign_on_own_ids"] == 0
        (named,) = [w for w in warnings if "took no BRAKE_PRESSURE_CMD" in w]
        assert named.startswith("the plant took no BRAKE_PRESSURE_CMD in 1 stop(s) (1): ")


def _fault_command(k: int) -> Frame:
    """A valid ``BRAKE_PRESSURE_CMD`` of an ECU in FAULT: the driver's pressure, AbsActive 0."""
    signals = {"PressureCmd": 150.0, "AbsActive": 0, "PressureCmdInvalid": 0}
    return CODEC.encode("BRAKE_PRESSURE_CMD", signals, k % 15)


def test_an_ecu_whose_commands_never_set_the_brake_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # An ECU stuck in FAULT (its WHEEL_SPEED period, or its speed mode, not the plant's): it
    # commands every 10 ms, each command valid and taken, none of them controlling. Before,
    # the stop read as normal and nothing was said.
    _, doc, _, warnings = _run(tmp_path, capsys, "watch-fault", _fault_command, 0.01)
    (stop,) = doc["stops"]
    assert stop["commands_accepted"] > 0 and stop["ecu_control_s"] == 0.0
    (named,) = [w for w in warnings if "never set the brake" in w]
    assert named.startswith("the ECU's commands never set the brake in 1 stop(s) (1): ")
    assert not any("took no BRAKE_PRESSURE_CMD" in w for w in warnings)


def test_an_ecu_that_goes_silent_mid_stop_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 10 valid commands, 10 ms apart, then nothing: its last command times out, the driver
    # brakes from then on.
    _, doc, out, warnings = _run(
        tmp_path, capsys, "watch-dies", lambda k: command(k) if k < 10 else None, 0.01
    )
    (stop,) = doc["stops"]
    assert stop["commands_accepted"] > 0 and stop["command_timeouts"] == 1
    assert stop["ecu_control_s"] > 0.0 and stop["driver_fallback_s"] > 0.1
    assert "command timeouts 1" in out[0]
    (named,) = [w for w in warnings if "commands timed out" in w]
    assert named.startswith("the ECU's commands timed out in 1 stop(s) (1): it went silent ")


@pytest.fixture
def late_ticks(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Every tick percentile 9 ms: what a host flooded by the DUT measured."""
    monkeypatch.setattr(vbus.wall.WallStats, "lateness_percentile_ns", lambda self, q: 9_000_000)
    yield


def test_a_late_schedule_is_marked_and_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], late_ticks: None
) -> None:
    _, doc, out, warnings = _run(tmp_path, capsys, "watch-late", None, timeout_s="0.1")
    (stop,) = doc["stops"]
    assert stop["schedule_late"] is True and stop["lateness_p90_ms"] == 9.0
    assert "LATE SCHEDULE (tick lateness p90 9.00 ms)" in out[0]
    (named,) = [w for w in warnings if "schedule was late" in w]
    assert named.startswith("the plant's schedule was late in 1 stop(s) (1): stop 1: tick ")


def test_a_stop_on_time_has_no_mark(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, doc, _out, warnings = _run(tmp_path, capsys, "watch-on-time", None, timeout_s="0.1")
    (stop,) = doc["stops"]
    assert stop["schedule_late"] is (stop["lateness_p90_ms"] > 2.5)
    assert stop["foreign_on_own_ids"] == 0 and stop["command_timeouts"] == 0
    assert not any("on the ids the plant sends" in w for w in warnings)


def test_later_stops_that_start_with_no_ecu_ready_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # No ECU: the first stop starts when the wait runs out (said before), and so does every
    # later one after its pause (before, only the first was named).
    argv = ["-i", "virtual", "-c", "watch-unready", "--wait-ecu-s", "0.1", "--speed-kmh", "20",
            "--stops", "3", "--pause-s", "0.05", "--results", str(tmp_path / "p.json")]  # fmt: skip
    plant_cli.main(argv)
    warnings = warnings_of(capsys.readouterr().err, PREFIX)
    assert "no ECU ready within 0.1 s; the first stop started anyway" in warnings
    (named,) = [w for w in warnings if "later stop(s)" in w]
    assert named.startswith("2 later stop(s) started with no ECU ready (2, 3): ")


def test_commands_that_fail_secoc_authentication_are_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The plant has a key, the ECU none (or another): its commands carry no valid MAC. Before,
    # only the stop line's rejection counts said so.
    key = tmp_path / "brake.key"
    create_key_file(key)
    argv = ["-i", "virtual", "-c", "watch-auth", "--wait-ecu-s", "0", "--speed-kmh", "200",
            "--timeout-s", "0.3", "--secoc-key", str(key),
            "--results", str(tmp_path / "p.json")]  # fmt: skip
    with dut_on("watch-auth", command, 0.01):
        plant_cli.main(argv)
    warnings = warnings_of(capsys.readouterr().err, PREFIX)
    (named,) = [w for w in warnings if "SecOC authentication" in w]
    assert named.startswith("commands failed SecOC authentication in 1 stop(s) (1; stop 1: ")
    assert named.endswith("the two processes' keys differ, the ECU has none, or a forger")
