"""Row 9: instructions per simulated stop, counted by valgrind: the CAN-layer cost without noise.

Wall time on a shared host swings by a factor of two between repeats (rows 1–2); the number
of instructions a call executes does not: the same binary, inputs and environment give the
same count to within a few hundred instructions in two billion. Each workload of rows 1–2
(the simulated stop, the direct loop, the stop's codec calls replayed, its frames replayed
through the bus) runs in a process of its own under ``valgrind --tool=cachegrind
--cache-sim=no``, twice: with 0 and with ``calls`` counted calls after one warm-up call. The
difference over ``calls`` is one call's count: the interpreter's start, the imports, the
recording of the replayed work and the warm-up cancel out. The environment is pinned for
that: ``PYTHONHASHSEED=0`` (string hashing decides dict and set layouts) and
``OPENBLAS_NUM_THREADS=1`` (numpy's BLAS threads otherwise spin for a varying number of
instructions).

Instructions are not time: a cache miss or a mispredicted branch costs the time of many, and
the interpreter's cold caches between frames show in rows 1–2 only. So the goal stays the
wall-time ratio of rows 1–2; this row is its repeatable companion, fit for comparing two
trees or two designs (a change of a few per cent is visible here and lost in the noise there).
A machine without valgrind gets the row as unavailable.

``python -m tools.bench.instructions WORKLOAD CALLS [ROAD PERIOD_S]`` is the measured process.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from functools import partial

from dbc.codec import Codec
from tools.bench.records import InstructionBench, Unavailable
from tools.bench.sim import (
    StopCase,
    record_stop_work,
    replay_bus,
    replay_codec_work,
    run_direct_stop,
    run_sim_stop,
)

WORKLOADS = ("sim", "direct", "codec", "bus")
"""The workloads counted, as in rows 1–2."""

DEFAULT_CALLS = 5
"""Counted calls per workload (the count of one call is exact; more calls only amortise the
few hundred instructions by which two starts of the interpreter differ)."""

#: What the measured processes get on top of the environment: a repeatable count.
PINNED_ENV = {"PYTHONHASHSEED": "0", "OPENBLAS_NUM_THREADS": "1"}

_VALGRIND = ("valgrind", "--tool=cachegrind", "--cache-sim=no", "--cachegrind-out-file=/dev/null")
_TOTAL = re.compile(r"I\s+refs:\s+([\d,]+)")


def parse_total(stderr: str) -> int:
    """The ``I refs`` total of cachegrind's summary on stderr.

    Raises
    ------
    RuntimeError
        If the summary is not there (valgrind failed, or the process did).
    """
    found = _TOTAL.findall(stderr)
    if not found:
        tail = " ".join(stderr.strip().splitlines()[-3:])[-300:]
        raise RuntimeError(f"valgrind printed no instruction count: {tail or 'no output'}")
    return int(found[-1].replace(",", ""))


def count_instructions(argv: Sequence[str]) -> int:
    """Instructions the process ``argv`` executes under cachegrind, environment pinned.

    Raises
    ------
    RuntimeError
        If the process fails or valgrind prints no count.
    """
    env = {**os.environ, **PINNED_ENV}
    proc = subprocess.run([*_VALGRIND, *argv], env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tail = " ".join(proc.stderr.strip().splitlines()[-3:])[-300:]
        raise RuntimeError(f"{' '.join(argv)} under valgrind exited {proc.returncode}: {tail}")
    return parse_total(proc.stderr)


def per_call(make_argv: Callable[[int], Sequence[str]], calls: int) -> float:
    """Instructions of one call: (count with ``calls`` calls − count with none) / ``calls``.

    ``make_argv(n)`` is the command that makes the warm-up call and then ``n`` more.
    """
    if calls < 1:
        raise ValueError(f"calls must be at least 1, got {calls}")
    with ThreadPoolExecutor(max_workers=2) as pool:  # the counts do not depend on load
        base, counted = pool.map(lambda n: count_instructions(make_argv(n)), (0, calls))
    return (counted - base) / calls


def _worker_argv(workload: str, case: StopCase, calls: int) -> list[str]:
    return [sys.executable, "-m", "tools.bench.instructions", workload, str(calls),
            case.stop.road, repr(case.period_s)]  # fmt: skip


def bench_instructions(
    case: StopCase | None = None, calls: int = DEFAULT_CALLS
) -> InstructionBench | Unavailable:
    """Row 9: instructions per call of each workload of ``case`` (default: dry, 10 ms)."""
    if shutil.which("valgrind") is None:
        return Unavailable("valgrind not found (it counts the instructions)")
    case = case or StopCase.on("dry", 0.01)
    counts = {w: per_call(partial(_worker_argv, w, case), calls) for w in WORKLOADS}
    direct = counts["direct"]
    return InstructionBench(
        case=case.name,
        tool=f"{_valgrind_version()} cachegrind, no cache simulation",
        calls=calls,
        sim=counts["sim"],
        direct=direct,
        codec=counts["codec"],
        bus=counts["bus"],
        sim_vs_direct=counts["sim"] / direct,
        codec_vs_direct=counts["codec"] / direct,
        bus_vs_direct=counts["bus"] / direct,
        nodes_vs_direct=(counts["sim"] - counts["codec"] - counts["bus"] - direct) / direct,
    )


def _valgrind_version() -> str:
    proc = subprocess.run(["valgrind", "--version"], capture_output=True, text=True, check=False)
    return proc.stdout.strip() or "valgrind"


def workload(name: str, case: StopCase) -> Callable[[], object]:
    """The call of workload ``name`` (:data:`WORKLOADS`) on ``case``; what a replay replays is
    recorded here, once, before any call."""
    if name == "sim":
        return partial(run_sim_stop, case)
    if name == "direct":
        return partial(run_direct_stop, case)
    if name in ("codec", "bus"):
        work = record_stop_work(case)
        if name == "codec":
            return partial(replay_codec_work, work, Codec())
        return partial(replay_bus, work)
    raise ValueError(f"unknown workload {name!r}; known: {', '.join(WORKLOADS)}")


def main(argv: Sequence[str] | None = None) -> int:
    """The measured process: one warm-up call of the workload, then ``CALLS`` more."""
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) not in (2, 4):
        print(f"usage: python -m tools.bench.instructions {{{','.join(WORKLOADS)}}} CALLS "
              "[ROAD PERIOD_S]", file=sys.stderr)  # fmt: skip
        return 2
    road, period_s = (args[2], float(args[3])) if len(args) == 4 else ("dry", 0.01)
    call = workload(args[0], StopCase.on(road, period_s))
    for _ in range(1 + int(args[1])):
        call()
    return 0


if __name__ == "__main__":
    sys.exit(main())
