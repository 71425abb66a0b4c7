"""A campaign against an ECU on a real bus, on the wall clock (``brake-jitter --target bus``):
:func:`run_bus` runs the cases one after the other, :func:`report_bus_faults` reports the runs
that were not whole measurements.

The ECU on the bus runs on from case to case, so each case begins as ``brake-plant``'s stops
do (:class:`BusCase`): the car stands parked with the pedal released on alive counters that run
on across the campaign (:class:`tools.common.parked.ParkedCar`) for ``--pause-s``, then until
the ECU is ready (:mod:`tools.common.ecu_readiness`) or ``--wait-ecu-s`` more have passed, and
only then the case's stop starts, its plant time 0 there: no case boundary shows the ECU a
counter jump or a silence, so no case begins in a FAULT the previous one left (the driver
braking alone at its start).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any, cast

from dbc.frame import Frame
from plant.node import PlantNode, published_ids
from tools.campaign import trace
from tools.campaign.bus_watch import report_plant_watch, warn_cases
from tools.campaign.cases import Case
from tools.campaign.criteria import Criteria, evaluate
from tools.campaign.inject import FaultInjector
from tools.campaign.records import JitterRow, WallStats
from tools.campaign.runner import CampaignError, Progress, Row, log_of
from tools.common.ecu_readiness import EcuReadiness
from tools.common.parked import ParkedCar
from tools.common.plant_watch import LATE_PERCENTILE, ControlTimes, schedule_late
from tools.common.records import Absent
from vbus.errors import one_line
from vbus.wall import BUS_GONE, MAX_DURATION, STOPPED

#: Defaults of ``--pause-s`` and ``--wait-ecu-s`` (brake-plant's): the standstill before each
#: case, and how much longer it waits for a ready ECU.
PAUSE_S = 1.0
WAIT_ECU_S = 10.0


class OnRunningCounters:
    """A case's plant with its frames on the campaign's running alive counters
    (:meth:`tools.common.parked.ParkedCar.renumber`), for the fault injector to host: the
    content fault acts on what a real sender would send, so a frozen counter stays frozen, a
    replayed frame is an old one and a corrupted CRC stays wrong."""

    def __init__(self, plant: PlantNode, car: ParkedCar) -> None:
        self._plant = plant
        self._car = car

    @property
    def finished(self) -> bool:
        """The plant's stop is over."""
        return self._plant.finished

    def next_deadline_ns(self) -> int | None:
        """The plant's deadline."""
        return self._plant.next_deadline_ns()

    def on_tick(self, now_ns: int) -> list[Frame]:
        """The plant's tick, renumbered."""
        return self._car.renumber(self._plant.on_tick(now_ns))

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """The plant's answer, renumbered."""
        return self._car.renumber(self._plant.on_frame(frame, now_ns))


