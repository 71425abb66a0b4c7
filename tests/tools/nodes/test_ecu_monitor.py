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
