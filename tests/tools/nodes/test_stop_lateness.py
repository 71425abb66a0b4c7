"""A stop's tick lateness is its own: the ticks from its start to its end, not the pause or
the wait for the ECU before it (brake-plant's ``lateness_p90_ms`` and ``LATE SCHEDULE``)."""

from __future__ import annotations

from types import SimpleNamespace

from plant.actuator import ActuatorParams
from plant.config import PlantConfig
from tests.helpers.bus_dut import CODEC
from tools.common.plant_watch import foreign_frames_detail
from tools.nodes.stop_series import StopResult, StopSeries
from tools.nodes.stop_warnings import StopLateness, run_warnings
from vbus.presets import preset
from vbus.sim import Simulation
from vbus.wall import WallStats

MS = 1_000_000
PERIOD_NS = 10 * MS


def _result() -> StopResult:
    return StopResult(
        index=1,
        completed=True,
        stopping_distance_m=None,
        stop_time_s=None,
        distance_at_end_m=0.0,
        speed_at_end_m_s=0.0,
        commands_accepted=0,
        rejected_commands={},
        driver_fallback_s=0.0,
        started_at_s=0.0,
        ecu_ready_at_start=True,
    )


def test_a_stall_in_the_pause_does_not_mark_the_next_stop_late() -> None:
    stats = WallStats(late_threshold_ns=MS)
    lateness = StopLateness()
    for _ in range(50):  # parked, the host stalled: every tick 9 ms late
        stats.record_tick(9 * MS)
    lateness.start(stats)
    for _ in range(200):  # the stop, on time
        stats.record_tick(20_000)
    result = _result()
    lateness.mark(result, stats, PERIOD_NS)
    assert result.lateness_p90_ms is not None and result.lateness_p90_ms < 0.1
    assert result.schedule_late is False
    # The same ticks counted from the previous stop's end (the pause's included, 50 of 250:
    # above a tenth) give the late mark that this test rules out.
    whole = StopLateness()
    blamed = _result()
    whole.mark(blamed, stats, PERIOD_NS)
    assert blamed.schedule_late is True and blamed.lateness_p90_ms == 9.0


def test_a_late_stop_is_still_marked() -> None:
    stats = WallStats(late_threshold_ns=MS)
    lateness = StopLateness()
    lateness.start(stats)
    for k in range(100):
        stats.record_tick(9 * MS if k % 5 == 0 else 20_000)  # a fifth of the stop late
    result = _result()
    lateness.mark(result, stats, PERIOD_NS)
    assert result.schedule_late is True


def test_the_series_calls_on_start_once_per_stop_before_its_first_frame() -> None:
    events: list[str] = []
    config = PlantConfig(actuator=ActuatorParams.fast(), max_duration_ns=50 * MS)
    series = StopSeries(
        config,
        3,
        20 * MS,
        0,
        CODEC,
        on_result=lambda r: events.append(f"end {r.index}"),
        on_start=lambda: events.append(f"start {len(series.results) + 1}"),
    )
    sim = Simulation(preset("ideal"), message_name=CODEC.message_name)
    sim.add_node("plant", series)
    sim.run(until_ns=10 * 10**9, stop=lambda: series.finished)
    assert events == ["start 1", "end 1", "start 2", "end 2", "start 3", "end 3"]


def test_the_foreign_frames_warning_says_own_echoes_may_be_among_them_after_a_flood() -> None:
    assert "came from another sender" in foreign_frames_detail(5)
    words = foreign_frames_detail(5, echoes_forgotten=12)
    assert "came from another sender" not in words
    assert "the plant's own echoes that came back after the runner forgot 12" in words


def test_conflicting_commands_are_named_and_not_blamed_on_an_ecu_in_fault() -> None:
    # Two senders of commands: every stop's commands held off by conflicts, none set the
    # brake. The warnings say so, not "each had AbsActive 0 (an ECU in FAULT or STANDBY)".
    stop = _result()
    stop.commands_accepted = 535
    stop.rejected_commands = {"conflict": 535}
    series = SimpleNamespace(results=[stop], wheel_speed_period_ns=PERIOD_NS, foreign_on_own_ids=0)
    found = run_warnings(series, WallStats(late_threshold_ns=MS), 0.0)  # type: ignore[arg-type]
    (conflicts,) = [w for w in found if "repeated an alive counter" in w]
    assert "stop 1: 535)" in conflicts and "a second sender" in conflicts
    (never,) = [w for w in found if "never set the brake" in w]
    assert "held off by conflicts" in never and "an ECU in FAULT" not in never
