"""brake-plant's stop series against an ECU that is not ours: what each stop's result says about
what that ECU did with the brake.

In simulated time: the series and a scripted ECU (our node with one thing wrong about it) on
the simulated bus.
"""

from __future__ import annotations

import dataclasses

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from plant.actuator import ActuatorParams
from plant.config import PlantConfig
from tools.nodes.stop_series import StopResult, StopSeries, result_line
from vbus.presets import preset
from vbus.sim import Simulation

CODEC = Codec()
S = 1_000_000_000
CMD_ID = CODEC.frame_id("BRAKE_PRESSURE_CMD")


class _HandsBack(EcuNode):
    """Our ECU, its ECU_STATUS as ever (ACTIVE while it brakes), but every command it sends
    hands back to the driver (``AbsActive`` 0): an ECU stuck in its STANDBY output."""

    def _handed_back(self, frames: list[Frame]) -> list[Frame]:
        out = []
        for frame in frames:
            if frame.arbitration_id == CMD_ID:
                decoded = CODEC.decode(frame)
                signals = {**decoded.signals, "AbsActive": 0}
                frame = CODEC.encode("BRAKE_PRESSURE_CMD", signals, decoded.counter)
            out.append(frame)
        return out

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        return self._handed_back(super().on_frame(frame, now_ns))

    def on_tick(self, now_ns: int) -> list[Frame]:
        return self._handed_back(super().on_tick(now_ns))


def _stop(ecu_class: type[EcuNode]) -> StopResult:
    series = StopSeries(PlantConfig(actuator=ActuatorParams.fast()), 1, 0, 5 * S, CODEC)
    sim = Simulation(preset("ideal"), message_name=CODEC.message_name)
    sim.add_node("plant", series)
    sim.add_node("ecu", ecu_class(EcuConfig(controller="fblpid"), codec=CODEC))
    sim.run(until_ns=60 * S, stop=lambda: series.finished)
    (result,) = series.results
    return result


def test_a_stop_says_how_long_the_ecus_command_set_the_pressure() -> None:
    # The driver fallback counts only the time no command held, so an ECU whose every command
    # hands back to the driver shows almost none; the time its commands set the pressure
    # tells it apart from ours.
    ours, stuck = _stop(EcuNode), _stop(_HandsBack)
    assert ours.completed and stuck.completed
    # Its commands held all along: under a millisecond (its first command's latency) of fallback.
    assert stuck.commands_accepted > 500 and stuck.driver_fallback_s < 0.001
    assert stuck.ecu_control_s == 0.0
    assert "ECU in control 0.000 s" in result_line(stuck, 27.79, None)
    # Our ECU takes the brake within its first tens of ms and keeps it (2.507 s of 2.538 s).
    assert ours.stop_time_s is not None
    assert ours.stop_time_s - 0.05 < ours.ecu_control_s < ours.stop_time_s
    assert ours.ecu_control_s + ours.driver_fallback_s <= ours.stop_time_s + 1e-9


def test_a_stop_says_how_many_measurements_left_the_dbcs_range() -> None:
    # None on the shipped DBC; a stop that had some says how many on its line.
    ours = _stop(EcuNode)
    assert ours.saturated_measurements == {}
    assert "beyond the DBC's range" not in result_line(ours, 27.79, None)
    some = dataclasses.replace(ours, saturated_measurements={"WHEEL_SPEED.VehicleSpeed": 3})
    assert result_line(some, 27.79, None).endswith(", measurements beyond the DBC's range 3")
