"""Host one node in this process on a python-can bus, on the wall clock.

One thread of control: the loop waits for a frame with ``bus.recv(timeout)`` until the node's
next deadline, delivers frames as they come and ticks the node at absolute deadlines. There is
no thread per message and no ``sleep(period)``, so lateness never accumulates.

Node time
    ``node_ns = monotonic_ns - t0``, ``t0`` being the monotonic time at :meth:`WallRunner.run`:
    a node starts at 0, as in the simulated runner.

Receive timestamps
    python-can stamps received frames in seconds of ``CLOCK_REALTIME`` (virtual, udp_multicast,
    SocketCAN; the adapters' backends convert to it). The runner measures
    ``offset = realtime - monotonic`` once at start and maps a frame to
    ``bus_ts_ns - offset - t0``. Three guards keep node time sane: a stamp more than
    :data:`REANCHOR_NS` away from now (another timebase) re-anchors the offset on that frame
    (counted in ``rx_reanchored``; the first re-anchor of either kind is a logging warning, the
    others are only counted); a stamp more than :data:`CLOCK_STEP_NS` outside
    ``[last time given to the node, now]`` makes the runner measure the offset again, and a
    changed offset (the realtime clock was stepped: NTP, an operator) is taken at once (counted
    there too: with the old offset kept, a step back would clamp every frame for the length of
    the step to one frozen instant, and an ECU would time its inputs out); and a stamp is
    clamped into that window so node time never goes back (``rx_clamped``). A stamp of exactly
    0.0 is python-can's "no timestamp" (``can.Message``'s default): an interface that passes
    the sender's stamp on (``serial`` does, and python-can senders, ours included, send 0.0)
    gives it. Such a frame gets the time it was read (``now``), in node time and in the log,
    and is counted in ``rx_unstamped``; mapped as a stamp, it would re-anchor the offset at
    every frame and freeze node time at the first one's instant.

Transmit timestamps
    A frame sent is logged with the clock reading of the event it answers (the frame
    received, the tick), a few tens of µs before it is sent: no clock read of its own on the
    reaction path (see ``WallRunner._send_all``). The message handed to ``bus.send`` carries
    :data:`TX_TIMESTAMP_S` instead: python-can's receivers stamp frames themselves and most
    interfaces ignore a transmit timestamp, but the ``serial`` interface packs it as
    milliseconds in 32 bits, which a realtime stamp (1.7e12 ms) overflows: every send failed.

Late wake-ups
    The node is ticked once with the current time, however late, and is expected to move its
    schedule to the next future deadline (docs/INTERFACES.md). If it only advances by one
    period and its deadline is still in the past, the runner does not tick it again at once: it
    defers that deadline to the next point of the grid it implies (deadline + k * step, step
    being how far the deadline moved) after the tick, and counts it in ``stale_deadlines``.
    Never a catch-up burst.

Final approach
    A blocking ``recv`` waits until :data:`SPIN_NS` before a deadline; then the bus is polled
    between short yielding sleeps, and for the last :data:`BUSY_NS` between busy waits
    (``Clock.spin_until``): a yielding ``sleep(0)`` lasts about 85 µs here, which would put the
    tick (and the plant's send) a random 0-85 µs late.

Settling (optional node method)
    A node with a ``settle()`` method is called right after each frame it was given or tick,
    once its answer is on the bus: it may leave work that this answer does not need (the ECU:
    the controller state of the next sample) to it, out of the reaction time. A node must give
    the same results if it is never called (the simulated runner does not).

Expected-arrival poll window (optional node method)
    A node with an ``expected_frame_ns()`` method tells the runner when (node time) it expects
    its next triggering frame (the ECU: the next ``WHEEL_SPEED``), None for no expectation.
    Instead of sleeping in ``recv`` until that frame wakes it, the runner then blocks only until
    ``expected - poll_window_ns``, and from there polls the bus without sleeping
    (``recv(0)``, with the deadline and stop checks of every loop turn, so ticks due inside the
    window are on time) until a frame arrives or ``expected + poll_window_ns`` has passed;
    then it blocks again until the next expectation. A frame picked up by a poll is handled
    by a process that never slept: no wake-up from ``select`` and the reaction path still in
    the caches, instead of it running cold after milliseconds asleep (what that gains, and why
    the defaults are these: docs/BENCHMARKS.md, measurements). Cost: at most
    ``2 * poll_window_ns`` of one core per expected frame, 2 x 300 µs per 10 ms = 6 % of a
    core; less when the frame comes early in the window. The default :data:`POLL_WINDOW_NS`
    (300 µs) is meant to cover a periodic sender's arrival jitter and the ``select`` overshoot
    of the blocking wait before the window; frames later are handled as before (woken from
    ``recv``). ``poll_window_ns=0`` disables it. Between polls the runner yields the CPU
    (``sched_yield``), so that a peer process sharing the core (the sender of the very frame
    awaited) is not held up until the window closes. ``vbus.sim`` never calls the method.
    Under a real-time policy (``SCHED_FIFO``/``SCHED_RR``, ``--rt-priority``) the default is no
    window: ``sched_yield`` then yields only to real-time tasks of the same priority, so the
    polling would hold every normal process off that CPU for the whole window (on one CPU: the
    very sender of the awaited frame), and a real-time process woken from ``select`` preempts
    a normal one at once anyway. An explicit ``poll_window_ns`` is used as given.

Garbage collector
    :meth:`WallRunner.run` freezes the start-up heap (``gc.freeze``): a full collection of it
    would stall the loop for milliseconds at a random frame. A caller that froze the heap
    itself keeps its frozen set as it was (runs one after the other: each run's start then
    collects what is new alone, not the whole heap).

Hostile or broken bus
    Nothing a bus delivers ends the run. An exception from ``bus.recv`` of the kinds a backend
    raises for bad input or a failing interface (:data:`RECV_ERRORS`: python-can's
    ``CanError``, ``OSError``, ``ValueError``, ``struct.error``, ``TypeError``; udp_multicast
    raises ``CanOperationError`` for a datagram it cannot unpack, serial a ``TypeError`` for a
    frame cut short), and a received frame that is not a
    classic data frame (error, remote, CAN FD, over 8 bytes), are counted by kind in
    ``WallStats.rx_dropped`` (kinds: :data:`RX_DROP_KINDS`), the first of each kind is a logging
    warning, and the loop goes on. The ``try`` around each ``recv`` costs nothing while nothing
    is raised (CPython 3.11 zero-cost exceptions). Only a bus that is gone ends the run: when
    every receive has failed with an interface error for ``bus_gone_ns`` (default
    :data:`BUS_GONE_NS`, 2 s) with not one success in between (an undecodable datagram is data
    that arrived: a flood of junk never ends the run), :meth:`WallRunner.run` returns with
    ``stop_reason`` ``"bus gone"`` and the last error in ``stop_detail``, the log closed as on
    any exit.

After a host stall
    A tick due when the bus was last found empty more than :data:`DRAIN_LATE_NS` ago (the
    process was stalled, or busy: frames may have queued up meanwhile) first delivers the
    frames already waiting on the bus, at most :data:`DRAIN_MAX_FRAMES`, in stamp order: they
    happened before the time the tick is given, and a node whose tick came first would see
    their message as silent for the whole stall (the ECU: a false receive timeout and FAULT).
    The drain stops at the first frame stamped after the tick's time (that one is delivered
    right after the tick), at an interface error (an undecodable datagram is read past) or at
    the bound, so a flood cannot hold ticks off.
    The node's deadline is asked again after the drain: the frames may have moved it.

Periodic flush of the log
    With a log, the runner writes out (:meth:`vbus.log.TimeOrderedLog.flush`) every
    :data:`LOG_FLUSH_PERIOD_NS` the records older than the log's reorder horizon
    (:data:`LOG_HORIZON_S`) and flushes the file to the operating system, so that what is on
    disk lags the bus by at most horizon + period = 100 ms, whatever kills the process
    (SIGKILL included). It happens at the top of a loop turn (after an event has been handled,
    off the reaction path), never inside an expected-arrival poll window (it waits for the
    window's end, at most ``2 * poll_window_ns``), and a blocking wait is cut short to the next
    flush while records are held.

Bounded state
    Nothing the runner keeps grows with the frames or ticks of a run, whatever the bus
    delivers (2048 ids, extended ids, random payloads, error and remote frames: none is a key
    of anything): ``WallStats.rx_dropped`` has at most the :data:`RX_DROP_KINDS` keys,
    ``WallStats.lateness_bins`` at most :data:`LATENESS_BINS` + 1 (a tick later than their
    span is counted in the last, ``WallStats.ticks_beyond_bins``), the log holds at most
    :data:`vbus.log.REORDER_MAX_PENDING` records (past it the oldest is written early, counted
    in ``WallStats.log_written_early``), and the echo filter awaits at most
    :data:`vbus.busconfig.ECHO_OUTSTANDING_MAX` echoes (the oldest forgotten, counted in
    ``WallStats.echoes_forgotten``). A count past a bound, never a silent loss.

A log that fails
    A log write or flush that raises (:data:`LOG_ERRORS`: a full disk, ENOSPC; an I/O error) gives
    up the log, never the node: a brake does not stop braking because its log's disk is full. The
    log is closed as far as it still can be (what reached the disk before stays readable: a text log
    is cut back to its last successful flush, whole lines only, exactly the records not counted
    lost; :class:`vbus.log.TimeOrderedLog`), the first error is kept in ``WallStats.log_error`` (and
    warned about once), and the records it lost are counted in ``WallStats.log_unwritten``: those
    its last successful flush had not pushed to the operating system, and every one after. The
    command-line tools then end with an ``error:`` line and exit code 1
    (:func:`vbus.cli_common.log_failed_exit`): the run went on, its log is incomplete. So does a log
    file that is no longer linked anywhere (deleted, its directory deleted, or replaced by a file
    renamed over it), found at the next flush or at the end (:data:`LOG_GONE`): whatever was written
    to it is in a file nobody can open. The runner decides that from the file it writes (its link
    count, through a descriptor of its own), not from the path: a log renamed during the run
    (``mv``, logrotate's rotation that renames and creates a new file) is still a file, and is
    written to the end, with one warning that the path now names another file or none; a path that
    cannot be looked up for a while (an I/O error) says nothing about the file.

Frames the kernel dropped
    A frame that reaches a receive socket whose buffer is full (a flood, the process stalled or
    stopped) is dropped by the kernel: the runner never reads it, so no other count has it. The
    runner reads the socket's own drop counter when it is made and at the end of :meth:`run`
    (:mod:`vbus.kernel_drops`: ``/proc/net/udp`` for udp_multicast, ``SO_MEMINFO`` for
    socketcan), never per frame, and keeps the difference in ``WallStats.rx_kernel_dropped``
    (None on an interface where it is not measurable); a non-zero count is a logging warning
    and is in the summary line.

Frames waiting at the stop
    When the run ends (a stop request, ``stop_when``, ``max_duration_ns``, or an exception out of
    the loop: the node's, from ``on_frame``, ``on_tick``, ``prepare``, ``next_deadline_ns`` or its
    other methods, the runner's :class:`vbus.errors.NodeError`, or one that is no ``Exception``
    raised where the loop was: Ctrl-C's ``KeyboardInterrupt`` with Python's own handler,
    :class:`vbus.cli_common.StopSignalError`, the ``SystemExit`` of a third stop signal; not a bus
    that is gone), the frames that had already reached the bus's receive queue but were not read yet
    are read without waiting (``recv(0)`` until it returns None) and written to the log (when there
    is one) as received frames, never given to the node (a stopping node acts on nothing, a failed
    one is not called again), so that the log is complete up to the end and a campaign's next run
    does not get the frames of this one. Frames the runner had read but not yet given to the node
    (those behind the one the node raised at, in a drain after a host stall) are logged first, on a
    bus that is gone too. All are counted in ``WallStats.rx_drained_at_stop``. The read is bounded,
    :data:`STOP_DRAIN_MAX_FRAMES` frames or :data:`STOP_DRAIN_BUDGET_NS` of wall time, whichever
    comes first, so a flood cannot keep a stopping process alive; an interface error ends it too
    (junk is read past, counted in ``rx_dropped`` as in the run). After an exception,
    ``stop_reason`` is :data:`ERROR` and ``stop_detail`` the exception in one line, and the
    exception then propagates unchanged (the same object, its traceback); a drain that fails on
    something else (a bus raising what no backend should) is a logging warning and ends the drain,
    never replacing the node's exception. The third signal's "exit at once" is kept: the drain is
    bounded as above, and one more signal (a second ``KeyboardInterrupt``, a fourth stop signal's
    ``SystemExit``) raises inside it and ends it where it is, that exception then propagating (the
    first as its context), the log closed as on any exit.

Preparation (optional node method)
    A node with a ``prepare(deadline_ns)`` method is told once per deadline, when at least
    :data:`PREPARE_MIN_NS` remain and no frame is waiting, which deadline comes next, so that
    it can do the work of that tick ahead (the plant integrates to it). A frame delivered after
    it makes the runner prepare again if time is left (docs/INTERFACES.md, "Nodes").
"""