class BusCase:
    """One case on a real bus as one node (module docstring): parked until the ECU is ready,
    then the case's plant behind its injector.

    Parameters
    ----------
    injector
        The case's plant (:class:`OnRunningCounters` on ``car``'s counters) behind its fault
        injector; its time starts at 0 with the stop.
    car
        The parked car on the campaign's running counters (parked from node time 0).
    readiness
        This case's judge of the ECU's readiness, fed every ``ECU_STATUS`` and, while the car
        stands parked, every ``BRAKE_PRESSURE_CMD`` (verified with SecOC on).
    pause_ns, wait_ns
        The stop starts once the ECU is ready from ``pause_ns`` on, at ``pause_ns + wait_ns``
        at the latest (0 and 0: at once).
    max_stop_ns
        The stop ends after this long if the car has not stopped (:attr:`timed_out`), at a tick
        or a frame: the plant's own limit (:func:`run_bus`: the case's ``--max-s`` too) is
        never reached first.
    own_ids
        The ids the plant sends (:func:`plant.node.published_ids`): a frame on one received
        while parked is another sender's, counted in :attr:`foreign_on_own_ids_parked` (the
        plant counts those of the stop).
    """

    def __init__(
        self,
        injector: FaultInjector,
        car: ParkedCar,
        readiness: EcuReadiness,
        pause_ns: int,
        wait_ns: int,
        max_stop_ns: int,
        own_ids: frozenset[int] = frozenset(),
    ) -> None:
        self._injector = injector
        self._own_ids = own_ids
        #: Frames on the plant's ids received while parked (another sender's).
        self.foreign_on_own_ids_parked = 0
        self._car = car
        self._readiness = readiness
        self._ready_from_ns = pause_ns
        self._start_by_ns = pause_ns + wait_ns
        self._max_stop_ns = max_stop_ns
        #: Node time at which the stop started (None: still parked).
        self.start_ns: int | None = None
        #: Whether the ECU was ready as the stop started (None: not started).
        self.ecu_ready_at_start: bool | None = None
        #: True if the stop ran out of ``max_stop_ns``.
        self.timed_out = False
        self._pause_over = False  # a tick came at or after the pause's end
        car.park(0)

    @property
    def finished(self) -> bool:
        """The stop is over: the car stopped, or its time is up."""
        return self.start_ns is not None and (self._injector.finished or self.timed_out)

    def next_deadline_ns(self) -> int | None:
        """The stop's deadline (shifted) or its end; while parked the next parked frame, the
        end of the pause and the latest start."""
        start = self.start_ns
        if start is not None:
            if self.finished:
                return None
            inner = self._injector.next_deadline_ns()
            end = start + self._max_stop_ns
            return end if inner is None else min(inner + start, end)
        times = [self._car.next_due_ns(), self._start_by_ns]
        if not self._pause_over and self._ready_from_ns < self._start_by_ns:
            times.append(self._ready_from_ns)  # the stop may start there; a tick must come
        return min(t for t in times if t is not None)

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Run the stop, or stand parked and start it when it is time."""
        start = self.start_ns
        if start is not None:
            if now_ns - start >= self._max_stop_ns:
                self.timed_out = True
                return []
            return self._injector.on_tick(now_ns - start)
        if now_ns >= self._start_by_ns or self._may_start(now_ns):
            return self._start(now_ns)
        self._pause_over = now_ns >= self._ready_from_ns
        return self._car.frames(now_ns)

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Note the ECU's status (and while parked, with SecOC, its commands); give the stop
        every frame."""
        start = self.start_ns
        self._readiness.on_frame(frame, now_ns, parked=start is None)
        if start is None:
            if not frame.is_extended_id and frame.arbitration_id in self._own_ids:
                self.foreign_on_own_ids_parked += 1
            return self._start(now_ns) if self._may_start(now_ns) else []
        if now_ns - start >= self._max_stop_ns:  # the plant's own limit, reached here first
            self.timed_out = True
            return []
        return self._injector.on_frame(frame, now_ns - start)

    def _may_start(self, now_ns: int) -> bool:
        return now_ns >= self._ready_from_ns and self._readiness.ready(now_ns)

    def _start(self, now_ns: int) -> list[Frame]:
        self._car.leave()
        self.start_ns = now_ns
        self.ecu_ready_at_start = self._readiness.ready(now_ns)
        # The stop's first status is judged against the counter readiness last saw, so that a
        # stale or repeated one is refused as it would have been while parked.
        self._injector.follow_status(self._readiness.status_stream)
        return self._injector.on_tick(0)


