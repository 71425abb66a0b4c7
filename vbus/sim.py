"""Simulated time: a discrete-event scheduler hosting nodes on a simulated classic CAN bus.

The bus model (DESIGN.md, "Timing model of the simulated bus"):

- A frame a node outputs at ``t`` is lost, duplicated and delayed by its message's profile
  (`vbus.timing`) and by its sender's processing time, and becomes *ready* at
  ``t + processing + latency + jitter``. Frames of one id keep their order (a per-id FIFO, and
  a ready time never earlier than the previous frame of that id).
- Whenever the bus is idle, the ready frame with the lowest arbitration id wins and holds the
  bus for its real bit count with stuffing and intermission (`vbus.frame_time`); transmission
  is never pre-empted. A frame ready at the instant the bus frees joins that arbitration.
- At the end of its transmission a frame is delivered to every node except its sender.
- Nodes are ticked at ``next_deadline_ns()``. Events at equal times run in a fixed order
  (transmission end, delayed frame ready, ticks, arbitration), then in scheduling order, so a
  seed gives one log, byte for byte.

Lost frames never reach the bus (no node sees them, the log does not show them; they are in
`SimResult.lost`).

:class:`Simulation` checks a run's arguments and hosts the nodes; the loop that runs it is
`vbus.event_loop`.
"""

import gc
from collections.abc import Callable

from dbc import Frame

from .background import BackgroundTraffic
from .errors import VbusError
from .event_loop import Channel, EventLoop, Host, arbitration_key
from .frame_time import count_frame_bits
from .impair import Impairment, message_rng
from .node import Node
from .result import SimResult
from .timing import TimingProfile

__all__ = ["BACKGROUND", "Simulation"]

BACKGROUND = "background"
"""Name of the node that carries a profile's background load."""


class Simulation:
    """Nodes on one simulated CAN bus, run in simulated time.

    Parameters
    ----------
    profile : TimingProfile, optional
        Message impairments and the bus (bit rate, background load); default: ideal, 500 kbit/s.
    seed : int, optional
        Overrides ``profile.seed``.
    message_name : callable, optional
        Maps an arbitration id to a message name (e.g. ``dbc.Codec().message_name``), the key of
        the profile's messages and of the counters; ids it does not know (or all ids, without
        it) are named ``0x123`` (``0x12345678`` for 29-bit ids).

    Examples
    --------
    >>> sim = Simulation(preset("can-10ms"), message_name=codec.message_name)  # doctest: +SKIP
    >>> sim.add_node("plant", plant)                                            # doctest: +SKIP
    >>> sim.add_node("ecu", ecu, processing_ns=profile.ecu.processing_ns)       # doctest: +SKIP
    >>> result = sim.run(until_ns=10_000_000_000, stop=lambda: plant.finished)  # doctest: +SKIP
    """

    def __init__(
        self,
        profile: TimingProfile | None = None,
        *,
        seed: int | None = None,
        message_name: Callable[[int], str | None] | None = None,
    ) -> None:
        self.profile = TimingProfile(name="ideal") if profile is None else profile
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
            raise VbusError(f"seed must be an integer, got {seed!r}")
        self.seed = self.profile.seed if seed is None else seed
        self._message_name = message_name
        self._hosts: list[Host] = []
        self._ran = False

    def add_node(
        self,
        name: str,
        node: Node,
        *,
        processing_ns: int = 0,
        profiled: bool = True,
        listens: bool = True,
    ) -> None:
        """Host a node.

        Parameters
        ----------
        name : str
            Unique; the sender name in the log.
        node : Node
            The node.
        processing_ns : int
            Its outputs are queued this long after the input (frame or tick) that caused them
            (for the ECU: ``profile.ecu.processing_ns``).
        profiled : bool
            Apply the message profiles (latency, jitter, loss) to its frames.
        listens : bool
            Deliver other nodes' frames to it.
        """
        if any(h.name == name for h in self._hosts):
            raise VbusError(f"a node named {name!r} is already hosted")
        if isinstance(processing_ns, bool) or not isinstance(processing_ns, int):
            raise VbusError(f"{name}: processing_ns must be an integer of ns")
        if processing_ns < 0:
            raise VbusError(f"{name}: processing_ns must not be negative, got {processing_ns}")
        self._hosts.append(Host(name, node, processing_ns, profiled, listens))

    def _channel_factory(self) -> Callable[[Frame], Channel]:
        seed, profile, lookup = self.seed, self.profile, self._message_name

        def make(frame: Frame) -> Channel:
            ident = frame.arbitration_id
            name = lookup(ident) if lookup is not None else None
            if name is None:
                name = f"0x{ident:08X}" if frame.is_extended_id else f"0x{ident:03X}"
            msg = profile.message(name)
            impair = Impairment(msg, message_rng(seed, name)) if msg.impaired else None
            return Channel(name, arbitration_key(frame), impair)

        return make

    def run(self, *, until_ns: int, stop: Callable[[], bool] | None = None) -> SimResult:
        """Run until ``stop()`` is true, simulated time passes ``until_ns``, or nothing is left.

        Parameters
        ----------
        until_ns : int
            Nothing at a later time happens.
        stop : callable, optional
            Checked after every event that called a node (e.g. ``lambda: plant.finished``).

        Returns
        -------
        SimResult

        Raises
        ------
        NodeError
            A node does not advance its deadline after a tick.

        Notes
        -----
        During the run, every object alive before it is in the cyclic collector's permanent
        generation (``gc.freeze``); after it, returned or raised, the collector is as before. A
        caller that froze the heap itself keeps its own frozen set, and the run leaves it alone.
        The collector is the process's: runs in threads of one process share it, and one run's
        ``gc.unfreeze`` may end another's freeze early (a cost in speed only, never in results).
        """
        if self._ran:
            raise VbusError("a Simulation runs once (its nodes keep their state); make a new one")
        self._ran = True
        if isinstance(until_ns, bool) or not isinstance(until_ns, int) or until_ns < 0:
            raise VbusError(f"until_ns must be a non-negative integer, got {until_ns!r}")
        bus = self.profile.bus
        if bus.background_load > 0:
            traffic = BackgroundTraffic.from_profile(bus, message_rng(self.seed, BACKGROUND))
            self.add_node(BACKGROUND, traffic, profiled=False, listens=False)
        # The frame-bit counter read here, at each run: this module stays interpreted, so a
        # replacement of it (a payload-independent bus in a test) holds with a compiled loop.
        loop = EventLoop(
            self._hosts, self._channel_factory(), bus.bitrate, until_ns, stop, count_frame_bits
        )
        if gc.get_freeze_count() > 0:
            return loop.run()  # the caller manages the collector's permanent generation
        # Everything alive before the run (the DBC, the codec tables, numpy, python-can: tens of
        # thousands of objects) is out of the cyclic collector's reach during it: the run's log
        # grows into the oldest generation, and each full collection that triggers would
        # traverse all of that heap (docs/BENCHMARKS.md, "Measurements behind the code").
        # Moving the generations in and out of the permanent one costs nothing (a list splice);
        # unlike vbus.wall there is no gc.collect() first, which would cost a full collection
        # per run, as much as it saves.
        try:
            gc.freeze()
            return loop.run()
        finally:
            gc.unfreeze()