from __future__ import annotations

import errno
import gc
import logging
import os
import struct
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from dbc.frame import Frame
from vbus.busconfig import EchoFilterBus
from vbus.clock import Clock
from vbus.convert import copy_message, has_integer_fields, is_classic_data, to_message
from vbus.errors import NodeError, one_line
from vbus.kernel_drops import KernelDrops
from vbus.log import TimeOrderedLog, open_log_writer
from vbus.node import Node

log = logging.getLogger(__name__)

#: Longest single wait: bounds how long a stop request (signal, :meth:`WallRunner.stop`) waits.
MAX_WAIT_NS = 100_000_000
#: Final approach to a deadline polled with ``recv(0)`` + a short clock sleep, because a
#: blocking ``recv`` timeout overshoots by ~0.1 ms on this kind of host (docs/BENCHMARKS.md).
SPIN_NS = 500_000
#: The last stretch before a deadline is waited for without yielding (``Clock.spin_until``).
BUSY_NS = 200_000
#: Bus polls while busy-waiting are this far apart.
POLL_NS = 20_000
#: A node's optional ``prepare(deadline)`` is called only with at least this much time left.
PREPARE_MIN_NS = 1_000_000
#: A receive timestamp this far from now is taken to be on another timebase: re-anchor.
REANCHOR_NS = 5_000_000_000
#: A receive timestamp this far outside [last time given to the node, now] makes the runner
#: measure the realtime offset again; a change of more than this is a step of the realtime
#: clock, re-anchored at once (the offset is constant otherwise: NTP slews both clocks alike).
CLOCK_STEP_NS = 2_000_000
#: Default half-width of the expected-arrival poll window (module docstring).
POLL_WINDOW_NS = 300_000
#: Lateness resolution of the statistics.
LATENESS_BIN_NS = 10_000
#: Lateness bins kept (``WallStats.lateness_bins``): 10 000 x 10 µs = 0..100 ms to a bin; a
#: tick later than that is counted in one last bin (``WallStats.ticks_beyond_bins``), so the
#: statistics hold at most this many + 1 entries however the lateness spreads over a long run.
LATENESS_BINS = 10_000
#: Every receive failing for this long, with no success in between, is a bus that is gone.
BUS_GONE_NS = 2_000_000_000
#: What ``bus.send`` may raise for a frame it could not put on the bus: counted in
#: ``WallStats.tx_errors``, never fatal. Not only ``CanError``: a backend packing a field may
#: raise ``ValueError`` or ``struct.error`` (python-can's ``serial`` one does for a timestamp
#: beyond its 32 bits of milliseconds), a backend writing to a device may let an ``OSError``
#: through.
SEND_ERRORS: tuple[type[BaseException], ...] = (can.CanError, OSError, ValueError, struct.error)
#: What ``bus.recv`` may raise for bad input or a failing interface: counted, never fatal
#: (python-can's ``CanError`` covers ``CanOperationError``; a backend decoding raw bytes may
#: raise ``ValueError`` or ``struct.error``, or ``TypeError``: python-can's ``serial`` receiver
#: does ``ord()`` of the read that timed out when a frame stops before its end byte, input, not
#: the end of the run; a socket ``OSError``).
RECV_ERRORS: tuple[type[BaseException], ...] = (*SEND_ERRORS, TypeError)
#: The timestamp of every message handed to ``bus.send`` (the log keeps the frame's true time):
#: python-can's default for a new message, which every interface accepts (module docstring,
#: "Transmit timestamps").
TX_TIMESTAMP_S = 0.0
#: The kinds of ``WallStats.rx_dropped``: an exception from ``recv`` whose cause is bad data
#: (udp_multicast's unpack failure, a ``ValueError``, serial's ``TypeError``), any other
#: exception from ``recv`` (the interface), and received frames a classic-CAN node is not given
#: (``malformed_frame``: an id or DLC that is not an integer, which python-can's udp_multicast
#: lets through from a peer).
RX_DROP_KINDS = (
    "undecodable",
    "interface_error",
    "error_frame",
    "remote_frame",
    "fd_frame",
    "oversize_frame",
    "malformed_frame",
)
#: A tick this long after the bus was last found empty first delivers the frames waiting.
DRAIN_LATE_NS = 1_000_000
#: At most this many waiting frames are delivered before an overdue tick.
DRAIN_MAX_FRAMES = 100
#: At the end of a run, at most this many frames waiting on the bus are read and logged...
STOP_DRAIN_MAX_FRAMES = 4096
#: ...for at most this long (ns): a flood cannot keep a stopping process alive.
STOP_DRAIN_BUDGET_NS = 50_000_000
#: The log is written out and flushed this often (ns)...
LOG_FLUSH_PERIOD_NS = 25_000_000
#: ...holding records this long (s) to write them in timestamp order: 75 + 25 = 100 ms of lag.
LOG_HORIZON_S = 0.075


