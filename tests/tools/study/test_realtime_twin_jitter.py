"""The twin's empirical release jitter is the measured lateness, not a uniform of its p99 − p50.

Synthetic pooled measurements (no bus, no processes): the quantile tables of
:func:`tools.study.realtime_twin.excess_quantiles_ns` against brute force over every pair, the
table that :func:`tools.study.realtime_twin.pool_timing` and
:func:`tools.study.realtime_twin.measured_profile` put in the twin's profile, and the twin's
draws against the measured sample.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from tools.study import realtime_twin, report_realtime
from tools.study.realtime_timing import WindowTiming, percentiles
from tools.study.realtime_twin import TWIN_QUANTILE_STEPS, excess_quantiles_ns
from tools.study.records import MeasuredTiming, PeriodJitter
from vbus.impair import Impairment, message_rng
from vbus.presets import profile_from_dict

US, MS = 1_000, 1_000_000
T = 10 * MS


def _inverted_cdf(values: list[int] | np.ndarray, steps: int) -> list[int]:
    """Quantile k / steps of a sample: its ceil(k n / steps)-th smallest value (k = 0: min)."""
    xs = np.sort(np.asarray(values, dtype=np.int64))
    n = xs.size
    return [int(xs[max(0, -(-k * n // steps) - 1)]) for k in range(steps + 1)]


def _host_lateness(n: int, seed: int) -> list[int]:
    """0 for ~60 % of frames, tens of µs for most others, a few ms-long stalls."""
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        u = rng.random()
        out.append(0 if u < 0.6 else rng.randint(1, 80 * US) if u < 0.97 else
                   rng.randint(1 * MS, 7 * MS))  # fmt: skip
    return out


def test_one_component_is_its_own_quantiles_above_its_median() -> None:
    lateness = _host_lateness(1001, seed=1)
    assert np.median(lateness) == 0
    table = excess_quantiles_ns(lateness, (), steps=50)
    assert table == _inverted_cdf(lateness, 50)
    # A constant second part (a fixed one-way delay) is all median: it changes nothing.
    assert excess_quantiles_ns(lateness, [150 * US] * 700, steps=50) == table
    shifted = [x + 3 * MS for x in lateness]  # the median moves to the latency, not to J
    assert excess_quantiles_ns(shifted, (), steps=50) == table


def test_two_components_are_the_convolution_of_their_samples() -> None:
    rng = random.Random(7)
    a = [rng.randint(0, 5 * MS) for _ in range(37)]
    b = [rng.randint(-200 * US, 900 * US) for _ in range(23)]
    ma, mb = sorted(a)[18], max(0, sorted(b)[11])  # odd sizes: the median is a sample value
    pairs = np.add.outer(np.asarray(a) - ma, np.asarray(b) - mb).ravel()
    for steps in (1, 7, 50):
        expect = [max(0, q) for q in _inverted_cdf(pairs, steps)]
        assert excess_quantiles_ns(a, b, steps=steps) == expect
    assert excess_quantiles_ns(a, b, steps=50)[0] == 0  # sums below the medians clip to 0


def test_empty_samples() -> None:
    assert excess_quantiles_ns((), ()) == []
    assert excess_quantiles_ns((), [5, 5, 9], steps=2) == [0, 0, 4]
    with pytest.raises(ValueError, match="steps"):
        excess_quantiles_ns([1], steps=0)


def _window(lateness: list[int], delay: list[int], ecu: list[int], cmd: list[int]) -> WindowTiming:
    """A stop's timing from its samples: every WHEEL_SPEED sent on its period, those without a
    delay lost, every command received."""
    sent = PeriodJitter(T / 1e9, percentiles([0] * (len(lateness) - 1)), 0, len(lateness) - 1)
    timing = MeasuredTiming(
        period_ns=T, ws_sent=sent, ws_received=sent, ws_lateness=percentiles(lateness),
        ws_skipped=0, ws_delay=percentiles(delay), ecu_latency=percentiles(ecu),
        cmd_delay=percentiles(cmd), loop_latency=percentiles([]), late_commands=0,
        ws_sent_n=len(lateness), ws_lost=len(lateness) - len(delay), cmd_sent_n=len(cmd),
        cmd_lost=0, unanswered_samples=0,
    )  # fmt: skip
    samples = {"ws_lateness": lateness, "ws_delay": delay, "ecu_latency": ecu, "cmd_delay": cmd,
               "loop": []}  # fmt: skip
    return WindowTiming(timing, samples)


def test_the_twin_profile_takes_its_jitter_from_the_measured_lateness() -> None:
    stops = [_host_lateness(600, seed=2), _host_lateness(650, seed=3)]
    delay = 140 * US
    windows = [_window(late, [delay] * len(late), [200 * US] * len(late), [60 * US] * len(late))
               for late in stops]  # fmt: skip
    pooled = realtime_twin.pool_timing(windows, T)
    lateness = stops[0] + stops[1]  # pooled over the stops
    data = realtime_twin.measured_profile(pooled, "sim-measured-x", seed=1)
    ws = data["messages"]["WHEEL_SPEED"]
    assert ws["latency_ns"] == 0 + delay  # p50 lateness (0) + p50 delay
    assert ws["jitter"] == {
        "kind": "empirical",
        "quantiles_ns": _inverted_cdf(lateness, TWIN_QUANTILE_STEPS),
    }
    # Constant ECU latency and command delay: all median, no command jitter.
    assert "jitter" not in data["messages"]["BRAKE_PRESSURE_CMD"]
    assert data["ecu"]["processing_ns"] == 200 * US
    # Not the old uniform: its mean would be (p99 − p50) / 2, the table's is the sample's.
    profile = profile_from_dict(data, name="sim-measured-x")
    jitter = profile.message("WHEEL_SPEED").jitter
    assert jitter.kind == "empirical" and jitter.bound_ns == max(lateness)
    n = 20_000
    imp = Impairment(profile.message("WHEEL_SPEED"), message_rng(1, "WHEEL_SPEED"))
    draws = sorted(imp.delay_ns() - delay for _ in range(n))
    # KS distance of the draws to the measured sample: the table's piecewise-linear CDF is
    # within 1/N of the sample's (both pass through k/N between neighbouring quantiles), the
    # draws within 3/sqrt(n) of the table's.
    sample = np.sort(np.asarray(lateness))
    points = np.unique(np.concatenate([sample, sample - 1, draws, np.asarray(draws) - 1]))
    f_draws = np.searchsorted(draws, points, side="right") / n
    f_sample = np.searchsorted(sample, points, side="right") / sample.size
    ks = float(np.max(np.abs(f_draws - f_sample)))
    assert ks < 1 / TWIN_QUANTILE_STEPS + 3 / math.sqrt(n)
    assert sum(d == 0 for d in draws) / n == pytest.approx(
        float(np.mean(sample == 0)), abs=1 / TWIN_QUANTILE_STEPS + 3 / math.sqrt(n)
    )
    p50, p99 = np.percentile(lateness, [50, 99])
    uniform_mean = (p99 - p50) / 2
    assert float(np.mean(draws)) == pytest.approx(float(np.mean(lateness)), rel=0.1)
    assert float(np.mean(draws)) < uniform_mean / 2


def test_the_command_jitter_is_the_ecu_latency_and_delay_above_their_medians() -> None:
    rng = random.Random(5)
    n = 400
    ecu = [150 * US + (rng.randint(0, 3 * MS) if rng.random() < 0.05 else rng.randint(0, 40 * US))
           for _ in range(n)]  # fmt: skip
    cmd = [rng.randint(50 * US, 90 * US) for _ in range(n)]
    pooled = realtime_twin.pool_timing([_window([0] * n, [10 * US] * n, ecu, cmd)], T)
    data = realtime_twin.measured_profile(pooled, "x", seed=1)
    table = data["messages"]["BRAKE_PRESSURE_CMD"]["jitter"]["quantiles_ns"]
    assert (
        table
        == excess_quantiles_ns(ecu, cmd)
        == pooled["twin_jitter_quantiles_ns"]["BRAKE_PRESSURE_CMD"]
    )
    assert data["messages"]["BRAKE_PRESSURE_CMD"]["latency_ns"] == round(
        float(np.percentile(cmd, 50))
    )
    # WHEEL_SPEED: no lateness and a constant delay, nothing to jitter.
    assert "jitter" not in data["messages"]["WHEEL_SPEED"]


def test_the_report_says_the_jitter_is_empirical_with_its_quantiles() -> None:
    table = [0] * 26 + [10 * US] * 19 + [100 * US] * 5 + [6 * MS]
    text = report_realtime.jitter_text({"kind": "empirical", "quantiles_ns": table})
    assert text == "empirical J (p50 0.000, p90 0.100, p99 3.050, max 6.000 ms; 50 steps)"
    assert report_realtime.jitter_text({"kind": "uniform", "bound_ns": 2 * MS}) == (
        "U[0, 2.000 ms]"
    )
    assert report_realtime.jitter_text(None) == "no jitter"
    section = report_realtime.section([], None)
    assert "empirical law of the measured per-frame excess" in section
    assert "uniform release jitter of width" not in section
