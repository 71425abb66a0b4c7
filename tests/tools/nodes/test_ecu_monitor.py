"""brake-ecu's monitor counts each kind of frame its ECU sends under its own name."""

from __future__ import annotations

import pytest

from dbc.codec import Codec
from ecu.config import EcuConfig
from ecu.control import make_controller
from ecu.node import EcuNode
from tools.nodes.ecu_monitor import EcuMonitor

MS = 1_000_000


@pytest.mark.parametrize("vehicle_speed", ["measured", "estimated"])
def test_status_frames_are_ecu_status_frames_only(vehicle_speed: str) -> None:
    codec = Codec()
    monitor = EcuMonitor(EcuNode(EcuConfig(vehicle_speed=vehicle_speed), codec=codec), codec,
                         echo=False)  # fmt: skip
    sent: list[str] = []
    for k in range(100):  # 1 s of a plant's traffic at 10 ms, the ECU ticked as it asks
        now = k * 10 * MS
        frames = [
            codec.encode("LONG_ACCEL", {"LongAccel": -5.0, "LongAccelValid": 1}, k),
            codec.encode("BRAKE_DEMAND", {"DriverPressure": 100.0, "PedalPressed": 1}, k),
            codec.encode(
                "WHEEL_SPEED",
                {"WheelSpeed": 60.0, "VehicleSpeed": 20.0, "WheelSpeedValid": 1,
                 "VehicleSpeedValid": 1},
                k,
            ),
        ]  # fmt: skip
        for frame in frames:
            out = monitor.on_frame(frame, now)
            sent += [codec.message_name(f.arbitration_id) or "?" for f in out]
        while monitor.next_deadline_ns() <= now:
            sent += [codec.message_name(f.arbitration_id) or "?" for f in monitor.on_tick(now)]
    assert monitor.status_frames == sent.count("ECU_STATUS") == 10
    assert monitor.commands == sent.count("BRAKE_PRESSURE_CMD") > 0
    assert monitor.speed_estimates == sent.count("ECU_SPEED_ESTIMATE")
    assert monitor.speed_estimates == (100 if vehicle_speed == "estimated" else 0)
    summary = monitor.summary()
    assert f"status frames {monitor.status_frames}," in summary
    assert ("speed estimates 100" in summary) == (vehicle_speed == "estimated")


def test_the_summary_counts_controller_faults_with_the_last_error() -> None:
    codec = Codec()
    controller = make_controller("fblpid")
    object.__setattr__(controller.model, "wheel_radius_m", 1e300)  # type: ignore[attr-defined]
    monitor = EcuMonitor(EcuNode(codec=codec, controller=controller), codec, echo=False)
    assert "controller faults" not in monitor.summary()
    for k in range(3):
        now = k * 10 * MS
        monitor.on_frame(
            codec.encode("BRAKE_DEMAND", {"DriverPressure": 100.0, "PedalPressed": 1}, k), now
        )
        monitor.on_frame(
            codec.encode(
                "WHEEL_SPEED",
                {"WheelSpeed": 60.0, "VehicleSpeed": 20.0, "WheelSpeedValid": 1,
                 "VehicleSpeedValid": 1},
                k,
            ),
            now,
        )  # fmt: skip
    summary = monitor.summary()
    assert "controller faults 1 (last: OverflowError: " in summary
    assert monitor.fault_entries == 1


def test_frames_of_another_sender_on_the_ecus_ids_are_counted_and_warned_of_once(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A second ECU on the bus: its commands and status frames reach ours (never our own,
    whose echoes the runner drops). Counted by message, one warning at the first, the count
    in the summary; the node itself ignores them (its state and commands unchanged)."""
    codec = Codec()
    other = EcuNode(EcuConfig(), codec=codec)
    monitor = EcuMonitor(EcuNode(EcuConfig(), codec=codec), codec)
    assert "another sender" not in monitor.summary()
    foreign: list[str] = []
    for k in range(30):
        now = k * 10 * MS
        demand = codec.encode("BRAKE_DEMAND", {"DriverPressure": 100.0, "PedalPressed": 1}, k)
        sample = codec.encode(
            "WHEEL_SPEED",
            {"WheelSpeed": 60.0, "VehicleSpeed": 20.0, "WheelSpeedValid": 1,
             "VehicleSpeedValid": 1},
            k,
        )  # fmt: skip
        sent = []
        for frame in (demand, sample):
            monitor.on_frame(frame, now)
            sent += other.on_frame(frame, now)
        while other.next_deadline_ns() <= now:
            sent += other.on_tick(now)
        for frame in sent:  # the second ECU's frames reach ours
            foreign.append(codec.message_name(frame.arbitration_id) or "?")
            monitor.on_frame(frame, now)
    counts = {name: foreign.count(name) for name in set(foreign)}
    assert counts["BRAKE_PRESSURE_CMD"] == 30 and counts["ECU_STATUS"] >= 3
    assert dict(monitor.foreign_on_own_ids) == counts
    assert monitor.node.rejected_total == 0  # not the ECU's input: nothing rejected either
    err = capsys.readouterr().err.splitlines()
    warned = [line for line in err if "another sender" in line]
    assert len(warned) == 1 and "warning:" in warned[0], err
    total = sum(counts.values())
    assert f"frames on our ids from another sender {total} " in monitor.summary()