def recv_error_kind(exc: BaseException) -> str:
    """The :data:`RX_DROP_KINDS` kind of an exception raised by ``bus.recv``.

    ``"undecodable"`` when the data was bad: a ``ValueError``, ``struct.error`` or ``TypeError``,
    or a ``CanError`` raised from one that is not an ``OSError`` (udp_multicast's "could not
    unpack received message" wraps msgpack's error); ``"interface_error"`` otherwise.
    """
    if isinstance(exc, (ValueError, struct.error, TypeError)):
        return "undecodable"
    cause = exc.__cause__
    if isinstance(exc, can.CanError) and cause is not None and not isinstance(cause, OSError):
        return "undecodable"
    return "interface_error"


def frame_drop_kind(msg: can.Message) -> str:
    """The :data:`RX_DROP_KINDS` kind of a received frame that is not a classic data frame."""
    if msg.is_error_frame:
        return "error_frame"
    if msg.is_remote_frame:
        return "remote_frame"
    if msg.is_fd:
        return "fd_frame"
    return "oversize_frame"


@dataclass
class WallStats:
    """What a wall-clock run measured. Lateness is ``tick time - deadline`` (ns)."""

    late_threshold_ns: int
    ticks: int = 0
    late_ticks: int = 0
    stale_deadlines: int = 0
    frames_rx: int = 0
    frames_tx: int = 0
    tx_errors: int = 0
    own_echoes_dropped: int = 0
    #: Received frames with the echo filter's marker that matched no frame sent: delivered to
    #: the node and logged like any other (``vbus.busconfig.EchoFilterBus``).
    forged_echoes: int = 0
    #: Frames sent whose echo had not come back when :data:`vbus.busconfig.ECHO_OUTSTANDING_MAX`
    #: later sends awaited theirs: forgotten, so that lost echoes hold no memory (an echo that
    #: still comes after is delivered as forged). ``own_echoes_dropped + echoes_forgotten +``
    #: the echoes still outstanding at the end = the frames sent.
    echoes_forgotten: int = 0
    rx_clamped: int = 0
    rx_reanchored: int = 0
    #: Received frames stamped 0.0 (no timestamp): given the time they were read.
    rx_unstamped: int = 0
    duration_ns: int = 0
    poll_window_ns: int = 0
    poll_windows: int = 0
    window_polls: int = 0
    window_frames: int = 0
    stop_reason: str = ""
    #: What ended the run, in words, when the reason alone does not say it (``"bus gone"``).
    stop_detail: str = ""
    max_lateness_ns: int = 0
    #: Ticks by lateness // :data:`LATENESS_BIN_NS`, at most :data:`LATENESS_BINS` + 1 keys:
    #: key :data:`LATENESS_BINS` holds every tick later than the bins' span.
    lateness_bins: Counter[int] = field(default_factory=Counter)
    #: Received input that was not given to the node, by kind (:data:`RX_DROP_KINDS`).
    rx_dropped: Counter[str] = field(default_factory=Counter)
    #: Frames delivered before an overdue tick (module docstring, "After a host stall").
    drained_frames: int = 0
    #: Frames not given to the node when the run ended: those waiting on the bus, and those
    #: read but not given yet (behind the one the node raised at, in a drain after a stall):
    #: logged as received (when there is a log), never given to the node (module docstring,
    #: "Frames waiting at the stop").
    rx_drained_at_stop: int = 0
    #: Why the log could no longer be written (module docstring, "A log that fails"); "": never.
    log_error: str = ""
    #: Records the log lost once it failed: those not pushed to the operating system by its
    #: last successful flush (held back, or in the writer's buffers) and every later one.
    log_unwritten: int = 0
    #: Records the log wrote before their reorder horizon had passed, because it held
    #: :data:`vbus.log.REORDER_MAX_PENDING` already (stamps far ahead of its clock, a flood):
    #: written, maybe out of timestamp order (:class:`vbus.log.TimeOrderedLog`).
    log_written_early: int = 0
    #: Frames the kernel dropped at the bus's receive socket, its buffer full, since the
    #: runner was made: never read, in no other count (module docstring, "Frames the kernel
    #: dropped"). None: not measurable on this interface (or the reading failed).
    rx_kernel_dropped: int | None = None

    @property
    def rx_not_classic(self) -> int:
        """Received frames that were not classic data frames (error, remote, FD, oversize)."""
        return sum(n for kind, n in self.rx_dropped.items() if kind.endswith("_frame"))

    def record_tick(self, lateness_ns: int) -> None:
        """Count one tick that came ``lateness_ns`` after its deadline."""
        self.ticks += 1
        lateness_ns = max(0, lateness_ns)
        self.lateness_bins[min(lateness_ns // LATENESS_BIN_NS, LATENESS_BINS)] += 1
        self.max_lateness_ns = max(self.max_lateness_ns, lateness_ns)
        if lateness_ns > self.late_threshold_ns:
            self.late_ticks += 1

    @property
    def ticks_beyond_bins(self) -> int:
        """Ticks later than the bins' span (:data:`LATENESS_BINS` x :data:`LATENESS_BIN_NS`)."""
        return self.lateness_bins.get(LATENESS_BINS, 0)

    def lateness_percentile_ns(self, q: float) -> int:
        """Tick lateness not exceeded by ``q`` percent of ticks (ns; 0 if none): the upper edge of
        its bin, or the largest lateness if that is less (the bin holding the largest lateness
        ends above it: 100 ticks on time are not a median of 10 µs beside a maximum of 0). A
        percentile among the ticks beyond the bins' span is the largest lateness."""
        if not self.ticks:
            return 0
        rank = q / 100.0 * self.ticks
        seen = 0
        for bin_index in sorted(self.lateness_bins):
            seen += self.lateness_bins[bin_index]
            if seen >= rank:
                if bin_index >= LATENESS_BINS:
                    break
                return min((bin_index + 1) * LATENESS_BIN_NS, self.max_lateness_ns)
        return self.max_lateness_ns

    def summary(self) -> str:
        """One line for humans (stderr at exit)."""
        p50, p99 = (self.lateness_percentile_ns(q) / 1e6 for q in (50, 99))
        reason = (
            f"{self.stop_reason} ({self.stop_detail})" if self.stop_detail else self.stop_reason
        )
        return (
            f"{reason}: {self.duration_ns / 1e9:.3f} s, ticks {self.ticks}, "
            f"late >{self.late_threshold_ns / 1e6:g} ms {self.late_ticks}, "
            f"lateness p50 {p50:.2f} ms p99 {p99:.2f} ms max {self.max_lateness_ns / 1e6:.2f} ms, "
            f"rx {self.frames_rx}, tx {self.frames_tx}, tx errors {self.tx_errors}, "
            f"own echoes dropped {self.own_echoes_dropped}, forged echoes {self.forged_echoes}, "
            + (
                "kernel dropped: not measurable on this interface"
                if self.rx_kernel_dropped is None
                else f"kernel dropped {self.rx_kernel_dropped}"
            )
            + (f", rx dropped {dict(sorted(self.rx_dropped.items()))}" if self.rx_dropped else "")
            + (f", rx unstamped {self.rx_unstamped}" if self.rx_unstamped else "")
            + (f", echoes forgotten {self.echoes_forgotten}" if self.echoes_forgotten else "")
            + (
                f", {self.ticks_beyond_bins} ticks beyond "
                f"{LATENESS_BINS * LATENESS_BIN_NS / 1e6:g} ms late"
                if self.ticks_beyond_bins
                else ""
            )
            + (
                f", log records written early (out of order) {self.log_written_early}"
                if self.log_written_early
                else ""
            )
            + (
                f", drained at stop {self.rx_drained_at_stop} (read after the stop, not handled)"
                if self.rx_drained_at_stop
                else ""
            )
            + (
                f", log failed ({self.log_error}): {self.log_unwritten} records not written"
                if self.log_error
                else ""
            )
        )


#: What writing a log may raise (a full disk: ``OSError`` ENOSPC; a file closed under it:
#: ``ValueError``; a record a binary writer cannot pack: ``struct.error``): the log is then
#: given up, never the run (module docstring).
LOG_ERRORS: tuple[type[BaseException], ...] = (OSError, ValueError, struct.error)


class _FailedLog:
    """What stands in for a log that could not be written: it counts what it is given."""

    dirty = False

    def __init__(self, stats: WallStats) -> None:
        self._stats = stats

    def __call__(self, msg: can.Message) -> None:
        self._stats.log_unwritten += 1

    def flush(self, now_s: float) -> None:
        pass

    def stop(self) -> None:
        pass


#: ``WallStats.stop_reason`` of a run ended because every receive failed for ``bus_gone_ns``.
BUS_GONE = "bus gone"
#: ``WallStats.stop_reason`` of a run that a stop request (:meth:`WallRunner.stop`) ended.
STOPPED = "stopped"
#: ``WallStats.stop_reason`` of a run that reached its ``max_duration_ns``.
MAX_DURATION = "max duration"
#: ``WallStats.stop_reason`` of a run that an exception ended (the node's, the runner's
#: :class:`vbus.errors.NodeError`); ``stop_detail``: the exception in one line.
ERROR = "error"
#: A flush time that never comes (no log).
_NEVER_NS = 1 << 62
#: After an interface error, the next receive is tried this much later (ns).
INTERFACE_RETRY_NS = 1_000_000


#: ``WallStats.log_error`` of a log whose file was deleted (or replaced) during the run.
LOG_GONE = "the log file was deleted or replaced during the run"


def _hold_file(writer: can.Listener) -> int | None:
    """A descriptor of the file a python-can writer writes to, its own (a duplicate: it stays
    open after the writer closes its file), or None for a writer without a file descriptor."""
    file = getattr(writer, "file", None)
    fileno = getattr(file, "fileno", None)
    if not callable(fileno):
        return None
    try:
        return os.dup(fileno())
    except (OSError, ValueError):  # io.UnsupportedOperation is both
        return None


def _stamp_of(msg: can.Message) -> float:
    return float(msg.timestamp)


def runs_real_time() -> bool:
    """Whether this process runs under a real-time policy (SCHED_FIFO or SCHED_RR)."""
    if not hasattr(os, "sched_getscheduler"):
        return False
    return os.sched_getscheduler(0) in (os.SCHED_FIFO, os.SCHED_RR)


class WallRunner:
    """Run one node on a python-can bus until stopped, finished or out of time.

    Parameters
    ----------
    node
        The hosted node.
    bus
        An open python-can bus (the caller shuts it down).
    clock
        Monotonic clock (:class:`vbus.clock.MonotonicClock`; a fake one in tests).
    log_path
        Optional log of every frame sent and received; python-can's writer is chosen by suffix
        (``.log`` candump, ``.asc``, ``.blf``, ...), records in timestamp order
        (:class:`vbus.log.TimeOrderedLog`). Closed, everything written, on every exit from
        :meth:`run`.
    stop_when
        Checked after every event; True ends the run (e.g. ``lambda: node.finished``).
    max_duration_ns
        End the run at this node time (ns).
    late_threshold_ns
        A tick later than this counts in ``late_ticks`` (ns).
    log_channel
        Channel name written in the log (None: the writer's default, ``vcan0`` for candump).
    poll_window_ns
        Half-width of the expected-arrival poll window around a node's
        ``expected_frame_ns()`` (ns; 0 disables it; None, the default: :data:`POLL_WINDOW_NS`,
        or none when the process runs under a real-time policy at :meth:`run`; module
        docstring).
    bus_gone_ns
        End the run (``"bus gone"``) once every receive has failed for this long (ns; module
        docstring, "Hostile or broken bus").
    """

    def __init__(
        self,
        node: Node,
        bus: can.BusABC,
        clock: Clock,
        log_path: str | os.PathLike[str] | None = None,
        *,
        stop_when: Callable[[], bool] | None = None,
        max_duration_ns: int | None = None,
        late_threshold_ns: int = 2_000_000,
        log_channel: str | None = None,
        poll_window_ns: int | None = None,
        bus_gone_ns: int = BUS_GONE_NS,
    ) -> None:
        if poll_window_ns is not None and poll_window_ns < 0:
            raise ValueError(f"poll_window_ns must be >= 0, got {poll_window_ns}")
        if bus_gone_ns <= 0:
            raise ValueError(f"bus_gone_ns must be > 0, got {bus_gone_ns}")
        self._poll_window_auto = poll_window_ns is None
        if poll_window_ns is None:
            poll_window_ns = POLL_WINDOW_NS
        self._node = node
        self._bus = bus
        self._clock = clock
        self._now_ns = clock.now_ns  # bound once: read on every received frame
        self._log_path = log_path
        self._stop_when = stop_when
        self._max_duration_ns = max_duration_ns
        self._log_channel = log_channel
        self._stop_requested = False
        self._t0_ns = 0
        self._offset_ns = 0
        self._last_node_ns = 0
        self._last_tick_ns: int | None = None
        # The node's own deadline (before any deferral) at the last tick, to infer its step.
        self._node_deadline_ns: int | None = None
        # The deadline the loop last waited for (the stale deferral applied), None: none.
        self._wake_deadline_ns: int | None = None
        self._last_node_deadline_ns = 0
        self._counted_stale_ns: int | None = None
        self._writer: TimeOrderedLog | _FailedLog | None = None
        self._ordered: TimeOrderedLog | None = None  # the log opened by run(), failed or not
        # A descriptor of the log file being written, held to see whether that file is still
        # linked anywhere (module docstring, "A log that fails"); closed at the end of run().
        self._log_fd: int | None = None
        self._log_moved_warned = False
        self._flush_due_ns = _NEVER_NS
        self.stats = WallStats(late_threshold_ns=late_threshold_ns)
        # Receiving: the bus's own recv while it works; _recv_probing while receives fail, to
        # see the first success (nothing is counted on the healthy path).
        self._recv: Callable[[float], can.Message | None] = bus.recv
        self._bus_gone_ns = bus_gone_ns
        self._failing_since_ns: int | None = None
        self._bus_gone = ""
        self._empty_at_ns = 0  # node time at which a receive last found nothing waiting
        # Frames read from the bus and not given to the node yet (a drain before an overdue
        # tick): logged as drained if the run ends first, by an exception included.
        self._read_ahead: deque[can.Message] = deque()
        self._polling = False  # the last loop turn polled inside a poll window
        prepare = getattr(node, "prepare", None)
        self._prepare: Callable[[int], object] | None = prepare if callable(prepare) else None
        self._prepared_ns: int | None = None  # the deadline the node last prepared for
        settle = getattr(node, "settle", None)
        self._settle: Callable[[], object] | None = settle if callable(settle) else None
        expected = getattr(node, "expected_frame_ns", None)
        self._expected: Callable[[], int | None] | None = (
            expected if callable(expected) and poll_window_ns > 0 else None
        )
        self._poll_window_ns = poll_window_ns
        self._window_open: int | None = None  # the expectation whose window is being polled
        self._window_done: int | None = None  # the expectation whose window is over
        # Our frames go out already carrying the echo filter's marker: it need not copy them.
        self._tx_channel = bus.marker if isinstance(bus, EchoFilterBus) else None
        self._tx_send = bus.send_marked if isinstance(bus, EchoFilterBus) else bus.send
        self._kernel_drops = KernelDrops(bus)  # from here on (module docstring)
        self._kernel_drops_warned = False
        self._kernel_drops_final = False  # read at the end of run(): the count is final

    def stop(self) -> None:
        """Ask the loop to end (safe from a signal handler or another thread)."""
        # A plain attribute, not a lock-based Event: a signal handler may run at any point.
        self._stop_requested = True

    def now_ns(self) -> int:
        """Current node time (ns)."""
        return self._clock.now_ns() - self._t0_ns

    def count_kernel_drops(self) -> int | None:
        """Read the frames the kernel has dropped at the bus's receive socket so far into
        ``stats.rx_kernel_dropped`` and return it (None: not measurable); the first non-zero
        count is a logging warning. :meth:`run` reads it at its end; a tool that saves results
        during the run calls it before each save (a read of ``/proc`` or a ``getsockopt``:
        never on the path of a frame). After :meth:`run` it returns the count read at its
        end (the bus may be shut down since)."""
        if self._kernel_drops_final:
            return self.stats.rx_kernel_dropped
        dropped = self.stats.rx_kernel_dropped = self._kernel_drops.since_start()
        if dropped and not self._kernel_drops_warned:
            self._kernel_drops_warned = True
            log.warning(
                "the kernel dropped %d frames at the bus's receive socket (its buffer was full: "
                "a flood, or this process stalled): never received, further drops only counted",
                dropped,
            )
        return dropped

    def count_echoes(self) -> None:
        """Copy the echo filter's counts so far (``vbus.busconfig.EchoFilterBus``: own echoes
        dropped, forged echoes, echoes forgotten) into :attr:`stats`; nothing on another bus.
        :meth:`run` copies them at its end; a tool that saves results during the run calls it
        before each save (three attribute reads)."""
        bus = self._bus
        if isinstance(bus, EchoFilterBus):
            self.stats.own_echoes_dropped = bus.own_echoes_dropped
            self.stats.forged_echoes = bus.forged_echoes
            self.stats.echoes_forgotten = bus.echoes_forgotten

    def run(self) -> WallStats:
        """Run the loop; return the statistics (also kept in :attr:`stats`).

        Exceptions from the bus or the node propagate, unchanged, after the frames waiting have
        been drained (module docstring, "Frames waiting at the stop") and the log closed;
        :attr:`stats` then has ``stop_reason`` :data:`ERROR`.
        """
        # Everything alive at start-up (the DBC, the codec tables, python-can, numpy: some 30 000
        # objects) is moved out of the cyclic collector's reach: a collection traversing them
        # stalls the loop for milliseconds (docs/BENCHMARKS.md, "Measurements behind the code")
        # at a random frame.
        # The loop itself makes little cyclic garbage, so only young objects are ever scanned.
        # Undone at the end. A caller that had frozen the heap itself manages the permanent
        # generation (as around vbus.sim's runs): the run freezes nothing more, since what it
        # froze would stay frozen (its cyclic garbage never collected) until the caller's
        # unfreeze, a campaign's end. The log is opened first: a log refused (another run's, a
        # planted link) raises before the freeze, which only the try below undoes.
        if self._log_path is not None:
            file_writer = open_log_writer(self._log_path)  # not through a planted link
            self._writer = self._ordered = TimeOrderedLog(file_writer, horizon_s=LOG_HORIZON_S)
            self._flush_due_ns = LOG_FLUSH_PERIOD_NS
            self._log_fd = _hold_file(file_writer)
        gc.collect()
        freeze = gc.get_freeze_count() == 0
        if freeze:
            gc.freeze()
        if self._poll_window_auto and runs_real_time():
            self._expected = None  # no default window under a real-time policy (docstring)
        self._t0_ns = self._clock.now_ns()
        self._offset_ns = self._clock.realtime_offset_ns()
        self.stats.poll_window_ns = self._poll_window_ns if self._expected is not None else 0
        try:
            try:
                reason = self.stats.stop_reason = self._loop()
            except BaseException as exc:  # a KeyboardInterrupt, a SystemExit too (docstring)
                self._ended_by_error(exc)
                raise  # the exception unchanged: the drain's own failure never replaces it
            self.stats.stop_detail = self._bus_gone
            self._drain_at_stop(read_bus=reason != BUS_GONE)
        finally:
            if freeze:
                gc.unfreeze()
            self.stats.duration_ns = self.now_ns()
            self.count_kernel_drops()
            self._kernel_drops_final = True
            self.count_echoes()
            try:
                if self._writer is not None:
                    try:
                        self._writer.stop()
                    except LOG_ERRORS as exc:
                        self._log_failed(exc)
                    self._writer = None
                    if self._ordered is not None:
                        self.stats.log_written_early = self._ordered.written_early
                    if not self.stats.log_error and self._log_gone():
                        self.stats.log_error = LOG_GONE  # in the last flush period
            finally:
                if self._log_fd is not None:
                    os.close(self._log_fd)
                    self._log_fd = None
        return self.stats

    def _log_gone(self) -> bool:
        """Whether the file being written is linked nowhere any more (deleted, its directory
        deleted, or a file renamed over it): what is written goes to a file nobody can open.

        A file only renamed is not gone: it is written on, and the first time the path is
        found naming another file or none, a warning says so. A status that cannot be read
        (of the file or of the path) is no proof of loss: the log is kept.
        """
        fd = self._log_fd
        if fd is None:
            return False
        try:
            status = os.fstat(fd)
        except OSError:
            return False
        if status.st_nlink == 0:
            return True
        if not self._log_moved_warned:
            self._warn_if_moved(status)
        return False

    def _warn_if_moved(self, status: os.stat_result) -> None:
        """Warn (once) if the log's path names another file than ``status``'s, or none."""
        try:
            at_path = os.stat(self._log_path) if self._log_path is not None else None
        except FileNotFoundError:
            at_path = None
        except OSError:
            return  # cannot tell now: maybe at the next flush
        if at_path is not None and (at_path.st_dev, at_path.st_ino) == (
            status.st_dev,
            status.st_ino,
        ):
            return
        self._log_moved_warned = True
        now_names = "another file" if at_path is not None else "no file"
        log.warning(
            "log %s: the path now names %s; still writing to the log file under its new name",
            self._log_path,
            now_names,
        )

    def _log_failed(self, exc: BaseException) -> None:
        """The log could not be written (``exc``): give it up, count what it does not get, and
        run on (module docstring, "A log that fails")."""
        writer = self._writer
        if not isinstance(writer, TimeOrderedLog):
            return
        self._writer = _FailedLog(self.stats)
        self._flush_due_ns = _NEVER_NS
        self.stats.log_unwritten += writer.not_on_disk
        detail = f"{type(exc).__name__}: {one_line(exc)}"
        self.stats.log_error = detail
        log.warning("log %s: write failed (%s): no longer logging", self._log_path, detail)
        writer.abandon()  # what it can still write of what it holds (a full disk: nothing)

    def _loop(self) -> str:
        while True:
            if self._stop_requested:
                return BUS_GONE if self._bus_gone else STOPPED
            if self._stop_when is not None and self._stop_when():
                return "finished"
            now = self._now_ns() - self._t0_ns
            if now >= self._flush_due_ns:
                if self._polling:
                    self._polling = False  # not inside a poll window: once it is over
                else:
                    self._flush_log(now)
            end = self._max_duration_ns
            if end is not None and now >= end:
                return MAX_DURATION
            deadline = self._effective_deadline()
            if deadline is not None and deadline <= now:
                self._overdue(now, deadline)
                continue
            if (
                self._prepare is not None
                and deadline is not None
                and deadline != self._prepared_ns
                and deadline - now >= PREPARE_MIN_NS
                and (end is None or deadline < end)
            ):
                try:
                    msg = self._recv(0.0)
                except RECV_ERRORS as exc:
                    self._recv_failed(exc)
                    continue
                if msg is not None:
                    self._receive(msg)
                else:
                    self._empty_at_ns = now
                    self._prepared_ns = deadline
                    self._prepare(deadline)
                continue
            wake = now + MAX_WAIT_NS
            for limit in (deadline, end):
                if limit is not None:
                    wake = min(wake, limit)
            # A blocking wait ends at the next flush while the log holds records.
            writer = self._writer
            cap = self._flush_due_ns if writer is not None and writer.dirty else wake
            if self._expected is not None and self._window(now, wake, cap):
                continue
            self._wait(now, wake, cap)

    def _overdue(self, now: int, deadline: int) -> None:
        """Tick the node for its ``deadline`` (ns), due at ``now``; after a stall, the frames
        already waiting first (module docstring, "After a host stall")."""
        if now - self._empty_at_ns <= DRAIN_LATE_NS:
            self._tick(now, deadline)  # the usual case: the final approach just polled the bus
            return
        held = self._drain(now)
        if self._stop_requested:
            return  # the bus is gone: no tick, the loop ends
        # The frames may have moved the node's deadline (a receive timeout, a schedule). The
        # tick is given the time after the drain: the answers to the drained frames were
        # stamped with the clock as they went out, and the tick's frames go out after them.
        now = self.now_ns()
        moved = self._effective_deadline()
        if moved is not None and moved <= now:
            self._tick(now, moved)
        if held is not None:
            self._read_ahead.popleft()  # (held: the only frame left there)
            self._receive(held)

    def _drain(self, now: int) -> can.Message | None:
        """Deliver the frames waiting on the bus stamped at or before ``now`` (node time), in
        stamp order, at most :data:`DRAIN_MAX_FRAMES` reads; return the first frame stamped
        after ``now`` (for the caller to deliver after the tick), or None."""
        # Each frame read is kept in _read_ahead until it is given: a run that ends meanwhile
        # (an exception from the bus or the node) logs what is there (_drain_at_stop).
        pending = self._read_ahead  # (empty here: the caller gave the last drain's held frame)
        held: can.Message | None = None
        t0_offset = self._t0_ns + self._offset_ns
        for _ in range(DRAIN_MAX_FRAMES):
            try:
                msg = self._recv(0.0)
            except RECV_ERRORS as exc:
                self._recv_failed(exc)
                if self._stop_requested or recv_error_kind(exc) == "interface_error":
                    break  # (junk is read past: good frames may wait behind it)
                continue
            if msg is None:
                self._empty_at_ns = now
                break
            ahead_ns = round(msg.timestamp * 1e9) - t0_offset - now
            if 0 < ahead_ns <= REANCHOR_NS:  # (one far off is re-anchored when delivered)
                held = msg
                break
            pending.append(msg)
        batch = sorted(pending, key=_stamp_of)  # stable: arrival order at equal stamps
        pending.clear()
        pending.extend(batch)
        if held is not None:
            pending.append(held)  # given by the caller after the tick
        for _ in batch:
            self.stats.drained_frames += 1  # (given: one the node raises at is not logged twice)
            self._receive(pending.popleft())
        return held

    def _ended_by_error(self, exc: BaseException) -> None:
        """The loop raised ``exc`` (the node's exception, the runner's :class:`NodeError`, a
        ``KeyboardInterrupt``, ``SystemExit`` or stop signal raised where the loop was): say so
        in the statistics and drain as at a stop, unless the bus is gone; a drain that fails
        is a warning (module docstring, "Frames waiting at the stop")."""
        self.stats.stop_reason = ERROR
        self.stats.stop_detail = f"{type(exc).__name__}: {one_line(exc)}"
        try:
            self._drain_at_stop(read_bus=not self._bus_gone)
        except Exception as drain_exc:
            log.warning(
                "reading the frames waiting on the bus after the run's error failed "
                "(%s: %s): %d read, the others not logged",
                type(drain_exc).__name__,
                one_line(drain_exc),
                self.stats.rx_drained_at_stop,
            )

    def _drain_at_stop(self, *, read_bus: bool) -> None:
        """Log the frames waiting as the run ends, without giving them to the node: those
        already read but not given (``_read_ahead``), then, if ``read_bus`` (not on a bus that
        is gone), those waiting on the bus, at most :data:`STOP_DRAIN_MAX_FRAMES`, for at most
        :data:`STOP_DRAIN_BUDGET_NS` (module docstring, "Frames waiting at the stop")."""
        read_ahead = self._read_ahead
        while read_ahead:
            self._log_at_stop(read_ahead.popleft())
        if not read_bus:
            return
        now_ns = self._now_ns
        until = now_ns() + STOP_DRAIN_BUDGET_NS
        for _ in range(STOP_DRAIN_MAX_FRAMES):
            try:
                msg = self._recv(0.0)
            except RECV_ERRORS as exc:
                kind = recv_error_kind(exc)
                self._count_drop(kind, f"{type(exc).__name__}: {one_line(exc, cause_type=True)}")
                if kind == "interface_error":
                    break
                continue
            if msg is None:
                break
            self._log_at_stop(msg)
            if now_ns() >= until:
                break

    def _log_at_stop(self, msg: can.Message) -> None:
        """Log ``msg``, read as the run ends, as received and count it (never to the node)."""
        if not has_integer_fields(msg):
            self._count_drop("malformed_frame", f"id {msg.arbitration_id!r}, dlc {msg.dlc!r}")
            return
        unstamped = msg.timestamp == 0.0
        if unstamped:
            self.stats.rx_unstamped += 1
        stamp_s = (self._now_ns() + self._offset_ns) / 1e9 if unstamped else None
        self._record(msg, is_rx=True, timestamp_s=stamp_s)
        self.stats.rx_drained_at_stop += 1

    def _recv_probing(self, timeout: float) -> can.Message | None:
        """``bus.recv`` while receives fail: the first one that does not raise ends the run of
        failures (and this probing)."""
        msg = self._bus.recv(timeout)
        self._failing_since_ns = None
        self._recv = self._bus.recv
        return msg

    def _recv_failed(self, exc: BaseException) -> None:
        """A receive raised ``exc``: count it by kind, warn once per kind, and end the run once
        every receive has failed for ``bus_gone_ns``.

        Only interface errors make up such a run of failures: an undecodable datagram is data
        that arrived, so the bus is there. (A flood of junk fills a udp_multicast socket's
        buffer until every receive returns junk; counting it would let anyone who can send a
        datagram end the node.) Junk neither starts nor ends a run of interface errors."""
        kind = recv_error_kind(exc)
        self._count_drop(kind, f"{type(exc).__name__}: {one_line(exc, cause_type=True)}")
        if kind != "interface_error":
            return  # read again at once: the next datagram may be a good frame
        now = self.now_ns()
        since = self._failing_since_ns
        if since is None:
            self._failing_since_ns = now
            self._recv = self._recv_probing
        elif now - since >= self._bus_gone_ns:
            self._bus_gone = (
                f"every receive failed for {(now - since) / 1e9:.1f} s, last "
                f"{type(exc).__name__}: {one_line(exc, cause_type=True)}"
            )
            self._stop_requested = True
            return
        # A failing interface raises at once: do not spin on it, but do not sleep past the
        # node's next deadline either (its tick would be late by up to the retry time).
        until = now + INTERFACE_RETRY_NS
        deadline = self._wake_deadline_ns
        if deadline is not None and deadline < until:
            until = max(now, deadline)
        self._clock.sleep_until(self._t0_ns + until)

    def _count_drop(self, kind: str, detail: str) -> None:
        dropped = self.stats.rx_dropped
        if not dropped[kind]:
            log.warning("received %s (%s): dropped, further ones only counted", kind, detail)
        dropped[kind] += 1

    def _flush_log(self, now: int) -> None:
        """Write out the log's records older than its horizon and flush the file."""
        assert self._writer is not None
        try:
            self._writer.flush((now + self._t0_ns + self._offset_ns) / 1e9)
        except LOG_ERRORS as exc:
            self._log_failed(exc)
            return
        if self._log_gone():
            self._log_failed(FileNotFoundError(errno.ENOENT, LOG_GONE))
            return
        self._flush_due_ns = now + LOG_FLUSH_PERIOD_NS

    def _window(self, now: int, wake: int, cap: int) -> bool:
        """The expected-arrival poll window (module docstring); False: wait as usual.

        True after one poll inside the window, or one blocking wait until it opens; the loop
        then checks the deadlines and stop conditions again.
        """
        assert self._expected is not None
        expected = self._expected()
        if expected is None or expected == self._window_done:
            return False
        half = self._poll_window_ns
        if now >= expected + half:
            self._window_done = expected  # over (or missed): back to blocking
            self._window_open = None
            return False
        opens = expected - half
        if now >= opens:
            if expected != self._window_open:
                self._window_open = expected
                self.stats.poll_windows += 1
            self.stats.window_polls += 1
            self._polling = True
            try:
                msg = self._recv(0.0)
            except RECV_ERRORS as exc:
                self._recv_failed(exc)
                return True
            if msg is not None:
                self.stats.window_frames += 1
                self._receive(msg)
            else:
                self._empty_at_ns = now
                os.sched_yield()  # the sender may be waiting for this CPU: let it run
            return True
        # Before the window: block until it opens, unless the deadline (or the end) comes
        # first, or is already so close that _wait's final approach must take over.
        until = min(opens, wake - SPIN_NS, cap)
        if until <= now:
            return False
        try:
            msg = self._recv((until - now) / 1e9)
        except RECV_ERRORS as exc:
            self._recv_failed(exc)
            return True
        if msg is not None:
            self._receive(msg)
        else:
            self._empty_at_ns = now
        return True

    def _wait(self, now: int, wake: int, cap: int) -> None:
        """Wait for a frame until ``wake`` (ns), the final approach to it included; a blocking
        wait ends at ``cap`` (the next log flush) if that comes first."""
        remaining = wake - now
        try:
            if remaining > SPIN_NS:
                msg = self._recv(max(0, min(remaining - SPIN_NS, cap - now)) / 1e9)
            else:
                msg = self._recv(0.0)
        except RECV_ERRORS as exc:
            self._recv_failed(exc)
            return
        if msg is None:
            self._empty_at_ns = now
            if remaining <= BUSY_NS:
                self._clock.spin_until(self._t0_ns + min(wake, now + POLL_NS))
            elif remaining <= SPIN_NS:
                target = min(wake - BUSY_NS, now + SPIN_NS // 10)
                self._clock.sleep_until(self._t0_ns + target)
        else:
            self._receive(msg)

    def _effective_deadline(self) -> int | None:
        deadline = self._wake_deadline_ns = self._node_deadline_ns = self._node.next_deadline_ns()
        last_tick = self._last_tick_ns
        if deadline is None or last_tick is None or deadline > last_tick:
            return deadline
        step = deadline - self._last_node_deadline_ns
        if step <= 0:
            raise NodeError(
                f"node did not advance its deadline after a tick at {last_tick} ns "
                f"(deadline {deadline} ns)"
            )
        if deadline != self._counted_stale_ns:
            self._counted_stale_ns = deadline
            self.stats.stale_deadlines += 1
        deferred = self._wake_deadline_ns = deadline + ((last_tick - deadline) // step + 1) * step
        return deferred

    def _tick(self, now: int, deadline: int) -> None:
        self.stats.record_tick(now - deadline)
        self._last_tick_ns = now
        if self._node_deadline_ns is not None:
            self._last_node_deadline_ns = self._node_deadline_ns
        self._last_node_ns = now
        self._send_all(self._node.on_tick(now), now)
        if self._settle is not None:
            self._settle()

    def _receive(self, msg: can.Message) -> None:
        # On the reaction path (frame in -> answer out): no call that is not needed, and the
        # answer goes out before any bookkeeping of it (see _send_all).
        if (type(msg.arbitration_id) is not int or type(msg.dlc) is not int) and not (
            has_integer_fields(msg)
        ):
            # A peer's datagram with a float id or DLC (vbus.convert.has_integer_fields): no
            # frame, and not loggable (the writers format and pack them as integers).
            self._count_drop("malformed_frame", f"id {msg.arbitration_id!r}, dlc {msg.dlc!r}")
            return
        unstamped = msg.timestamp == 0.0  # python-can's "no timestamp" (module docstring)
        read_ns = self._now_ns() if unstamped else 0
        if unstamped:
            self.stats.rx_unstamped += 1
        if self._writer is not None:
            self._record(
                msg,
                is_rx=True,
                timestamp_s=(read_ns + self._offset_ns) / 1e9 if unstamped else None,
            )
        if not is_classic_data(msg):
            # Error, remote or CAN FD frames: logged, never given to a classic-CAN node.
            self._count_drop(frame_drop_kind(msg), f"id 0x{msg.arbitration_id:X}")
            return
        frame = Frame(msg.arbitration_id, bytes(msg.data), bool(msg.is_extended_id))
        stats = self.stats
        stats.frames_rx += 1
        t0 = self._t0_ns
        now = (read_ns if unstamped else self._now_ns()) - t0
        stamp = now if unstamped else round(msg.timestamp * 1e9) - self._offset_ns - t0
        if abs(stamp - now) > REANCHOR_NS:
            self._reanchored(f"receive timestamps are {(stamp - now) / 1e9:.3f} s off the clock")
            self._offset_ns += stamp - now
            stamp = now
        last = self._last_node_ns
        if stamp < last or stamp > now:
            stamp = self._outside_window(stamp, last, now)
        self._last_node_ns = stamp
        self._prepared_ns = None  # the frame may have changed what the node prepared
        out = self._node.on_frame(frame, stamp)
        if out:
            self._send_all(out, now)
        if self._settle is not None:
            self._settle()  # the node's deferred work, now that its answer is on the bus

    def _reanchored(self, why: str) -> None:
        """Count a re-anchor of the receive timestamps (``why``); only the first is a warning.

        A warning per event would be a line on stderr per frame of a peer whose stamps jump
        between timebases (a ``serial`` peer's stamps are its own).
        """
        stats = self.stats
        if not stats.rx_reanchored:
            log.warning("%s: receive timestamps re-anchored (further re-anchors only counted)", why)
        stats.rx_reanchored += 1

    def _outside_window(self, stamp: int, last: int, now: int) -> int:
        """A receive stamp before the last time given to the node or after now (node ns):
        clamped into that window, after a re-anchor if the realtime clock has stepped (module
        docstring, "Receive timestamps")."""
        if stamp < last - CLOCK_STEP_NS or stamp > now + CLOCK_STEP_NS:
            step = self._clock.realtime_offset_ns() - self._offset_ns
            if abs(step) > CLOCK_STEP_NS:
                self._reanchored(f"the realtime clock stepped by {step / 1e9:+.3f} s")
                self._offset_ns += step
                stamp -= step
        if stamp < last or stamp > now:
            self.stats.rx_clamped += 1
            stamp = min(max(stamp, last), now)
        return stamp

    def _send_all(self, frames: list[Frame], now: int) -> None:
        """Send the node's answer to the event of node time ``now`` (ns).

        The frames are logged with ``now``, the time the runner read for that event, not
        with a clock read of their own: between a frame in and the answer out there is no
        clock read that the answer does not need (on a User-Mode-Linux host, the vcan VM, one
        is a ~24 µs system call). The logged stamps thus precede the send by the node's
        processing time, tens of µs. The message sent carries :data:`TX_TIMESTAMP_S` (module
        docstring, "Transmit timestamps"). Each frame is on the bus before its counting and
        logging.
        """
        send = self._tx_send
        channel = self._tx_channel
        stamp_s = (now + self._t0_ns + self._offset_ns) / 1e9
        for frame in frames:
            msg = to_message(frame, TX_TIMESTAMP_S, channel=channel, is_rx=False)
            try:
                send(msg)
            except SEND_ERRORS as exc:
                # A full transmit queue, a bus-off, a frame the backend cannot pack must not
                # kill the node: count, go on.
                if not self.stats.tx_errors:
                    log.warning("send failed (further failures only counted): %s", exc)
                self.stats.tx_errors += 1
                continue
            self.stats.frames_tx += 1
            if self._writer is not None:
                self._record(msg, is_rx=False, timestamp_s=stamp_s)

    def _record(self, msg: can.Message, *, is_rx: bool, timestamp_s: float | None = None) -> None:
        """Log ``msg`` at ``timestamp_s`` (None: its own timestamp, that of a frame received)."""
        writer = self._writer
        if writer is None:
            return
        # A copy: the writer must see our channel name, not a peer's echo marker.
        message = copy_message(msg, self._log_channel, is_rx=is_rx, timestamp_s=timestamp_s)
        try:
            writer(message)
        except LOG_ERRORS as exc:
            self._log_failed(exc)
