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
from typing import Any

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

# Kinds of heap events, doubling as the tie-break order at equal times. A transmission end
# (before them) and an arbitration (after them) are kept beside the heap, see _run.
_READY, _TICK = 1, 2


class _Host:
    __slots__ = (
        "index",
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
        self, index: int, name: str, node: Node, processing_ns: int, profiled: bool, listens: bool
    ) -> None:
        self.index = index
        self.name = name
        self.node = node
        self.processing_ns = processing_ns
        self.profiled = profiled
        self.listens = listens
        self.scheduled: int | None = None  # the deadline that has a live tick event
        self.receivers: tuple[_Host, ...] = ()  # the listeners other than itself, set by _run
        # The node's methods, bound once: the loop calls them for every event.
        self.on_frame = node.on_frame
        self.on_tick = node.on_tick
        self.next_deadline_ns = node.next_deadline_ns


class _Channel:
    """Per-id state: counters, impairment, the FIFO clamp of ready times and the FIFO."""

    __slots__ = ("counts", "impair", "key", "last_ready", "name", "queue")

    def __init__(self, name: str, key: int, impair: Impairment | None) -> None:
        self.name = name
        self.key = key
        self.impair = impair
        self.last_ready = 0
        self.counts = [0, 0, 0, 0, 0]  # queued, sent, delivered, dropped, duplicated
        # The FIFO of its ready frames, one deque for the run: in `pending` while not empty.
        self.queue: deque[tuple[Frame, _Host, _Channel]] = deque()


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
        self._hosts.append(_Host(len(self._hosts), name, node, processing_ns, profiled, listens))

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
        return _run(self._hosts, self._channel_factory(), bus.bitrate, until_ns, stop)


