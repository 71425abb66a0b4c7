"""A case of ``brake-jitter --target bus`` as one node (:class:`BusCase`): parked until the ECU
is ready, then the case's plant behind its injector on the campaign's running alive counters
(:class:`OnRunningCounters`); :class:`BuiltCase` builds it and makes its record once it ran
(:func:`tools.campaign.bus.run_bus` hosts it)."""

from __future__ import annotations

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import SecOcContext
from plant.node import PlantNode, published_ids
from tools.campaign import cases, trace
from tools.campaign.cases import INPUTS, Case, RunRecord
from tools.campaign.inject import FaultInjector
from tools.campaign.records import WallStats
from tools.campaign.send_impairment import SendImpairment
from tools.common.ecu_readiness import EcuReadiness
from tools.common.parked import ParkedCar
from tools.common.plant_watch import LATE_PERCENTILE, ControlTimes, schedule_late
from vbus.wall import MAX_DURATION
from vbus.wall import WallStats as WallRunnerStats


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
        self._parked_again = False
        car.park(0)

    @property
    def finished(self) -> bool:
        """The stop is over: the car stopped, or its time is up."""
        return self.start_ns is not None and (self._injector.finished or self.timed_out)

    @property
    def parked_again(self) -> bool:
        """The stop is over and the car, parked again at once, sent its first frames: the case
        is done (what follows it, the parked car between two cases, keeps their period)."""
        return self._parked_again

    def next_deadline_ns(self) -> int | None:
        """The stop's deadline (shifted) or its end; while parked the next parked frame, the
        end of the pause and the latest start."""
        start = self.start_ns
        if start is not None:
            if self.finished:
                return None if self._parked_again else self._car.next_due_ns()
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
            if self.finished:
                self._parked_again = True
                return self._car.frames(now_ns)
            if now_ns - start >= self._max_stop_ns:
                self.timed_out = True
                self._car.park(now_ns + 1)
                return []
            return self._parked_if_over(self._injector.on_tick(now_ns - start), now_ns)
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
        if self.finished:
            return []
        if now_ns - start >= self._max_stop_ns:  # the plant's own limit, reached here first
            self.timed_out = True
            self._car.park(now_ns + 1)
            return []
        return self._parked_if_over(self._injector.on_frame(frame, now_ns - start), now_ns)

    def _parked_if_over(self, frames: list[Frame], now_ns: int) -> list[Frame]:
        """``frames``, the car parked again from just after ``now_ns`` if the stop is over."""
        if self.finished:
            self._car.park(now_ns + 1)  # strictly after: the runner ticked at now_ns
        return frames

    def _may_start(self, now_ns: int) -> bool:
        return now_ns >= self._ready_from_ns and self._readiness.ready(now_ns)

    def _start(self, now_ns: int) -> list[Frame]:
        self._car.leave()
        self.start_ns = now_ns
        self.ecu_ready_at_start = self._readiness.ready(now_ns)
        # The stop's first status is judged against the counter readiness last saw, so that a
        # stale or repeated one is refused as it would have been while parked.
        self._injector.follow_status(self._readiness.status_stream)
        return self._parked_if_over(self._injector.on_tick(0), now_ns)


class BuiltCase:
    """A bus case as :func:`tools.campaign.bus.run_bus` hosts it, :attr:`node`: its plant
    behind its injector on the campaign's running ``counters``, parked ``pause_s`` and up to
    ``wait_s`` more before the stop; and what its row is made of (:meth:`record`)."""

    def __init__(
        self,
        case: Case,
        counters: dict[str, int],
        context: SecOcContext | None,
        max_s: float,
        pause_s: float,
        wait_s: float,
    ) -> None:
        self.case = case
        codec = Codec()
        self.samples = trace.BoundedTrace(trace.TRACE_SAMPLES_MAX)
        #: Echoes the campaign's echo filter forgot during the case (its runner's caller sets
        #: it: the filter is the campaign's, its count runs on across the cases).
        self.echoes_forgotten = 0
        self.times = ControlTimes()
        self.plant = plant = cases.make_plant(
            case, codec, self.samples, context, max_s, also=self.times
        )
        self.times.bind(plant)
        profile = case.perturbation.timing_profile(case.seed)
        self.impair = SendImpairment({n: profile.message(n) for n in INPUTS}, codec, case.seed)
        self.car = ParkedCar(plant.config, codec, context, counters)
        self.injector = FaultInjector(
            OnRunningCounters(plant, self.car),
            codec,
            case.perturbation.content_fault(),
            self.impair,
            case.seed,
            plant.config.max_delta_counter,
        )
        cmd_spec = codec.secoc_spec("BRAKE_PRESSURE_CMD")
        receiver = None if context is None or cmd_spec is None else context.receiver(cmd_spec)
        self.node = BusCase(
            self.injector,
            self.car,
            EcuReadiness.of_plant(plant.config, codec, receiver),
            round(pause_s * 1e9),
            round(wait_s * 1e9),
            round(max_s * 1e9),
            published_ids(plant.config, codec),
        )

    def record(self, stats: WallRunnerStats) -> RunRecord:
        """The case's record after its node ran (``stats``: its runner's)."""
        plant, injector, impair = self.plant, self.injector, self.impair
        samples, times, node = self.samples, self.times, self.node
        rec = cases.record(plant, injector, samples)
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
            foreign_on_own_ids=plant.foreign_on_own_ids + node.foreign_on_own_ids_parked,
            echoes_forgotten=self.echoes_forgotten,
            schedule_late=schedule_late(
                stats.lateness_percentile_ns(LATE_PERCENTILE),
                round(self.case.perturbation.period_ms * 1e6),
            ),
            lateness_p90_ns=stats.lateness_percentile_ns(LATE_PERCENTILE),
            ecu_control_s=times.ecu_control_s,
            driver_fallback_s=times.driver_fallback_s,
            command_timeouts=plant.command_timeouts,
        )
        return rec
