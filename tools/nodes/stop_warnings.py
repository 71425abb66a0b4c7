"""What brake-plant warns of after a series of stops, besides its stop lines: the stops in
which the plant took no command, those whose ECU's commands timed out, those whose plant's own
schedule ran late (:func:`tools.common.plant_watch.schedule_late`, per stop from the runner's
lateness bins) and the frames another sender put on the plant's ids."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

from plant.node import CONFLICT_HOLDOFF_PERIODS
from tools.common.plant_watch import (
    LATE_PERCENTILE,
    foreign_frames_detail,
    schedule_late,
    schedule_late_detail,
)
from tools.nodes.stop_series import StopResult, StopSeries
from vbus.wall import WallStats


def lateness_p90_since(stats: WallStats, before: Counter[int]) -> int:
    """The p90 (:data:`~tools.common.plant_watch.LATE_PERCENTILE`) tick lateness [ns] of the
    ticks ``stats`` counted since its lateness bins were ``before``
    (:meth:`vbus.wall.WallStats.lateness_percentile_ns` over the difference; its largest
    lateness is the run's, so a percentile in the last bin is at most that)."""
    since = stats.lateness_bins - before
    part = WallStats(
        late_threshold_ns=stats.late_threshold_ns,
        ticks=sum(since.values()),
        lateness_bins=since,
        max_lateness_ns=stats.max_lateness_ns,
    )
    return part.lateness_percentile_ns(LATE_PERCENTILE)


class StopLateness:
    """Each stop's share of the runner's tick lateness: the ticks from the stop's start
    (:meth:`start`) to its end (:meth:`mark`). The waits and pauses between stops are no
    stop's: a host stall while the car stands parked does not mark the next stop late (the
    run's own p90, :func:`run_warnings`, covers them)."""

    def __init__(self) -> None:
        self._bins_before: Counter[int] = Counter()

    def start(self, stats: WallStats) -> None:
        """A stop starts now: its ticks are those ``stats`` counts from here."""
        self._bins_before = Counter(stats.lateness_bins)

    def mark(self, result: StopResult, stats: WallStats, wheel_speed_period_ns: int) -> None:
        """Set ``result``'s ``lateness_p90_ms`` and ``schedule_late`` from the ticks ``stats``
        counted since :meth:`start` (since the previous mark if none came)."""
        p90_ns = lateness_p90_since(stats, self._bins_before)
        self._bins_before = Counter(stats.lateness_bins)
        result.lateness_p90_ms = p90_ns / 1e6
        result.schedule_late = schedule_late(p90_ns, wheel_speed_period_ns)


def run_warnings(series: StopSeries, stats: WallStats, wait_ecu_s: float) -> list[str]:
    """The warnings (without the ``brake-plant: warning: `` prefix) of ``series`` run with
    ``stats``: a first stop that started with no ECU ready when the wait (``wait_ecu_s``, 0:
    none) ran out, and later stops that did, stops in which the plant took no command (none
    sent, on another id, or all rejected: the driver braked alone), stops whose commands never
    set the brake (all of them FAULT or STANDBY ones), stops with commands that failed SecOC
    authentication (the keys differ, or a forger), stops in which the ECU's commands timed
    out (it went silent or late), stops whose own schedule was late
    (:func:`tools.common.plant_watch.schedule_late`; the whole run's if no stop's was) and the
    frames another sender put on the plant's ids
    (:attr:`tools.nodes.stop_series.StopSeries.foreign_on_own_ids`)."""
    results: Sequence[StopResult] = series.results
    warnings = []

    def stops(picked: list[StopResult]) -> str:
        return ", ".join(str(r.index) for r in picked)

    if wait_ecu_s > 0 and results and not results[0].ecu_ready_at_start:
        warnings.append(f"no ECU ready within {wait_ecu_s:g} s; the first stop started anyway")
    unready = [r for r in results[1:] if not r.ecu_ready_at_start]
    if wait_ecu_s > 0 and unready:  # (0: the user runs the plant without waiting for one)
        warnings.append(
            f"{len(unready)} later stop(s) started with no ECU ready ({stops(unready)}): its "
            "status was not STANDBY or ACTIVE in a row when the pause ended (in FAULT, or "
            "silent)"
        )

    silent = [r for r in results if r.commands_accepted == 0]
    if silent:
        warnings.append(
            f"the plant took no BRAKE_PRESSURE_CMD in {len(silent)} stop(s) ({stops(silent)}): "
            "the ECU sent none on the DBC's id, or all were rejected; the driver braked alone"
        )

    def unauthentic_of(r: StopResult) -> int:  # refused by the MAC, or unsearched while lost
        return r.rejected_commands.get("auth", 0) + r.rejected_commands.get("resync", 0)

    def held_off_of(r: StopResult) -> int:  # two senders of commands
        return r.rejected_commands.get("conflict", 0)

    holdoff = f"{CONFLICT_HOLDOFF_PERIODS} command periods"
    for count_of, what, why in (
        (
            unauthentic_of,
            "commands failed SecOC authentication",
            "the two processes' keys differ, the ECU has none, or a forger",
        ),
        (
            held_off_of,
            "commands repeated an alive counter with other bytes",
            "a second sender of BRAKE_PRESSURE_CMD (a spoofer, or two ECUs); after each, no "
            f"command set the brake for {holdoff}, the driver braked",
        ),
    ):
        picked = [r for r in results if count_of(r)]
        if picked:
            first = picked[0]
            warnings.append(
                f"{what} in {len(picked)} stop(s) ({stops(picked)}; stop {first.index}: "
                f"{count_of(first)}): {why}"
            )
    never = [r for r in results if r.commands_accepted and r.ecu_control_s == 0.0]
    if never:
        why = (
            "each had AbsActive 0 or PressureCmdInvalid 1 (an ECU in FAULT or STANDBY, see its "
            "stderr, or one with no ABS, --controller none)"
            if not any(held_off_of(r) for r in never)
            else "held off by conflicts (above), or each had AbsActive 0 or PressureCmdInvalid 1"
        )
        warnings.append(
            f"the ECU's commands never set the brake in {len(never)} stop(s) ({stops(never)}): "
            f"{why}; ECU in control 0.000 s, the driver braked alone"
        )
    timed_out = [r for r in results if r.command_timeouts and r.commands_accepted]
    if timed_out:
        first = timed_out[0]
        warnings.append(
            f"the ECU's commands timed out in {len(timed_out)} stop(s) ({stops(timed_out)}): "
            f"it went silent or late; stop {first.index}: {first.command_timeouts} timeout(s), "
            f"driver fallback {first.driver_fallback_s:.3f} s, ECU in control "
            f"{first.ecu_control_s:.3f} s"
        )
    late = [r for r in results if r.schedule_late]
    if late:
        first = late[0]
        assert first.lateness_p90_ms is not None
        warnings.append(
            f"the plant's schedule was late in {len(late)} stop(s) ({stops(late)}): stop "
            f"{first.index}: tick lateness p90 {first.lateness_p90_ms:.2f} ms; the ECU's inputs "
            "had that jitter, the distances are no measurement at the nominal timing"
        )
    period_ns = series.wheel_speed_period_ns
    p90_ns = stats.lateness_percentile_ns(LATE_PERCENTILE)
    if not late and stats.ticks and schedule_late(p90_ns, period_ns):
        warnings.append(schedule_late_detail(p90_ns, period_ns))
    if series.foreign_on_own_ids:
        warnings.append(foreign_frames_detail(series.foreign_on_own_ids, stats.echoes_forgotten))
    return warnings
