"""The event loop of :class:`vbus.sim.Simulation`: hosted nodes, per-id channels, the heap.

The bus model and the order of events at equal times are :mod:`vbus.sim`'s (its module
docstring); :class:`vbus.sim.Simulation` checks the arguments of a run and builds the
:class:`EventLoop` of it. Apart from the checking edge so that the loop can be compiled
(``tools/native``) while a bad argument still gets the bus's own error.
"""

from collections import deque
from collections.abc import Callable, Sequence
from heapq import heappop, heappush

from dbc import Frame

from .errors import NodeError
from .frame_time import count_frame_bits, max_stuff_bits, unstuffed_bits
from .impair import Impairment
from .node import Node
from .result import LoggedFrame, MessageCounters, SimResult, StopReason

__all__ = ["Channel", "EventLoop", "Host", "arbitration_key"]


class Host:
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
        self.receivers: tuple[Host, ...] = ()  # the listeners other than itself
        # The node's methods, bound once: the loop calls them for every event. Outputs as any
        # sequence of frames (compiled, a list annotation would refuse a node's tuple).
        self.on_frame: Callable[[Frame, int], Sequence[Frame]] = node.on_frame
        self.on_tick: Callable[[int], Sequence[Frame]] = node.on_tick
        self.next_deadline_ns: Callable[[], int | None] = node.next_deadline_ns


class Output:
    """A frame a node output, on its way to the bus."""

    __slots__ = ("channel", "frame", "sender")

    def __init__(self, frame: Frame, sender: Host, channel: "Channel") -> None:
        self.frame = frame
        self.sender = sender
        self.channel = channel


class Channel:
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
        # The FIFO of its ready frames; the channel is in the loop's `pending` while not empty.
        self.queue: deque[Output] = deque()


# The order of heap events at equal times, before their scheduling order (`seq`). A
# transmission end (before both) and an arbitration (after both) are not heap events, see
# EventLoop.run.
READY_ORDER, TICK_ORDER = 1, 2


class Event:
    """A heap event: ordered by time, then by kind (``order``), then by scheduling order.

    A class of its own rather than a tuple: a compiled loop allocates and compares it natively.
    """

    __slots__ = ("at_ns", "order", "seq")

    def __init__(self, at_ns: int, order: int, seq: int) -> None:
        self.at_ns = at_ns
        self.order = order
        self.seq = seq

    def __lt__(self, other: "Event") -> bool:
        if self.at_ns != other.at_ns:
            return self.at_ns < other.at_ns
        if self.order != other.order:
            return self.order < other.order
        return self.seq < other.seq


class FrameReady(Event):
    """Heap event: a delayed frame becomes ready for arbitration."""

    __slots__ = ("output",)

    def __init__(self, at_ns: int, seq: int, output: Output) -> None:
        super().__init__(at_ns, READY_ORDER, seq)
        self.output = output


class Tick(Event):
    """Heap event: a node's deadline (stale if the node has moved it since)."""

    __slots__ = ("host",)

    def __init__(self, at_ns: int, seq: int, host: Host) -> None:
        super().__init__(at_ns, TICK_ORDER, seq)
        self.host = host


def arbitration_key(frame: Frame) -> int:
    """Lower wins: the 11-bit base id first, then a standard frame beats an extended one."""
    ident = frame.arbitration_id
    if frame.is_extended_id:
        return ((ident >> 18) << 19) | (1 << 18) | (ident & 0x3FFFF)
    return ident << 19


