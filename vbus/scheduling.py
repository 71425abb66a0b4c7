"""Process scheduling for a wall-clock node: CPU affinity and real-time priority.

What a test engineer does with ``taskset -c 1`` and ``chrt -f 50`` before a timing-sensitive
run, as flags of ``brake-ecu`` and ``brake-plant`` (``--cpu``, ``--rt-priority``):

- ``--cpu LIST`` pins the process to CPUs (``1``, ``0,2-3``): the kernel then never moves it,
  and a peer (the plant, a monitor) that wakes up is not placed on the core where the ECU is
  busy answering a frame (docs/BENCHMARKS.md, row 4 and the measurements).
- ``--rt-priority N`` runs the process under ``SCHED_FIFO`` at priority N (1-99): it takes the
  CPU from every normal process the instant its frame or deadline comes. It needs root,
  ``CAP_SYS_NICE`` or an ``RLIMIT_RTPRIO`` of at least N. The kernel's real-time throttling
  (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) still leaves the other processes
  a share. Under it the runner drops its default poll window (:mod:`vbus.wall`: polling would
  hold normal processes off the CPU), but its final approach to a deadline still busy-waits
  for up to :data:`vbus.wall.BUSY_NS`; give a real-time node a CPU of its own (``--cpu``) on a
  small host.

Both are Linux calls (``os.sched_setaffinity``, ``os.sched_setscheduler``). A request that
cannot be granted is a :class:`SchedulingError` with one line saying why, never a silent
run at the default scheduling.
"""

from __future__ import annotations

import argparse
import errno
import os
from dataclasses import dataclass

from .errors import VbusError

__all__ = [
    "MAX_CPUS",
    "RT_PRIORITY_MAX",
    "RT_PRIORITY_MIN",
    "ProcessScheduling",
    "SchedulingError",
    "apply_scheduling",
    "cpu_list",
    "format_cpus",
    "rt_priority",
]

#: CPU numbers are below this (the kernel's largest NR_CPUS); which exist is checked on applying.
MAX_CPUS = 8192
#: SCHED_FIFO's priority range on Linux.
RT_PRIORITY_MIN, RT_PRIORITY_MAX = 1, 99


class SchedulingError(VbusError):
    """The requested CPU affinity or real-time priority cannot be applied."""


def cpu_list(text: str) -> frozenset[int]:
    """argparse type: a CPU list as ``taskset -c`` takes it (``1``, ``0,2-3``).

    Raises ``argparse.ArgumentTypeError`` (a one-line usage error) for anything else.
    """
    cpus: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        low, sep, high = part.partition("-")
        try:
            first = int(low)
            last = int(high) if sep else first
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected CPU numbers such as 1 or 0,2-3, got {text!r}"
            ) from None
        if first < 0 or last < first:
            raise argparse.ArgumentTypeError(f"bad CPU range {part!r} in {text!r}")
        if last >= MAX_CPUS:
            # Checked before the set is built: `0-1000000000` is a typo, not a billion CPUs.
            raise argparse.ArgumentTypeError(f"CPU {last} is beyond any CPU number (< {MAX_CPUS})")
        cpus.update(range(first, last + 1))
    return frozenset(cpus)


def rt_priority(text: str) -> int:
    """argparse type: a SCHED_FIFO priority, an integer in 1-99."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer 1-99, got {text!r}") from None
    if not RT_PRIORITY_MIN <= value <= RT_PRIORITY_MAX:
        raise argparse.ArgumentTypeError(
            f"must be {RT_PRIORITY_MIN}-{RT_PRIORITY_MAX} (SCHED_FIFO), got {value}"
        )
    return value


def format_cpus(cpus: frozenset[int] | set[int]) -> str:
    """``{0, 2, 3}`` -> ``"0,2-3"`` (the form :func:`cpu_list` reads)."""
    parts: list[str] = []
    ordered = sorted(cpus)
    start = prev = None
    for cpu in [*ordered, None]:
        if cpu is not None and prev is not None and cpu == prev + 1:
            prev = cpu
            continue
        if start is not None and prev is not None:
            parts.append(str(start) if start == prev else f"{start}-{prev}")
        start = prev = cpu
    return ",".join(parts)


@dataclass(frozen=True)
class ProcessScheduling:
    """What was applied to the process (for its summary line)."""

    cpus: frozenset[int] | None = None
    rt_priority: int | None = None

    def describe(self) -> str:
        """``"CPUs 1, SCHED_FIFO 50"``, or ``"default scheduling"``."""
        parts = []
        if self.cpus is not None:
            parts.append(f"CPUs {format_cpus(self.cpus)}")
        if self.rt_priority is not None:
            parts.append(f"SCHED_FIFO {self.rt_priority}")
        return ", ".join(parts) or "default scheduling"


def apply_scheduling(
    cpus: frozenset[int] | None = None, priority: int | None = None
) -> ProcessScheduling:
    """Pin this process to ``cpus`` and/or run it under SCHED_FIFO at ``priority``.

    Nothing is changed for None. The affinity is applied first: a priority that is then refused
    leaves the process pinned but raises, so the caller stops before the run.

    Raises
    ------
    SchedulingError
        Not Linux, a CPU this process may not use, or no permission for SCHED_FIFO.
    """
    if cpus is not None:
        if not hasattr(os, "sched_setaffinity"):
            raise SchedulingError("--cpu needs Linux (os.sched_setaffinity)")
        allowed = os.sched_getaffinity(0)
        if not cpus:
            raise SchedulingError("--cpu: the CPU list is empty")
        outside = cpus - allowed
        if outside:
            raise SchedulingError(
                f"--cpu {format_cpus(cpus)}: CPU {format_cpus(outside)} not available to this "
                f"process (allowed: {format_cpus(allowed)})"
            )
        try:
            os.sched_setaffinity(0, cpus)
        except OSError as exc:
            raise SchedulingError(f"--cpu {format_cpus(cpus)}: {exc.strerror}") from exc
    if priority is not None:
        if not RT_PRIORITY_MIN <= priority <= RT_PRIORITY_MAX:
            raise SchedulingError(
                f"--rt-priority must be {RT_PRIORITY_MIN}-{RT_PRIORITY_MAX}, got {priority}"
            )
        if not hasattr(os, "sched_setscheduler"):
            raise SchedulingError("--rt-priority needs Linux (os.sched_setscheduler)")
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except OSError as exc:
            if exc.errno == errno.EPERM:
                raise SchedulingError(
                    f"--rt-priority {priority}: not permitted (SCHED_FIFO needs root, "
                    f"CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {priority}; inside a "
                    "container also a real-time CPU budget)"
                ) from exc
            raise SchedulingError(f"--rt-priority {priority}: {exc.strerror}") from exc
    return ProcessScheduling(cpus, priority)