def run_bus(
    cases: Sequence[Case],
    criteria: Criteria,
    args: Any,
    stop: Any,
    progress: Progress | None = None,
    on_row: Callable[[list[Row]], object] | None = None,
) -> list[Row]:
    """Run ``cases`` one after the other against an ECU on a real bus, on the wall clock.

    Our plant (behind :class:`tools.campaign.inject.FaultInjector` with send-side impairments) is
    hosted by :class:`vbus.wall.WallRunner` on the bus of the shared flags ``args``; a stop
    request ends the campaign at once: the case it interrupts has no row (it was not run, not
    judged: an interrupted stop is no verdict on the ECU), and no case starts after it. A bus
    that is gone ends the campaign after the current case (the case's row says so:
    ``wall.stop_reason``). The ECU must be configured for each case's
    ``WHEEL_SPEED`` period; background load is not injected on a real bus. Each stop ends
    ``args.max_s`` after its start if the car still moves (its plant's limit too, not the
    simulated target's :data:`tools.common.presets.MAX_RUN_S`). ``args.log``
    (a path template) logs each case to :func:`tools.campaign.cases.case_log_path`.
    ``args.secoc_key``: SecOC with that key file, one freshness state for the whole campaign
    (the ECU's runs on across cases), persisted as ``brake-plant`` does. ``on_row`` is given
    the rows so far after each case (the caller saves them).

    Raises
    ------
    CampaignError
        A case raised: the rows of the cases before it (given to ``on_row`` already).
    """
    from dbc.codec import Codec
    from tools.campaign.cases import INPUTS, make_plant, record
    from tools.campaign.send_impairment import SendImpairment
    from vbus.cli_common import log_channel_from_args, open_bus_from_args
    from vbus.clock import MonotonicClock
    from vbus.secoc_store import SecOcHost, secoc_from_args, warn_unauthenticated
    from vbus.wall import WallRunner

    rows: list[Row] = []
    with secoc_from_args(
        args, Codec(), "brake-jitter", ["BRAKE_DEMAND"], ["BRAKE_PRESSURE_CMD"]
    ) as secoc:
        context = None if secoc is None else secoc[0]
        pause_s = getattr(args, "pause_s", PAUSE_S)
        wait_s = getattr(args, "wait_ecu_s", WAIT_ECU_S)
        counters: dict[str, int] = {}  # the plant's alive counters, running on across the cases
        bus = None
        try:
            bus = open_bus_from_args(args)
            if secoc is None:
                warn_unauthenticated("brake-jitter")
            for i, case in enumerate(cases):
                if stop.requested:
                    break
                try:
                    codec = Codec()
                    samples = trace.BoundedTrace(trace.TRACE_SAMPLES_MAX)
                    times = ControlTimes()
                    plant = make_plant(case, codec, samples, context, args.max_s, also=times)
                    times.bind(plant)
                    profile = case.perturbation.timing_profile(case.seed)
                    impair = SendImpairment(
                        {n: profile.message(n) for n in INPUTS}, codec, case.seed
                    )
                    car = ParkedCar(plant.config, codec, context, counters)
                    injector = FaultInjector(
                        OnRunningCounters(plant, car),
                        codec,
                        case.perturbation.content_fault(),
                        impair,
                        case.seed,
                        plant.config.max_delta_counter,
                    )
                    cmd_spec = codec.secoc_spec("BRAKE_PRESSURE_CMD")
                    receiver = (
                        None if context is None or cmd_spec is None else context.receiver(cmd_spec)
                    )
                    readiness = EcuReadiness.of_plant(plant.config, codec, receiver)
                    node = BusCase(
                        injector,
                        car,
                        readiness,
                        round(pause_s * 1e9),
                        round(wait_s * 1e9),
                        round(args.max_s * 1e9),
                        published_ids(plant.config, codec),
                    )
                    log_path = log_of(args.log, i, case)
                    hosted: Any = node if secoc is None else SecOcHost(node, secoc[1])
                    runner = WallRunner(
                        hosted, bus, MonotonicClock(), log_path,
                        stop_when=_finished(node),
                        # A backstop: the case ends itself max_s after its stop started.
                        max_duration_ns=round((pause_s + wait_s + args.max_s + 1.0) * 1e9),
                        log_channel=log_channel_from_args(args),
                    )  # fmt: skip
                    forget = stop.on_stop(runner.stop)
                    try:
                        stats = runner.run()
                    finally:
                        forget()  # the case's runner, node and trace are not kept after it
                    if stats.stop_reason == STOPPED and stop.requested:
                        # Interrupted: not a measurement of the ECU, whatever it would say. The
                        # case was not run, as those after it (the caller says how many).
                        break
                    rec = record(plant, injector, samples)
                    rec.dropped_inputs = impair.dropped
                    rec.lost_fault_times_ns = injector.lost_fault_times_ns(impair.lost)
                    rec.commands_accepted = plant.commands_accepted
                    rec.commands_rejected = dict(plant.rejected)
                    rec.status_refused = injector.recording.status_refused
                    rec.wall = WallStats(
                        ticks=stats.ticks,
                        late_ticks=stats.late_ticks,
                        lateness_p50_ns=stats.lateness_percentile_ns(50),
                        lateness_p99_ns=stats.lateness_percentile_ns(99),
                        stop_reason=MAX_DURATION if node.timed_out else stats.stop_reason,
                        stop_detail=stats.stop_detail,
                        log_error=stats.log_error or None,
                        log_unwritten=stats.log_unwritten,
                        ecu_ready_at_start=bool(node.ecu_ready_at_start),
                        stop_started_s=None if node.start_ns is None else node.start_ns / 1e9,
                        rx_kernel_dropped=stats.rx_kernel_dropped,
                        rx_drained_at_stop=stats.rx_drained_at_stop,
                        trace_samples_beyond_limit=samples.beyond_limit,
                        foreign_on_own_ids=plant.foreign_on_own_ids
                        + node.foreign_on_own_ids_parked,
                        schedule_late=schedule_late(
                            stats.lateness_percentile_ns(LATE_PERCENTILE),
                            round(case.perturbation.period_ms * 1e6),
                        ),
                        lateness_p90_ns=stats.lateness_percentile_ns(LATE_PERCENTILE),
                        ecu_control_s=times.ecu_control_s,
                        driver_fallback_s=times.driver_fallback_s,
                        command_timeouts=plant.command_timeouts,
                    )
                    rows.append(evaluate(case, rec, criteria))
                except Exception as exc:  # the plant, the injector, the runner, the log
                    raise CampaignError(f"case {case.key}: {one_line(exc)}", rows) from exc
                if on_row is not None:
                    on_row(rows)
                if progress is not None:
                    progress(i + 1, len(cases))
                if stats.stop_reason == BUS_GONE:
                    break  # every later case would wait BUS_GONE_NS on the same dead bus
        finally:
            if bus is not None:
                bus.shutdown()
    return rows


