"""The parked car kept on the wire between two bus cases (:func:`tools.campaign.bus.run_bus`).

Between two cases the campaign finishes one (its record, its criteria, the results file saved
and flushed to disk) and sets the next one up (its plant, its log, its runner): tens of ms on a
loaded host, as long as the ECU's receive timeout (4 ``WHEEL_SPEED`` periods). A bus silent that
long puts the ECU under test in FAULT at every case boundary, a receive-timeout DTC per case
that the campaign, not the ECU, caused. So from the moment one case's runner returns until the
next case's runner starts, :class:`ParkedBetween` hosts the parked car (the finished case's
:class:`tools.common.parked.ParkedCar`: its periods, its running counters, its SecOC
transmitter) on the same bus with a runner of its own on a thread, sending its frames on their
schedule. The next case's runner ends it as it starts, once its log is open and its heap
collected (:class:`HandOverClock`): the bus is silent only for the hand-over itself. The frames
sent and received between two cases are in no case's log and judged by no case.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import can

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import SecOcContext
from plant.config import PlantConfig
from tools.common.ecu_readiness import EcuReadiness
from tools.common.parked import ParkedCar
from vbus.clock import Clock, MonotonicClock
from vbus.errors import one_line
from vbus.wall import WallRunner

log = logging.getLogger(__name__)

#: A frame received between two cases, at its node time.
Verify = Callable[[Frame, int], None]

START_POLL_S = 0.001
"""How often :meth:`ParkedBetween.start` looks whether its runner ended without a tick."""


def command_verifier(
    codec: Codec, context: SecOcContext | None, config: PlantConfig
) -> Verify | None:
    """With SecOC on, what keeps the campaign's ``BRAKE_PRESSURE_CMD`` receiver in step while
    the car (of ``config``) stands parked between two cases: each command is verified as a
    parked plant verifies them (:meth:`tools.common.ecu_readiness.EcuReadiness.on_idle_command`:
    CRC and length first, its freshness value taken when authentic); else None. The ECU
    commands on between the cases (the parked car's ``WHEEL_SPEED`` goes on): a receiver left
    behind by more than its truncated freshness value bridges would meet the next case's
    first commands unsynchronised. One a parked phase (its node time starts at 0)."""
    spec = None if context is None else codec.secoc_spec("BRAKE_PRESSURE_CMD")
    if context is None or spec is None:
        return None
    readiness = EcuReadiness.of_plant(config, codec, context.receiver(spec))
    ident = codec.frame_id("BRAKE_PRESSURE_CMD")

    def verify(frame: Frame, now_ns: int) -> None:
        if not frame.is_extended_id and frame.arbitration_id == ident:
            readiness.on_idle_command(frame, now_ns)

    return verify


class ParkedNode:
    """The parked car as a node: its frames on their schedule from node time 0, frames
    received ignored but for ``verify`` (:func:`command_verifier`); :attr:`finished` after the
    first tick once :attr:`last` is set (the runner ends right after it sent frames, not a
    period after)."""

    def __init__(self, car: ParkedCar, verify: Verify | None = None) -> None:
        self._car = car
        self._verify = verify
        #: Set (from another thread): the next tick is the last.
        self.last = False
        #: The last tick was made.
        self.finished = False
        #: Set at the first tick.
        self.ticked = threading.Event()
        car.park(0)

    def next_deadline_ns(self) -> int | None:
        """When the next parked frame is due."""
        return self._car.next_due_ns()

    def on_tick(self, now_ns: int) -> list[Frame]:
        """The parked frames due at ``now_ns``."""
        self.finished = self.last
        self.ticked.set()
        return self._car.frames(now_ns)

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Nothing but ``verify``: between two cases no frame is judged."""
        if self._verify is not None:
            self._verify(frame, now_ns)
        return []


class ParkedBetween:
    """The parked ``car`` sent on ``bus`` from :meth:`start` to :meth:`end`, by a
    :class:`vbus.wall.WallRunner` on a thread of its own (module docstring).

    Parameters
    ----------
    car
        The parked car (parked from the runner's start; left at :meth:`end`).
    bus
        The campaign's bus: nothing else may use it between :meth:`start` and :meth:`end`.
    wrap
        Wraps the node before it is hosted (SecOC on: :class:`vbus.secoc_store.SecOcHost`,
        the freshness state persisted as in a case).
    clock
        The runner's clock (None: :class:`vbus.clock.MonotonicClock`).
    verify
        Given every frame received (:func:`command_verifier`; None: nothing).
    """

    def __init__(
        self,
        car: ParkedCar,
        bus: can.BusABC,
        wrap: Any = None,
        clock: Any = None,
        verify: Verify | None = None,
    ) -> None:
        self._node = node = ParkedNode(car, verify)
        self._car = car
        self._runner = WallRunner(
            node if wrap is None else wrap(node),
            bus,
            clock or MonotonicClock(),
            stop_when=lambda: node.finished,
        )
        self._thread = threading.Thread(target=self._run, name="parked-between", daemon=True)

    def start(self) -> None:
        """Start sending; return once the first parked frames are sent (or the runner ended),
        not when this thread next gives the other one its turn."""
        self._thread.start()
        while not self._node.ticked.wait(START_POLL_S) and self._thread.is_alive():
            pass

    def end(self) -> None:
        """Stop sending once the next parked frames are sent and wait for that (at most one
        parked period), so that the next runner's first frames follow the last ones sent here
        by no more than the time the hand-over takes; the car is left. Idempotent."""
        self._node.last = True
        if self._thread.is_alive():
            self._thread.join()
        self._car.leave()

    def _run(self) -> None:
        try:
            self._runner.run()
        except Exception as exc:  # the next case's runner meets a broken bus itself
            log.warning("the parked car between two cases: %s", one_line(exc))


class HandOverClock:
    """``clock`` for the next case's runner: its first read ends ``between`` first
    (:meth:`ParkedBetween.end`). A runner reads its clock first as its loop starts, its log
    open and its heap collected, before it touches the bus."""

    def __init__(self, clock: Clock, between: ParkedBetween | None) -> None:
        self._clock = clock
        self._between = between

    def hand_over(self) -> None:
        """End ``between`` now, if it still runs (a runner that never read its clock)."""
        between, self._between = self._between, None
        if between is not None:
            between.end()

    def now_ns(self) -> int:
        """The clock's time, ``between`` ended first."""
        if self._between is not None:
            self.hand_over()
        return self._clock.now_ns()

    def realtime_offset_ns(self) -> int:
        """The clock's."""
        return self._clock.realtime_offset_ns()

    def sleep_until(self, deadline_ns: int) -> None:
        """The clock's."""
        self._clock.sleep_until(deadline_ns)

    def spin_until(self, deadline_ns: int) -> None:
        """The clock's."""
        self._clock.spin_until(deadline_ns)
