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
"""

from collections import deque
from collections.abc import Callable
from heapq import heappop, heappush
from typing import NamedTuple

from dbc import Frame

from .background import BackgroundTraffic
from .errors import NodeError, VbusError
from .frame_time import count_frame_bits, max_stuff_bits, unstuffed_bits
from .impair import Impairment, message_rng
from .node import Node
from .result import LoggedFrame, MessageCounters, SimResult, StopReason
from .timing import TimingProfile

__all__ = ["BACKGROUND", "Simulation"]

BACKGROUND = "background"
"""Name of the node that carries a profile's background load."""


class _Host:
    """A hosted node, its settings, and the deadline of its live tick event."""

    __slots__ = (
        "listens",
        "name",
        "next_deadline_ns",
        "node",
        "on_frame",
        "on_tick",
        "processing_ns",
        "profiled",
        "receivers",
        "scheduled",
    )

    def __init__(
        self, name: str, node: Node, processing_ns: int, profiled: bool, listens: bool
    ) -> None:
        self.name = name
        self.node = node
        self.processing_ns = processing_ns
        self.profiled = profiled
        self.listens = listens
        self.scheduled: int | None = None  # the deadline that has a live tick event
        self.receivers: tuple[_Host, ...] = ()  # the listeners other than itself
        # The node's methods, bound once: the loop calls them for every event.
        self.on_frame = node.on_frame
        self.on_tick = node.on_tick
        self.next_deadline_ns = node.next_deadline_ns


class _Output(NamedTuple):
    """A frame a node output, on its way to the bus."""

    frame: Frame
    sender: _Host
    channel: "_Channel"


class _Channel:
    """Per-id state: counters, impairment, the FIFO clamp of ready times and the FIFO."""

    __slots__ = (
        "delivered",
        "dropped",
        "duplicated",
        "impair",
        "key",
        "last_ready_ns",
        "name",
        "queue",
        "queued",
        "sent",
    )

    def __init__(self, name: str, key: int, impair: Impairment | None) -> None:
        self.name = name
        self.key = key  # the arbitration key: lower wins
        self.impair = impair
        self.last_ready_ns = 0
        # Its MessageCounters, counted in place: queued, sent, delivered, dropped, duplicated.
        self.queued = self.sent = self.delivered = self.dropped = self.duplicated = 0
        # The FIFO of its ready frames; in the loop's `pending` while not empty.
        self.queue: deque[_Output] = deque()


# The order of heap events at equal times, before their scheduling order (`seq`). A
# transmission end (before both) and an arbitration (after both) are not heap events, see
# _EventLoop.run.
_READY_ORDER, _TICK_ORDER = 1, 2


class _FrameReady(NamedTuple):
    """Heap event: a delayed frame becomes ready for arbitration."""

    at_ns: int
    order: int  # _READY_ORDER
    seq: int
    output: _Output


class _Tick(NamedTuple):
    """Heap event: a node's deadline (stale if the node has moved it since)."""

    at_ns: int
    order: int  # _TICK_ORDER
    seq: int
    host: _Host


def _arbitration_key(frame: Frame) -> int:
    """Lower wins: the 11-bit base id first, then a standard frame beats an extended one."""
    ident = frame.arbitration_id
    if frame.is_extended_id:
        return ((ident >> 18) << 19) | (1 << 18) | (ident & 0x3FFFF)
    return ident << 19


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
        self._hosts: list[_Host] = []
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
        self._hosts.append(_Host(name, node, processing_ns, profiled, listens))

    def _channel_factory(self) -> Callable[[Frame], _Channel]:
        seed, profile, lookup = self.seed, self.profile, self._message_name

        def make(frame: Frame) -> _Channel:
            ident = frame.arbitration_id
            name = lookup(ident) if lookup is not None else None
            if name is None:
                name = f"0x{ident:08X}" if frame.is_extended_id else f"0x{ident:03X}"
            msg = profile.message(name)
            impair = Impairment(msg, message_rng(seed, name)) if msg.impaired else None
            return _Channel(name, _arbitration_key(frame), impair)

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
        loop = _EventLoop(self._hosts, self._channel_factory(), bus.bitrate, until_ns, stop)
        return loop.run()