def _run(
    hosts: list[_Host],
    make_channel: Callable[[Frame], _Channel],
    bitrate: int,
    until_ns: int,
    stop: Callable[[], bool] | None,
) -> SimResult:
    # One loop in one frame, its state in locals: this is the study's hot path. The heap holds
    # delayed frames and ticks only. The frame in transmission and the pending arbitration are
    # not events in it but checked against its head, which gives the same order as if they were
    # (transmission end before anything else at its instant, arbitration after everything).
    heap: list[tuple[int, int, int, Any, Any]] = []
    # Channels by arbitration_id << 1 | is_extended_id: an int key is cheaper to build and hash
    # than a tuple, and injective (an invalid id gets its own channel, and its error).
    by_id: dict[int, _Channel] = {}
    # The non-empty per-id FIFOs (each channel's own deque) by arbitration key.
    pending: dict[int, deque[tuple[Frame, _Host, _Channel]]] = {}
    log: list[LoggedFrame] = []
    lost: list[LoggedFrame] = []
    seq = 0  # heap pushes: also what the heap's events count at the end, see below
    busy = False  # a frame is in transmission: tx, tx_start and tx_end describe it
    tx_end = tx_start = 0
    tx: tuple[Frame, _Host, _Channel]
    arbitration_due = False  # frames became ready while the bus was idle
    busy_ns = 0
    overdue_pop = 0  # the heap event popped past until_ns, not processed
    now = 0
    # Bit count -> duration in ns, rounded as frame_duration_ns, for every possible count.
    half = bitrate // 2
    longest = unstuffed_bits(8, extended=True) + max_stuff_bits(8, extended=True)
    duration_ns = [(bits * 1_000_000_000 + half) // bitrate for bits in range(longest + 1)]
    listeners = [h for h in hosts if h.listens]
    for host in hosts:
        host.receivers = tuple(h for h in listeners if h is not host)
    log_append = log.append
    new_logged = tuple.__new__

    def channel_of(frame: Frame) -> _Channel:
        key = frame.arbitration_id << 1 | frame.is_extended_id
        ch = by_id.get(key)
        if ch is None:
            ch = by_id[key] = make_channel(frame)
        return ch

    def enqueue(frame: Frame, host: _Host, ch: _Channel) -> None:
        nonlocal arbitration_due
        queue = ch.queue
        if not queue:
            pending[ch.key] = queue
        queue.append((frame, host, ch))
        if not busy:
            arbitration_due = True

    def emit(host: _Host, frames: list[Frame]) -> None:
        nonlocal seq, arbitration_due
        for frame in frames:
            # channel_of(frame), inlined: this runs for every frame sent.
            ch = by_id.get(frame.arbitration_id << 1 | frame.is_extended_id)
            if ch is None:
                ch = channel_of(frame)
            counts = ch.counts
            counts[0] += 1
            ready = now + host.processing_ns
            impair = ch.impair if host.profiled else None
            if impair is None:
                if ready < ch.last_ready:
                    ready = ch.last_ready  # never overtake an earlier frame of the same id
                ch.last_ready = ready
                if ready == now:
                    # enqueue(frame, host, ch), inlined (the common, unimpaired case).
                    queue = ch.queue
                    if not queue:
                        pending[ch.key] = queue
                    queue.append((frame, host, ch))
                    if not busy:
                        arbitration_due = True
                else:
                    seq += 1
                    heappush(heap, (ready, _READY, seq, frame, (host, ch)))
                continue
            if impair.lost():
                counts[3] += 1
                lost.append(LoggedFrame(now, host.name, frame, now))
                continue
            copies = impair.copies()
            if copies == 2:
                counts[4] += 1
            ready += impair.delay_ns()
            if ready < ch.last_ready:
                ready = ch.last_ready  # never overtake an earlier frame of the same id
            ch.last_ready = ready
            for _ in range(copies):
                if ready == now:
                    enqueue(frame, host, ch)
                else:
                    seq += 1
                    heappush(heap, (ready, _READY, seq, frame, (host, ch)))

    for host in hosts:
        deadline = host.next_deadline_ns()
        if deadline is not None:
            host.scheduled = deadline = max(deadline, 0)
            seq += 1
            heappush(heap, (deadline, _TICK, seq, host, None))
        else:
            host.scheduled = None

    stopped: StopReason = "idle"
    while True:
        if arbitration_due and (not heap or heap[0][0] > now):
            # Nothing else happens at this instant: the lowest ready id takes the idle bus.
            arbitration_due = False
            key = min(pending)
            queue = pending[key]
            tx = queue.popleft()
            if not queue:
                del pending[key]
            busy = True
            tx_start = now
            tx_end = now + duration_ns[count_frame_bits(tx[0])]
        if busy and (not heap or tx_end <= heap[0][0]):
            t = tx_end
            if t > until_ns:
                now = until_ns
                stopped = "until"
                break
            now = t
            frame, sender, ch = tx
            busy = False
            busy_ns += t - tx_start
            counts = ch.counts
            counts[1] += 1
            # LoggedFrame(...) without its Python-level __new__ (one per frame).
            log_append(new_logged(LoggedFrame, (t, sender.name, frame, tx_start)))
            receivers = sender.receivers
            counts[2] += len(receivers)
            for host in receivers:
                out = host.on_frame(frame, t)
                if out:
                    emit(host, out)
                # The reschedule after an input, inlined: this runs for every delivery.
                deadline = host.next_deadline_ns()
                if deadline is None:
                    host.scheduled = None
                elif deadline != host.scheduled:
                    if deadline < t:
                        deadline = t
                        if deadline == host.scheduled:
                            continue
                    host.scheduled = deadline
                    seq += 1
                    heappush(heap, (deadline, _TICK, seq, host, None))
            if pending:
                arbitration_due = True
        elif heap:
            entry = heappop(heap)
            t = entry[0]
            if t > until_ns:
                now = until_ns
                stopped = "until"
                overdue_pop = 1
                break
            now = t
            if entry[1] == _READY:
                sender, ch = entry[4]
                enqueue(entry[3], sender, ch)
                continue
            host = entry[3]
            if host.scheduled != t:
                continue  # superseded by a later next_deadline_ns()
            host.scheduled = None
            out = host.on_tick(t)
            if out:
                emit(host, out)
            # The reschedule after a tick, inlined: the deadline must have moved on.
            deadline = host.next_deadline_ns()
            if deadline is not None:
                if deadline <= t:
                    raise NodeError(
                        f"node {host.name!r} was ticked at {t} ns and still wants a tick at "
                        f"{deadline} ns: it must advance its deadline"
                    )
                host.scheduled = deadline
                seq += 1
                heappush(heap, (deadline, _TICK, seq, host, None))
        else:
            break
        if stop is not None and stop():
            stopped = "stop"
            break
    # Events, counted from what they left rather than one by one in the loop: every
    # transmission was an arbitration and (unless still on the bus) a transmission end, and
    # every heap entry pushed was an event once popped.
    events = 2 * len(log) + busy + seq - len(heap) - overdue_pop
    counters = {
        ch.name: MessageCounters(*ch.counts) for ch in sorted(by_id.values(), key=lambda c: c.key)
    }
    return SimResult(log, lost, counters, now, busy_ns, events, stopped)
