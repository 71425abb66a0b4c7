"""A series of stops of the plant as one node: the body of ``brake-plant --stops N``.

A series is hosted as one node, :class:`StopSeries`, on one bus and one log: each stop is a
fresh :class:`plant.node.PlantNode` whose time is shifted to the instant the stop starts.
Between stops the car stands parked with the pedal released for ``--pause-s``, publishing on
alive counters that run on across stops (:class:`tools.common.parked.ParkedCar`: a silent
pause, or counters restarting at 0, would make the ECU's receive supervision fail and the next
stop would begin with the ECU in FAULT). A released pedal resets the ECU's controller, so every
stop of a series starts alike.

The first stop starts once the ECU is ready (:mod:`tools.common.ecu_readiness`: an
E2E-consistent run of ``ECU_STATUS`` frames saying STANDBY or ACTIVE and, with SecOC, an
authenticated ``BRAKE_PRESSURE_CMD``), or when the wait is over; later stops start after the
pause, and each result says whether the ECU was ready as it started. The status frames
rejected on the way are counted per stop (those since the previous stop ended) and for the
series. At the instant a stop starts its own first frames are the car's samples: no parked
frame is sent then (the ECU would see the car standing and at speed at once).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import SecOcContext
from plant.config import PlantConfig
from plant.node import PlantNode, published_ids, require_wire_ranges
from tools.common.ecu_readiness import STATUS_REJECTIONS, EcuReadiness
from tools.common.parked import ParkedCar
from tools.common.plant_watch import ControlTimes

_MS = 1_000_000
_S = 1_000_000_000

#: Why a stop did not complete (``StopResult.incomplete_reason``, the NOT COMPLETED line).
REASON_MAX_STOP = "--max-stop-s reached"
REASON_TIMEOUT = "--timeout-s reached"


@dataclass
class StopResult:
    """One stop of a series (SI units; times of the plant's physics)."""

    index: int
    completed: bool
    stopping_distance_m: float | None
    stop_time_s: float | None
    distance_at_end_m: float
    speed_at_end_m_s: float
    commands_accepted: int
    rejected_commands: dict[str, int]
    #: Time the hydraulics followed the driver because no valid command held (the ECU absent,
    #: restarting or late) [s].
    driver_fallback_s: float
    started_at_s: float
    ecu_ready_at_start: bool
    #: ``ECU_STATUS`` frames rejected since the previous stop ended (or the series began), by
    #: reason (:data:`tools.common.ecu_readiness.STATUS_REJECTIONS`).
    rejected_status: dict[str, int] = field(default_factory=dict)
    #: Why the stop did not complete (:data:`REASON_MAX_STOP`, :data:`REASON_TIMEOUT`,
    #: ``"stopped by SIGINT"``, ...); None when it did.
    incomplete_reason: str | None = None
    #: Time the ECU controlled the hydraulics (:meth:`plant.node.PlantNode.ecu_controls`: a
    #: valid command held with ``AbsActive`` 1 and ``PressureCmdInvalid`` 0; the wheel pressure
    #: then the command, capped by the driver's in conventional hydraulics) [s]. The rest of
    #: the stop, less :attr:`driver_fallback_s`, the ECU handed the brake back to the driver.
    ecu_control_s: float = 0.0
    #: Measurements the plant sent at their DBC range's end, invalid where they have a validity
    #: bit (:attr:`plant.node.PlantNode.saturated`), by ``MESSAGE.signal``: none while the
    #: DBC's ranges carry the stop.
    saturated_measurements: dict[str, int] = field(default_factory=dict)
    #: Frames received during the stop on an id the plant sends (WHEEL_SPEED, BRAKE_DEMAND,
    #: PLANT_STATE, LONG_ACCEL when estimated): not its own (its echoes never reach it), so
    #: another sender's, a bus conflict or a spoofer
    #: (:attr:`plant.node.PlantNode.foreign_on_own_ids`).
    foreign_on_own_ids: int = 0
    #: Held commands that timed out during the stop before the next one came or the stop
    #: ended (:attr:`plant.node.PlantNode.command_timeouts`): the ECU went silent or late.
    command_timeouts: int = 0
    #: The runner's p90 tick lateness over the stop, from its start to its end (brake-plant on
    #: a bus; None: not measured) [ms].
    lateness_p90_ms: float | None = None
    #: That p90 above a quarter of the WHEEL_SPEED period
    #: (:func:`tools.common.plant_watch.schedule_late`): the plant's frames went out late, the
    #: ECU saw their lateness as input jitter (None: not measured).
    schedule_late: bool | None = None


@dataclass
class _Running:
    node: PlantNode
    start_ns: int
    times: ControlTimes


class StopSeries:
    """A series of stops as one node (module docstring); the Node protocol of ``vbus``.

    Parameters
    ----------
    config
        The configuration of every stop.
    stops
        Number of stops.
    pause_ns
        Standstill between two stops.
    wait_ecu_ns
        Before the first stop, wait at most this long for the ECU to be ready (0: don't).
    codec
        Shared codec.
    on_result
        Called with each :class:`StopResult` as the stop ends (printing, saving).
    secoc
        SecOC on: every stop's node verifies commands with it, and the series secures the
        ``BRAKE_DEMAND`` it sends (renumbered or parked) with its one transmitter, so the
        freshness value runs on across stops as the alive counters do. Readiness then needs
        an authenticated ``BRAKE_PRESSURE_CMD`` too, verified between stops with the same
        context's receiver (:mod:`tools.common.ecu_readiness`).
    on_start
        Called as each stop starts, before its first frame (a runner's per-stop statistics
        start there).
    """

    def __init__(
        self,
        config: PlantConfig,
        stops: int,
        pause_ns: int,
        wait_ecu_ns: int,
        codec: Codec,
        on_result: Any = None,
        secoc: SecOcContext | None = None,
        on_start: Callable[[], None] | None = None,
    ) -> None:
        require_wire_ranges(config, codec)  # here, not at the first stop's start
        self.config = config
        self._secoc = secoc
        self.stops = stops
        self._pause_ns = pause_ns
        self._codec = codec
        self._on_result = on_result
        self._on_start = on_start
        cmd_spec = codec.secoc_spec("BRAKE_PRESSURE_CMD")
        self._cmd_rx = None if secoc is None or cmd_spec is None else secoc.receiver(cmd_spec)
        self.readiness = EcuReadiness.of_plant(config, codec, self._cmd_rx)
        # Status rejections counted when the previous stop ended (a result's are the rest).
        self._status_rejected_before = dict.fromkeys(STATUS_REJECTIONS, 0)
        # The standstill's frames and the stops' renumbering, on counters that run on.
        self._car = ParkedCar(config, codec, secoc)
        self.results: list[StopResult] = []
        self._own_ids = published_ids(config, codec)
        #: Frames on the plant's ids received while no stop ran (standing parked): another
        #: sender's, as a stop's :attr:`StopResult.foreign_on_own_ids`.
        self.foreign_on_own_ids_parked = 0
        self._ended = False
        self._running: _Running | None = None
        # While waiting or pausing: when the next stop starts.
        self._start_at_ns: int | None = wait_ecu_ns if wait_ecu_ns > 0 else 0
        self._waiting = wait_ecu_ns > 0
        # While waiting the car stands parked on the wire: an ECU left in FAULT by an earlier
        # plant recovers on these frames before the first stop, instead of during it.
        if self._waiting:
            self._car.park(0)
        self._ecu_ready_at_start = False

    # ------------------------------------------------------------------ status
    @property
    def finished(self) -> bool:
        """True after the last stop, or once :meth:`end` was called."""
        return self._ended or len(self.results) >= self.stops

    @property
    def wheel_speed_period_ns(self) -> int:
        """The ``WHEEL_SPEED`` period the series publishes at: the configured one, else the
        DBC's."""
        return self._car.periods["WHEEL_SPEED"]

    @property
    def foreign_on_own_ids(self) -> int:
        """Frames on the plant's ids from another sender over the series so far: the finished
        stops', the running stop's and those received standing parked."""
        run = self._running
        return (
            sum(r.foreign_on_own_ids for r in self.results)
            + (0 if run is None else run.node.foreign_on_own_ids)
            + self.foreign_on_own_ids_parked
        )

    @property
    def running(self) -> PlantNode | None:
        """The plant node of the stop in progress."""
        return None if self._running is None else self._running.node

    # ------------------------------------------------------------------ node protocol
    def next_deadline_ns(self) -> int | None:
        """The running stop's deadline (shifted), or the next parked frame / stop start."""
        if self.finished:
            return None
        run = self._running
        if run is not None:
            inner = run.node.next_deadline_ns()
            return None if inner is None else inner + run.start_ns
        deadlines = [t for t in (self._start_at_ns, self._car.next_due_ns()) if t is not None]
        return min(deadlines) if deadlines else None

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Run the stop in progress, or publish the standstill and start the next stop."""
        run = self._running
        if run is not None:
            out = self._car.renumber(run.node.on_tick(now_ns - run.start_ns))
            self._check_finished(now_ns)
            return out
        if self._start_at_ns is not None and now_ns >= self._start_at_ns:
            # The stop's first frames are this instant's samples. A parked frame due now too
            # would put a standing car and one at speed on the wire at the same instant: the
            # ECU would pair the standing wheel with the stop's first LONG_ACCEL and read the
            # car as decelerating at standstill (its estimator learnt an offset from that).
            return self._start(now_ns)
        return self._car.frames(now_ns)

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Give the running stop its commands; note the ECU's status and, between stops, its
        commands (:class:`EcuReadiness`); start the first stop once the ECU is ready."""
        readiness = self.readiness
        run = self._running
        readiness.on_frame(frame, now_ns, parked=run is None)
        if run is None:
            if not frame.is_extended_id and frame.arbitration_id in self._own_ids:
                self.foreign_on_own_ids_parked += 1
            if self._waiting and readiness.ready(now_ns):
                return self._start(now_ns)
            return []
        rx = self._cmd_rx
        verified = 0 if rx is None else rx.accepted
        out = self._car.renumber(run.node.on_frame(frame, now_ns - run.start_ns))
        if rx is not None and rx.accepted > verified:
            readiness.authenticated(now_ns)
        self._check_finished(now_ns)
        return out

    def end(self, reason: str) -> None:
        """The run is over: record the stop in progress, if any, as not completed for
        ``reason`` (reported through ``on_result`` like a stop that ran out of
        ``--max-stop-s``); nothing runs after."""
        run = self._running
        self._ended = True
        self._start_at_ns = None
        self._car.leave()
        if run is not None:
            self._record(run, reason)

    # ------------------------------------------------------------------ internals
    def _start(self, now_ns: int) -> list[Frame]:
        self._waiting = False
        self._start_at_ns = None
        self._car.leave()
        times = ControlTimes()
        node = PlantNode(self.config, codec=self._codec, trace=times, secoc=self._secoc)
        times.bind(node)
        self._running = _Running(node, now_ns, times)
        self._ecu_ready_at_start = self.readiness.ready(now_ns)
        if self._on_start is not None:
            self._on_start()
        out = self._car.renumber(node.on_tick(0))
        self._check_finished(now_ns)
        return out

    def _check_finished(self, now_ns: int) -> None:
        run = self._running
        if run is None or not run.node.finished:
            return
        # A finished node without a stopping distance ran out of its time (--max-stop-s).
        self._record(run, None if run.node.stopping_distance_m is not None else REASON_MAX_STOP)
        if not self.finished:
            # Strictly after now: a runner that just ticked at now_ns wants a later deadline.
            self._start_at_ns = now_ns + max(self._pause_ns, 1)
            self._car.park(now_ns + 1)

    def _record(self, run: _Running, incomplete_reason: str | None) -> None:
        """The stop of ``run`` is over: its result, kept and handed to ``on_result``."""
        node = run.node
        result = StopResult(
            index=len(self.results) + 1,
            completed=incomplete_reason is None,
            stopping_distance_m=node.stopping_distance_m,
            stop_time_s=node.stop_time_s,
            distance_at_end_m=node.state.distance_m,
            speed_at_end_m_s=node.state.v_m_s,
            commands_accepted=node.commands_accepted,
            rejected_commands=dict(node.rejected),
            driver_fallback_s=run.times.driver_fallback_s,
            started_at_s=run.start_ns / 1e9,
            ecu_ready_at_start=self._ecu_ready_at_start,
            rejected_status=self._status_rejected_since_last_stop(),
            incomplete_reason=incomplete_reason,
            ecu_control_s=run.times.ecu_control_s,
            saturated_measurements=node.saturated,
            foreign_on_own_ids=node.foreign_on_own_ids,
            command_timeouts=node.command_timeouts,
        )
        self.results.append(result)
        self._running = None
        if self._on_result is not None:
            self._on_result(result)

    def _status_rejected_since_last_stop(self) -> dict[str, int]:
        total = self.readiness.status_rejected
        since = {k: n - self._status_rejected_before[k] for k, n in total.items()}
        self._status_rejected_before = dict(total)
        return since


def result_line(result: StopResult, limit_m: float, actuator_limit_m: float | None) -> str:
    """The one line printed per stop."""
    head = f"stop {result.index}: "
    if result.completed and result.stopping_distance_m is not None:
        assert result.stop_time_s is not None
        head += f"{result.stopping_distance_m:.2f} m in {result.stop_time_s:.3f} s"
    else:
        why = f" ({result.incomplete_reason})" if result.incomplete_reason else ""
        head += (
            f"NOT COMPLETED{why}: {result.speed_at_end_m_s * 3.6:.1f} km/h after "
            f"{result.distance_at_end_m:.2f} m"
        )
    head += f"; closed-form limit {limit_m:.2f} m"
    if actuator_limit_m is not None:
        head += f", actuator-limited {actuator_limit_m:.2f} m"
    head += (
        f"; commands {result.commands_accepted}, ECU in control {result.ecu_control_s:.3f} s, "
        f"driver fallback {result.driver_fallback_s:.3f} s"
    )
    rejected = sum(result.rejected_commands.values())
    if rejected:
        head += f", rejected {rejected}"
    rejected_status = sum(result.rejected_status.values())
    if rejected_status:
        head += f", ECU_STATUS rejected {rejected_status}"
    saturated = sum(result.saturated_measurements.values())
    if saturated:
        head += f", measurements beyond the DBC's range {saturated}"
    if result.command_timeouts:
        head += f", command timeouts {result.command_timeouts}"
    if result.foreign_on_own_ids:
        head += f", frames on our ids from another sender {result.foreign_on_own_ids}"
    if result.schedule_late:
        head += f", LATE SCHEDULE (tick lateness p90 {result.lateness_p90_ms:.2f} ms)"
    return head