class _EventLoop:
    """One run of the bus (module docstring): the heap of events, the per-id FIFOs, the log.

    The heap holds delayed frames becoming ready and node ticks. The frame in transmission
    and a pending arbitration are not heap events but are compared with the heap's head,
    which gives the order as if they were: a transmission end before anything else at its
    instant, an arbitration after everything else at its instant.
    """

    def __init__(
        self,
        hosts: list[_Host],
        make_channel: Callable[[Frame], _Channel],
        bitrate: int,
        until_ns: int,
        stop: Callable[[], bool] | None,
    ) -> None:
        self.hosts = hosts
        self.make_channel = make_channel
        self.until_ns = until_ns
        self.stop = stop
        self.now_ns = 0
        self.heap: list[_FrameReady | _Tick] = []
        self.seq = 0  # heap pushes: the scheduling order, and the count of heap events
        # Channels by arbitration_id << 1 | is_extended_id (an invalid id gets its own channel,
        # and its error from the first frame-time computation).
        self.channels: dict[int, _Channel] = {}
        # The non-empty per-id FIFOs by arbitration key: the candidates of an arbitration.
        self.pending: dict[int, deque[_Output]] = {}
        self.arbitration_due = False  # frames became ready while the bus was idle
        # The frame holding the bus (None: idle), from on_bus_start_ns to on_bus_end_ns.
        self.on_bus: _Output | None = None
        self.on_bus_start_ns = self.on_bus_end_ns = 0
        self.busy_ns = 0
        self.log: list[LoggedFrame] = []
        self.lost: list[LoggedFrame] = []
        # Frame duration in ns for every possible bit count, rounded as frame_duration_ns.
        half = bitrate // 2
        longest = unstuffed_bits(8, extended=True) + max_stuff_bits(8, extended=True)
        self.duration_ns = [(bits * 1_000_000_000 + half) // bitrate for bits in range(longest + 1)]
        listeners = [h for h in hosts if h.listens]
        for host in hosts:
            host.receivers = tuple(h for h in listeners if h is not host)

    def run(self) -> SimResult:
        """Process events in time order until the end (module docstring for the tie-breaks)."""
        for host in self.hosts:
            self.reschedule_after_input(host)
        heap = self.heap
        while True:
            if self.arbitration_due and (not heap or heap[0].at_ns > self.now_ns):
                self.arbitrate()  # nothing else happens at this instant
            if self.on_bus is not None and (not heap or self.on_bus_end_ns <= heap[0].at_ns):
                if self.on_bus_end_ns > self.until_ns:
                    return self.result("until", overdue_pop=False)
                self.end_transmission()
            elif heap:
                event = heappop(heap)
                if event.at_ns > self.until_ns:
                    return self.result("until", overdue_pop=True)
                self.now_ns = event.at_ns
                if isinstance(event, _FrameReady):
                    self.enqueue(event.output)
                    continue  # no node was called
                if not self.tick(event.host):
                    continue  # superseded by a later next_deadline_ns()
            else:
                return self.result("idle", overdue_pop=False)
            if self.stop is not None and self.stop():
                return self.result("stop", overdue_pop=False)

    # ------------------------------------------------------------------ events
    def arbitrate(self) -> None:
        """The lowest ready arbitration key takes the idle bus."""
        self.arbitration_due = False
        pending = self.pending
        key = min(pending)
        queue = pending[key]
        output = queue.popleft()
        if not queue:
            del pending[key]
        self.on_bus = output
        self.on_bus_start_ns = self.now_ns
        self.on_bus_end_ns = self.now_ns + self.duration_ns[count_frame_bits(output.frame)]

    def end_transmission(self) -> None:
        """The frame on the bus reaches every listener but its sender, which may answer."""
        assert self.on_bus is not None
        frame, sender, channel = self.on_bus
        self.on_bus = None
        now = self.now_ns = self.on_bus_end_ns
        start_ns = self.on_bus_start_ns
        self.busy_ns += now - start_ns
        channel.sent += 1
        self.log.append(LoggedFrame(now, sender.name, frame, start_ns))
        receivers = sender.receivers
        channel.delivered += len(receivers)
        for host in receivers:
            out = host.on_frame(frame, now)
            if out:
                self.emit(host, out)
            self.reschedule_after_input(host)
        if self.pending:
            self.arbitration_due = True

    def tick(self, host: _Host) -> bool:
        """Tick ``host`` if this is its live deadline; False if the tick is stale."""
        now = self.now_ns
        if host.scheduled != now:
            return False
        host.scheduled = None
        out = host.on_tick(now)
        if out:
            self.emit(host, out)
        deadline = host.next_deadline_ns()
        if deadline is not None:
            if deadline <= now:
                raise NodeError(
                    f"node {host.name!r} was ticked at {now} ns and still wants a tick at "
                    f"{deadline} ns: it must advance its deadline"
                )
            self.schedule_tick(host, deadline)
        return True

    # ------------------------------------------------------------------ helpers
    def reschedule_after_input(self, host: _Host) -> None:
        """Follow ``host``'s deadline after a frame (or at the start): a past one is now."""
        deadline = host.next_deadline_ns()
        if deadline is None:
            host.scheduled = None
            return
        if deadline < self.now_ns:
            deadline = self.now_ns
        if deadline != host.scheduled:
            self.schedule_tick(host, deadline)

    def schedule_tick(self, host: _Host, deadline_ns: int) -> None:
        """A tick of ``host`` at ``deadline_ns``; its earlier tick event, if any, goes stale."""
        host.scheduled = deadline_ns
        self.seq += 1
        heappush(self.heap, _Tick(deadline_ns, _TICK_ORDER, self.seq, host))

    def channel_of(self, frame: Frame) -> _Channel:
        """The per-id channel of ``frame``, made on its id's first frame."""
        key = frame.arbitration_id << 1 | frame.is_extended_id
        channel = self.channels.get(key)
        if channel is None:
            channel = self.channels[key] = self.make_channel(frame)
        return channel

    def emit(self, host: _Host, frames: list[Frame]) -> None:
        """Queue the frames ``host`` output now: lost, duplicated and delayed by the profile."""
        now = self.now_ns
        for frame in frames:
            channel = self.channel_of(frame)
            channel.queued += 1
            ready_ns = now + host.processing_ns
            impair = channel.impair if host.profiled else None
            copies = 1
            if impair is not None:
                if impair.lost():
                    channel.dropped += 1
                    self.lost.append(LoggedFrame(now, host.name, frame, now))
                    continue
                copies = impair.copies()
                if copies == 2:
                    channel.duplicated += 1
                ready_ns += impair.delay_ns()
            if ready_ns < channel.last_ready_ns:
                ready_ns = channel.last_ready_ns  # never overtake an earlier frame of its id
            channel.last_ready_ns = ready_ns
            output = _Output(frame, host, channel)
            for _ in range(copies):
                if ready_ns == now:
                    self.enqueue(output)
                else:
                    self.seq += 1
                    heappush(self.heap, _FrameReady(ready_ns, _READY_ORDER, self.seq, output))

    def enqueue(self, output: _Output) -> None:
        """``output`` is ready: it joins its id's FIFO, and the next arbitration if idle."""
        queue = output.channel.queue
        if not queue:
            self.pending[output.channel.key] = queue
        queue.append(output)
        if self.on_bus is None:
            self.arbitration_due = True

    def result(self, stopped: StopReason, *, overdue_pop: bool) -> SimResult:
        """The result of a run that ends now; ``overdue_pop``: a heap event past ``until_ns``
        was popped and not processed."""
        if stopped == "until":
            self.now_ns = self.until_ns
        # Events, counted from what they left: every transmission was an arbitration and
        # (unless still on the bus) a transmission end, every heap push an event once popped.
        on_bus = self.on_bus is not None
        events = 2 * len(self.log) + on_bus + self.seq - len(self.heap) - overdue_pop
        counters = {
            ch.name: MessageCounters(ch.queued, ch.sent, ch.delivered, ch.dropped, ch.duplicated)
            for ch in sorted(self.channels.values(), key=lambda c: c.key)
        }
        return SimResult(self.log, self.lost, counters, self.now_ns, self.busy_ns, events, stopped)
