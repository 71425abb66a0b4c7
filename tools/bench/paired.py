"""Paired wall-time comparison of two checkouts on one benchmarked stop.

``python -m tools.bench.paired BEFORE AFTER`` times the same stop in the two checkouts, each
in its own process with its own interpreter (``CHECKOUT/.venv/bin/python``), alternated round
by round (A B, B A, A B, ...) so that both see the same load on a shared machine. A process
times ``--stops`` calls after ``--warm-up`` untimed ones and reports their median; a round's
ratio is B's median over A's. Printed: each variant's median over the rounds, and the median
[min-max] of the per-round ratios (the figure docs/BENCHMARKS.md quotes).

A checkout is given as ``PATH`` or ``PATH@MODULE``, ``MODULE`` being where its
``StopCase``, ``run_sim_stop`` and ``run_direct_stop`` live (default ``tools.bench.sim``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tools.common.cli_args import positive_int

DEFAULT_MODULE = "tools.bench.sim"
STOPS = ("sim", "direct")

# Run in the checkout's own interpreter: only what every version of the bench module has.
_WORKER = """
import importlib, json, statistics, sys, time
module, road, period_s, what, warm_up, stops = sys.argv[1:7]
bench = importlib.import_module(module)
on = getattr(bench.StopCase, 'on', None)  # the unified case type; older trees: (road, T)
case = on(road, float(period_s)) if on else bench.StopCase(road, float(period_s))
call = {"sim": bench.run_sim_stop, "direct": bench.run_direct_stop}[what]
for _ in range(int(warm_up)):
    call(case)
walls = []
for _ in range(int(stops)):
    start = time.perf_counter()
    call(case)
    walls.append(time.perf_counter() - start)
print(json.dumps({"median_s": statistics.median(walls), "simulated_s": call(case)}))
"""


@dataclass(frozen=True)
class Variant:
    """A checkout to time: its directory and the module of its stop functions."""

    path: Path
    module: str

    @classmethod
    def parse(cls, text: str) -> Variant:
        """``PATH`` or ``PATH@MODULE``."""
        path, _, module = text.partition("@")
        return cls(Path(path).resolve(), module or DEFAULT_MODULE)

    @property
    def python(self) -> Path:
        """The checkout's own interpreter."""
        return self.path / ".venv" / "bin" / "python"


@dataclass(frozen=True)
class Paired:
    """Per round: each variant's median wall seconds, and B's over A's."""

    a_s: list[float]
    b_s: list[float]
    ratios: list[float]


def time_in_process(
    variant: Variant, road: str, period_s: float, what: str, warm_up: int, stops: int
) -> tuple[float, float]:
    """One process of ``variant``: the median wall seconds of ``stops`` stops, and the stop's
    simulated seconds (the same in both variants, or they do not run the same stop)."""
    argv = [str(variant.python), "-c", _WORKER, variant.module, road, repr(period_s), what]
    done = subprocess.run(
        [*argv, str(warm_up), str(stops)],
        cwd=variant.path,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"{variant.path}: {done.stderr.strip().splitlines()[-1:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return float(result["median_s"]), float(result["simulated_s"])


def paired(
    a: Variant, b: Variant, *, road: str, period_s: float, what: str, rounds: int, stops: int,
    warm_up: int,
) -> Paired:  # fmt: skip
    """Alternate the two variants ``rounds`` times; the per-round medians and ratios (B / A)."""
    medians: dict[str, list[float]] = {"a": [], "b": []}
    simulated: dict[str, float] = {}
    for index in range(rounds):
        order = (("a", a), ("b", b)) if index % 2 == 0 else (("b", b), ("a", a))
        for label, variant in order:
            median_s, simulated[label] = time_in_process(
                variant, road, period_s, what, warm_up, stops
            )
            medians[label].append(median_s)
    if simulated["a"] != simulated["b"]:
        raise RuntimeError(f"the two variants stop at {simulated['a']} s and {simulated['b']} s")
    ratios = [mb / ma for ma, mb in zip(medians["a"], medians["b"], strict=True)]
    return Paired(medians["a"], medians["b"], ratios)


def _spread(values: Sequence[float], digits: int) -> str:
    low, mid, high = min(values), statistics.median(values), max(values)
    return f"{mid:.{digits}f} [{low:.{digits}f}-{high:.{digits}f}]"


def build_parser() -> argparse.ArgumentParser:
    """The command line (pure)."""
    p = argparse.ArgumentParser(prog="python -m tools.bench.paired", description=__doc__)
    p.add_argument("a", help="checkout A (the baseline): PATH or PATH@MODULE")
    p.add_argument("b", help="checkout B: PATH or PATH@MODULE")
    p.add_argument("--what", choices=STOPS, default="sim", help="the stop to time (sim)")
    p.add_argument("--road", choices=("dry", "icy"), default="dry", help="road (dry)")
    p.add_argument("--period-ms", type=int, choices=(1, 10), default=10, help="control period (10)")
    p.add_argument("--rounds", type=positive_int, default=10, help="rounds of A and B (10)")
    p.add_argument("--stops", type=positive_int, default=20, help="timed stops per process (20)")
    p.add_argument("--warm-up", type=positive_int, default=3, help="untimed stops first (3)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; prints the summary, returns the exit status."""
    args = build_parser().parse_args(argv)
    a, b = Variant.parse(args.a), Variant.parse(args.b)
    for variant in (a, b):
        if not variant.python.exists():
            print(f"error: no interpreter at {variant.python}", file=sys.stderr)
            return 1
    try:
        result = paired(
            a, b, road=args.road, period_s=args.period_ms / 1e3, what=args.what,
            rounds=args.rounds, stops=args.stops, warm_up=args.warm_up,
        )  # fmt: skip
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    a_ms = [s * 1e3 for s in result.a_s]
    b_ms = [s * 1e3 for s in result.b_s]
    print(f"{args.what} {args.road}-{args.period_ms}ms, {args.rounds} rounds x {args.stops} stops")
    print(f"A {a.path}: {_spread(a_ms, 1)} ms")
    print(f"B {b.path}: {_spread(b_ms, 1)} ms")
    print(f"B / A wall time, per round: {_spread(result.ratios, 3)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
