"""The one module of ``vbus`` that reads the clock; and a fake clock for tests.

Times are integer nanoseconds. ``now_ns`` is ``time.monotonic_ns`` (never steps, unaffected by
NTP); ``realtime_offset_ns`` is the offset of ``CLOCK_REALTIME`` (``time.time_ns``), the clock
python-can stamps most received frames with (virtual, udp_multicast, SocketCAN), from it.
"""

from __future__ import annotations

import time
from typing import Protocol

#: Below this remaining time ``sleep_until`` stops sleeping coarsely and yields with ``sleep(0)``:
#: ``time.sleep`` on this kind of host overshoots by about 0.1 ms at best and by tens of ms under
#: load (docs/BENCHMARKS.md, measurements), so a coarse sleep that ends this early still lands
#: before the deadline.
SPIN_NS = 1_500_000

#: Monotonic seconds, for what python-can measures in float seconds (a receive timeout's time
#: left, as in ``vbus.busconfig.EchoFilterBus.recv``).
monotonic_s = time.monotonic


class Clock(Protocol):
    """What a runner needs from a clock."""

    def now_ns(self) -> int:
        """Monotonic time in nanoseconds."""
        ...

    def realtime_offset_ns(self) -> int:
        """``CLOCK_REALTIME - now_ns()`` in nanoseconds, measured now."""
        ...

    def sleep_until(self, deadline_ns: int) -> None:
        """Return at (or as soon as possible after) ``now_ns() >= deadline_ns``."""
        ...

    def spin_until(self, deadline_ns: int) -> None:
        """As :meth:`sleep_until`, never giving up the CPU: the last microseconds before a tick."""
        ...


class MonotonicClock:
    """The host's monotonic clock, with an accurate absolute-deadline sleep.

    Parameters
    ----------
    spin_ns
        Length of the final approach to a deadline spent yielding with ``sleep(0)`` instead of
        sleeping (ns). Larger is more accurate on a loaded host and costs CPU.
    """

    def __init__(self, spin_ns: int = SPIN_NS) -> None:
        self._spin_ns = spin_ns

    def now_ns(self) -> int:
        """Return ``time.monotonic_ns()``."""
        return time.monotonic_ns()

    def realtime_offset_ns(self) -> int:
        """Measure ``time.time_ns() - time.monotonic_ns()``.

        The realtime read is bracketed by two monotonic reads and the tightest of a few
        brackets is kept, so a preemption between the reads does not bias the offset.

        Returns
        -------
        int
            Offset in nanoseconds: ``realtime = monotonic + offset``.
        """
        best_width = None
        best_offset = 0
        for _ in range(5):
            before = time.monotonic_ns()
            real = time.time_ns()
            after = time.monotonic_ns()
            width = after - before
            if best_width is None or width < best_width:
                best_width = width
                best_offset = real - (before + after) // 2
        return best_offset

    def sleep_until(self, deadline_ns: int) -> None:
        """Sleep until the absolute monotonic time ``deadline_ns``.

        A coarse ``time.sleep`` to ``spin_ns`` before the deadline, then ``sleep(0)`` (which
        releases the GIL and lets other threads run) until the deadline: a plain
        ``sleep(remaining)`` overshoots by up to tens of ms on a loaded host.

        Parameters
        ----------
        deadline_ns
            Absolute deadline on the monotonic clock (ns). A past deadline returns at once.
        """
        while True:
            remaining = deadline_ns - time.monotonic_ns()
            if remaining <= 0:
                return
            if remaining > self._spin_ns:
                time.sleep((remaining - self._spin_ns) / 1e9)
            else:
                time.sleep(0)

    def spin_until(self, deadline_ns: int) -> None:
        """Busy-wait until the absolute monotonic time ``deadline_ns``, never yielding.

        For the last ~0.2 ms before a deadline only: ``sleep(0)`` lasts about 85 µs on this kind
        of host (the kernel's 50 µs timer slack and more, docs/BENCHMARKS.md), so a yielding wait
        that close to a deadline lands a uniformly distributed 0–85 µs late.
        """
        while time.monotonic_ns() < deadline_ns:
            pass


class FakeClock:
    """A clock that only moves when told to: exact schedules in tests.

    Parameters
    ----------
    start_ns
        Initial monotonic time (ns).
    realtime_offset_ns
        What ``realtime_offset_ns()`` returns (ns); frames stamped ``offset + t`` map to ``t``.
    """

    def __init__(self, start_ns: int = 0, realtime_offset_ns: int = 0) -> None:
        self._now_ns = start_ns
        self._offset_ns = realtime_offset_ns

    def now_ns(self) -> int:
        """Return the current fake time (ns)."""
        return self._now_ns

    def realtime_offset_ns(self) -> int:
        """Return the configured realtime offset (ns)."""
        return self._offset_ns

    def step_realtime(self, delta_ns: int) -> None:
        """Step the realtime clock by ``delta_ns`` (either sign), as NTP or an operator may:
        ``realtime_offset_ns()`` changes by it, the monotonic time does not."""
        self._offset_ns += delta_ns

    def advance(self, delta_ns: int) -> None:
        """Move time forward by ``delta_ns`` (must not be negative)."""
        if delta_ns < 0:
            raise ValueError(f"a clock does not go back: delta_ns={delta_ns}")
        self._now_ns += delta_ns

    def set(self, now_ns: int) -> None:
        """Move time forward to ``now_ns`` (must not be in the past)."""
        self.advance(now_ns - self._now_ns)

    def sleep_until(self, deadline_ns: int) -> None:
        """Jump to ``deadline_ns`` if it lies in the future; never goes back."""
        self._now_ns = max(self._now_ns, deadline_ns)

    def spin_until(self, deadline_ns: int) -> None:
        """Same as :meth:`sleep_until` (a fake clock has nothing to spin on)."""
        self._now_ns = max(self._now_ns, deadline_ns)
