"""brake-jitter --target bus names what its verdicts alone do not tell: another sender on the
plant's own ids, an ECU that goes silent mid-case and the plant's own schedule running late (a
``J0`` case is then no 0 ms-jitter measurement).

On python-can's ``virtual`` bus inside this process (no echoes), a DUT in a thread.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import pytest

import vbus.wall
from dbc.codec import Codec
from dbc.frame import Frame
from tools.jitter import cli as jitter

SMALL = ["--roads", "dry", "--speeds", "50", "--periods", "10", "--jitters", "0", "--faults", ""]
BUS = ["--target", "bus", "-i", "virtual", "--max-s", "0.3", "--no-figure",
       "--pause-s", "0", "--wait-ecu-s", "0"]  # fmt: skip
CODEC = Codec()
WHEEL_SPEED_ID = CODEC.frame_id("WHEEL_SPEED")
PREFIX = "brake-jitter: warning: 1 "


def _command(k: int) -> Frame:
    signals = {"PressureCmd": 20.0, "AbsActive": 1, "PressureCmdInvalid": 0}
    return CODEC.encode("BRAKE_PRESSURE_CMD", signals, k % 15)


def _case(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    channel: str,
    frames: Callable[[int], Frame | None] | None,
    period_s: float = 0.005,
) -> tuple[dict[str, Any], list[str]]:
    """One bus case beside a DUT that, from the plant's first WHEEL_SPEED on, sends
    ``frames(k)`` every ``period_s`` until it gives None: the row and the warnings."""
    done = threading.Event()

    def dut() -> None:
        assert frames is not None
        with can.Bus(interface="virtual", channel=channel) as bus:
            while not done.is_set():
                msg = bus.recv(timeout=0.1)
                if msg is not None and msg.arbitration_id == WHEEL_SPEED_ID:
                    break
            k = 0
            while not done.wait(period_s) and (frame := frames(k)) is not None:
                bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                                     is_extended_id=False))  # fmt: skip
                k += 1

    sender = threading.Thread(target=dut) if frames is not None else None
    if sender is not None:
        sender.start()
    out = tmp_path / channel
    try:
        jitter.main([*SMALL, *BUS, "-c", channel, "--out", str(out)])
    finally:
        done.set()
        if sender is not None:
            sender.join(timeout=10)
    (row,) = json.loads((out / "results.json").read_text(encoding="utf-8"))["cases"]
    err = capsys.readouterr().err.splitlines()
    return row, [line.removeprefix(PREFIX) for line in err if line.startswith(PREFIX)]


def test_a_spoofer_on_the_plants_ids_is_counted_and_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spoofed = [CODEC.encode("WHEEL_SPEED", {"WheelSpeed": 10.0, "VehicleSpeed": 10.0,
                                            "WheelSpeedValid": 1, "VehicleSpeedValid": 1}, k)
               for k in range(15)]  # fmt: skip
    row, warnings = _case(tmp_path, capsys, "jwatch-spoof", lambda k: spoofed[k % 15])
    count = row["wall"]["foreign_on_own_ids"]
    assert count > 10
    (named,) = [w for w in warnings if "another sender on our ids" in w]
    assert named == (
        f"case(s) with frames of another sender on our ids, the first {row['key']}: {count} "
        "frames on the ids the plant sends came from another sender (a bus conflict or a "
        "spoofer): the ECU did not see the plant's frames alone"
    )


def test_an_ecu_that_goes_silent_mid_case_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    row, warnings = _case(
        tmp_path, capsys, "jwatch-dies", lambda k: _command(k) if k < 10 else None, 0.01
    )
    wall = row["wall"]
    assert row["metrics"]["commands_accepted"] > 0 and wall["command_timeouts"] == 1
    assert wall["ecu_control_s"] > 0.0 and wall["driver_fallback_s"] > 0.1
    (named,) = [w for w in warnings if "commands timed out" in w]
    assert named.startswith(
        f"case(s) in which the ECU's commands timed out (it went silent or late), the first "
        f"{row['key']}: 1 timeout(s), driver fallback "
    )


def test_a_late_plant_schedule_marks_the_case_and_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # Every percentile 9.37 ms: what the flooded host measured in bus_dry_50kmh_T10_J0.
    monkeypatch.setattr(vbus.wall.WallStats, "lateness_percentile_ns", lambda self, q: 9_370_000)
    row, warnings = _case(tmp_path, capsys, "jwatch-late", None)
    assert row["wall"]["schedule_late"] is True
    (named,) = [w for w in warnings if "schedule was late" in w]
    assert named == (
        f"case(s) whose plant schedule was late, the first {row['key']}: the plant's own tick "
        "lateness p99 9.37 ms, above 2.5 ms (a quarter of its 10 ms WHEEL_SPEED period): its "
        "frames went out late; its injected 0 ms jitter is not what the ECU saw"
    )


def test_a_case_on_time_alone_on_the_bus_is_not_marked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(vbus.wall.WallStats, "lateness_percentile_ns", lambda self, q: 100_000)
    row, warnings = _case(tmp_path, capsys, "jwatch-on-time", None)
    wall = row["wall"]
    assert wall["schedule_late"] is False and wall["foreign_on_own_ids"] == 0
    assert wall["command_timeouts"] == 0 and wall["ecu_control_s"] == 0.0
    assert not any("schedule was late" in w or "our ids" in w for w in warnings)
