"""A stop series counts the frames another sender puts on the plant's ids, standing parked and
braking, per stop and for the series (in simulated time, where a node never receives its own
frames)."""

from __future__ import annotations

from dbc.frame import Frame
from plant.actuator import ActuatorParams
from plant.config import PlantConfig
from tests.helpers.bus_dut import CODEC, spoofed_wheel_speed
from tools.nodes.stop_series import StopSeries
from vbus.presets import preset
from vbus.sim import Simulation

MS = 1_000_000
S = 1_000_000_000


class _Spoofer:
    """Sends a valid WHEEL_SPEED every 5 ms from t = 0 until ``until_ns``."""

    def __init__(self, until_ns: int) -> None:
        self._next_ns = 0
        self._until_ns = until_ns
        self.sent = 0

    def next_deadline_ns(self) -> int | None:
        return self._next_ns if self._next_ns < self._until_ns else None

    def on_tick(self, now_ns: int) -> list[Frame]:
        self._next_ns = now_ns + 5 * MS
        self.sent += 1
        return [spoofed_wheel_speed(self.sent)]

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        return []


def test_frames_on_our_ids_are_counted_parked_and_per_stop() -> None:
    # Parked 0.2 s waiting for an ECU that never comes (40 spoofed frames), then two stops of
    # 0.1 s each (--max-stop-s) 50 ms apart; the spoofer stops at 0.3 s.
    config = PlantConfig(actuator=ActuatorParams.fast(), max_duration_ns=100 * MS)
    series = StopSeries(config, 2, 50 * MS, 200 * MS, CODEC)
    spoofer = _Spoofer(300 * MS)
    sim = Simulation(preset("ideal"), message_name=CODEC.message_name)
    sim.add_node("plant", series)
    sim.add_node("spoofer", spoofer)
    sim.run(until_ns=2 * S, stop=lambda: series.finished)
    first, second = series.results
    assert series.foreign_on_own_ids_parked > 0 and first.foreign_on_own_ids > 0
    assert series.foreign_on_own_ids == (
        series.foreign_on_own_ids_parked + first.foreign_on_own_ids + second.foreign_on_own_ids
    )
    # Every spoofed frame delivered is counted once, and none of the plant's own.
    assert series.foreign_on_own_ids == spoofer.sent
