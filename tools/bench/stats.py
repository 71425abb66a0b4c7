"""Summaries for the benchmarks: medians and spreads over repeats, percentiles, ratios.

A benchmark row is never one number: this machine is shared and noisy (docs/BENCHMARKS.md), so
every row is a median with its spread over repeats, and every ratio is taken between a
measurement and its baseline from the same run.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence

from tools.bench.records import Spread


def percentile(values: Sequence[float], q: float) -> float:
    """Percentile ``q`` (0..100) by linear interpolation between order statistics.

    Parameters
    ----------
    values
        Samples (any order, at least one).
    q
        Percent, e.g. 99.9.
    """
    if not values:
        raise ValueError("percentile of no samples")
    data = sorted(values)
    pos = (len(data) - 1) * q / 100.0
    low = int(pos)
    high = min(low + 1, len(data) - 1)
    return data[low] + (data[high] - data[low]) * (pos - low)


def summary(values: Sequence[float]) -> Spread:
    """Median and spread of repeated measurements (``p25``-``p75``: the interquartile range)."""
    return Spread(
        median=statistics.median(values),
        min=min(values),
        max=max(values),
        p25=percentile(values, 25),
        p75=percentile(values, 75),
        n=len(values),
    )


def ratio_summary(numerators: Sequence[float], denominators: Sequence[float]) -> Spread:
    """Summary of per-repeat ratios (each numerator over the baseline of the same repeat)."""
    return summary([a / b for a, b in zip(numerators, denominators, strict=True)])


def time_call(func: Callable[[], object]) -> float:
    """Wall time of one call in seconds (``perf_counter``)."""
    start = time.perf_counter()
    func()
    return time.perf_counter() - start


def interleaved(
    cases: dict[str, Callable[[], object]], repeats: int, warmup: int = 1
) -> dict[str, list[float]]:
    """Time every case ``repeats`` times, alternating cases, so host noise hits them alike.

    Parameters
    ----------
    cases
        Name -> a call to time.
    repeats
        Timed calls per case.
    warmup
        Untimed calls per case first (imports, caches).

    Returns
    -------
    dict
        Name -> the wall times in seconds, in repeat order (index k of every case is one
        repeat: ratios pair them).
    """
    for _ in range(warmup):
        for func in cases.values():
            func()
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(repeats):
        for name, func in cases.items():
            times[name].append(time_call(func))
    return times