def report_bus_faults(
    rows: Sequence[Row], log_template: str | None, waited_for_ecu: bool = True
) -> str | None:
    """The runs of :func:`run_bus` that were not whole measurements, as brake-ecu and
    brake-plant report them: one ``error:`` line for a bus that is gone (it ended the campaign:
    returns :data:`vbus.wall.BUS_GONE`, the ``stopped_by`` of the results) and one for the
    cases whose ``--log`` failed (the runs went on; None returned); a warning each for the
    cases in which the ECU sent no command or the plant took none of its commands, those in
    which every status received failed its checks and, if the cases waited for a ready ECU
    (``waited_for_ecu``: a pause or a wait was given), those whose stop started with none
    ready."""
    walls = [
        (r.case.key, r.wall)
        for r in rows
        if isinstance(r, JitterRow) and not isinstance(r.wall, Absent)
    ]
    unlogged = [(key, wall) for key, wall in walls if wall.log_error is not None]
    if unlogged:
        key, first = unlogged[0]
        lost_records = sum(wall.log_unwritten for _, wall in unlogged)
        print(
            f"brake-jitter: error: --log {log_template}: {len(unlogged)} case(s) not logged whole "
            f"({lost_records} records not written), the first {key}: {first.log_error}",
            file=sys.stderr,
        )
    _report_refused_commands(rows)
    if waited_for_ecu:
        _report_unready(rows)
    _report_refused_status(rows)
    report_plant_watch(rows)
    warn_cases(
        rows,
        lambda r: not isinstance(r.wall, Absent) and r.wall.trace_samples_beyond_limit != 0,
        _trace_cut,
    )
    gone = next((wall for _, wall in walls if wall.stop_reason == BUS_GONE), None)
    if gone is None:
        return None
    print(f"brake-jitter: error: {BUS_GONE}: {gone.stop_detail}", file=sys.stderr)
    return BUS_GONE


def _trace_cut(row: JitterRow) -> str:
    wall = cast(WallStats, row.wall)
    return (
        f"case(s) in which the plant's trace outgrew its bound, the first {row.case.key}: "
        f"{wall.trace_samples_beyond_limit} samples past the {trace.TRACE_SAMPLES_MAX} kept: not "
        "judged on the whole trace"
    )


def _report_refused_commands(rows: Sequence[Row]) -> None:
    """One warning for the bus cases whose ECU sent no command at all, one for those whose
    ECU sent commands of which the plant took none: their verdicts judge the driver braking
    alone, not that ECU's control (an ECU ready but silent; a DBC or SecOC key that does not
    fit, a counter that never runs)."""
    warn_cases(
        rows,
        lambda r: r.metrics.commands_received == 0,
        lambda r: (
            f"case(s) in which the ECU sent no BRAKE_PRESSURE_CMD, the first {r.case.key}: "
            "their verdicts judge the driver braking alone"
        ),
    )

    def refused(r: JitterRow) -> str:
        m = r.metrics
        reasons = {k: n for k, n in sorted(cast(dict[str, int], m.commands_rejected).items()) if n}
        return (
            f"case(s) in which the plant took none of the ECU's commands, the first "
            f"{r.case.key}: {m.commands_received} received, rejected {reasons}; do the ECU's "
            "frames fit the DBC (and the SecOC key)?"
        )

    warn_cases(
        rows,
        lambda r: r.metrics.commands_received > 0 and r.metrics.commands_accepted == 0,
        refused,
    )


def _report_refused_status(rows: Sequence[Row]) -> None:
    """One warning for the bus cases in which ECU_STATUS frames came and every one failed its
    checks: their criteria read no status at all (a DBC that does not fit, another data id)."""
    warn_cases(
        rows,
        lambda r: (
            r.metrics.status_frames == 0
            and isinstance(r.metrics.status_refused, int)
            and r.metrics.status_refused > 0
        ),
        lambda r: (
            f"case(s) in which every ECU_STATUS received failed its checks, the first "
            f"{r.case.key}: {r.metrics.status_refused} refused; do the ECU's frames fit the DBC?"
        ),
    )


def _report_unready(rows: Sequence[Row]) -> None:
    """One warning for the bus cases whose stop started because the wait for a ready ECU ran
    out (as brake-plant warns of its first stop): that ECU did not say it was ready."""
    warn_cases(
        rows,
        lambda r: not isinstance(r.wall, Absent) and r.wall.ecu_ready_at_start is False,
        lambda r: (
            "case(s) started with no ECU ready when the wait for it ran out, the first "
            f"{r.case.key}"
        ),
    )


def _finished(node: BusCase) -> Callable[[], bool]:
    """``node.finished`` as a predicate bound to this node (not the loop variable)."""
    return lambda: node.finished