class EventLoop:
    """One run of the bus (module docstring): the heap of events, the per-id FIFOs, the log.

    The heap holds delayed frames becoming ready and node ticks. The frame in transmission
    and a pending arbitration are not heap events but are compared with the heap's head,
    which gives the order as if they were: a transmission end before anything else at its
    instant, an arbitration after everything else at its instant.
    """

    def __init__(
        self,
        hosts: list[Host],
        make_channel: Callable[[Frame], Channel],
        bitrate: int,
        until_ns: int,
        stop: Callable[[], object] | None,
        frame_bits: Callable[[Frame], int] = count_frame_bits,
    ) -> None:
        self.hosts = hosts
        # A frame's bit count on the wire (its duration): a parameter, so that a caller can
        # make the bus payload-independent even when this loop is compiled. The bus's own
        # counter is called directly (compiled, a native call; through the attribute it would
        # go through the Python call protocol, boxing its argument and result).
        self.frame_bits = frame_bits
        self.counts_own_bits = frame_bits is count_frame_bits
        self.make_channel = make_channel
        self.until_ns = until_ns
        self.stop = stop
        self.now_ns = 0
        self.heap: list[Event] = []
        self.seq = 0  # heap pushes: the scheduling order, and the count of heap events
        # Channels by arbitration_id << 1 | is_extended_id (an invalid id gets its own channel,
        # and its error from the first frame-time computation).
        self.channels: dict[int, Channel] = {}
        # The channels with ready frames, lowest arbitration key first: the candidates of an
        # arbitration, its winner at the front (a sorted list of a few, not a dict and a min()).
        self.pending: list[Channel] = []
        self.arbitration_due = False  # frames became ready while the bus was idle
        # The frame holding the bus (None: idle), from on_bus_start_ns to on_bus_end_ns.
        self.on_bus: Output | None = None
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
                if isinstance(event, FrameReady):
                    self.enqueue(event.output)
                    continue  # no node was called
                assert isinstance(event, Tick)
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
        channel = self.pending[0]
        output = channel.queue.popleft()
        if not channel.queue:
            self.pending.pop(0)
        self.on_bus = output
        self.on_bus_start_ns = self.now_ns
        frame = output.frame
        bits = count_frame_bits(frame) if self.counts_own_bits else self.frame_bits(frame)
        self.on_bus_end_ns = self.now_ns + self.duration_ns[bits]

    def end_transmission(self) -> None:
        """The frame on the bus reaches every listener but its sender, which may answer."""
        assert self.on_bus is not None
        output = self.on_bus
        frame, sender, channel = output.frame, output.sender, output.channel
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

    def tick(self, host: Host) -> bool:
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
    def reschedule_after_input(self, host: Host) -> None:
        """Follow ``host``'s deadline after a frame (or at the start): a past one is now."""
        deadline = host.next_deadline_ns()
        if deadline is None:
            host.scheduled = None
            return
        if deadline < self.now_ns:
            deadline = self.now_ns
        if deadline != host.scheduled:
            self.schedule_tick(host, deadline)

    def schedule_tick(self, host: Host, deadline_ns: int) -> None:
        """A tick of ``host`` at ``deadline_ns``; its earlier tick event, if any, goes stale."""
        host.scheduled = deadline_ns
        self.seq += 1
        heappush(self.heap, Tick(deadline_ns, self.seq, host))

    def channel_of(self, frame: Frame) -> Channel:
        """The per-id channel of ``frame``, made on its id's first frame."""
        key = frame.arbitration_id << 1 | frame.is_extended_id
        channel = self.channels.get(key)
        if channel is None:
            channel = self.channels[key] = self.make_channel(frame)
        return channel

    def emit(self, host: Host, frames: Sequence[Frame]) -> None:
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
            output = Output(frame, host, channel)
            for _ in range(copies):
                if ready_ns == now:
                    self.enqueue(output)
                else:
                    self.seq += 1
                    heappush(self.heap, FrameReady(ready_ns, self.seq, output))

    def enqueue(self, output: Output) -> None:
        """``output`` is ready: it joins its id's FIFO, and the next arbitration if idle."""
        channel = output.channel
        if not channel.queue:
            self.add_pending(channel)
        channel.queue.append(output)
        if self.on_bus is None:
            self.arbitration_due = True

    def add_pending(self, channel: Channel) -> None:
        """``channel`` has a ready frame: it takes its place in ``pending`` by its key."""
        pending = self.pending
        index = len(pending)
        while index > 0 and pending[index - 1].key > channel.key:
            index -= 1
        pending.insert(index, channel)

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
