"""Tier 2: seeded perturbations; properties over the envelope with hypothesis (short runs).

Envelope (:class:`tools.campaign.cases.Envelope`): period <= 20 ms, latency <= 5 ms,
jitter <= 2 ms, loss <= 5 %; FBL+PID on a dry road (short stops keep each example well under a
second).
"""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tools.campaign.cases import Case, Perturbation, grid, sample
from tools.campaign.criteria import Criteria
from tools.campaign.runner import run_case
from tools.common.stop import Stop

CRIT = Criteria()
SETTINGS = settings(
    max_examples=8, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
ms = st.floats(min_value=0.0, max_value=1.0)


@SETTINGS
@given(
    period=st.integers(min_value=1, max_value=20),
    latency=st.floats(min_value=0.0, max_value=5.0),
    jitter=st.floats(min_value=0.0, max_value=2.0),
    loss=st.floats(min_value=0.0, max_value=0.05),
    seed=st.integers(min_value=0, max_value=2**31),
)
def test_no_lock_and_distance_within_factor_over_the_envelope(
    period: int, latency: float, jitter: float, loss: float, seed: int
) -> None:
    p = Perturbation(period_ms=period, latency_ms=latency, jitter_ms=jitter, loss=loss)
    row = run_case(Case("prop", Stop(road="dry", speed_kmh=80.0), p, seed), CRIT)
    m = row["metrics"]
    assert row["verdicts"]["no_lock"] == "pass", m
    assert row["verdicts"]["distance"] == "pass", m


@SETTINGS
@given(
    kind=st.sampled_from(["frozen-counter", "crc", "sensor-stop"]),
    period=st.sampled_from([5, 10, 20]),
    at_s=st.floats(min_value=0.3, max_value=1.0),
    seed=st.integers(min_value=0, max_value=2**31),
)
def test_fault_is_entered_handed_back_and_recovered(
    kind: str, period: int, at_s: float, seed: int
) -> None:
    p = Perturbation(period_ms=period, fault=kind, fault_at_s=at_s, fault_s=0.2)  # type: ignore[arg-type]
    row = run_case(Case("fault", Stop(road="dry", speed_kmh=80.0), p, seed), CRIT)
    v = row["verdicts"]
    for name in ("fault_entry", "handback", "recovery"):
        assert v[name] == "pass", (name, row["metrics"])
    assert v["rejections_counted"] in ("pass", "n/a")


def test_same_seed_same_row_different_seed_different_draws() -> None:
    case = sample([Stop(road="dry", speed_kmh=50.0)], 1, seed=7)[0]
    assert run_case(case, CRIT) == run_case(case, CRIT)
    assert sample([Stop(road="dry", speed_kmh=50.0)], 3, seed=7) == sample(
        [Stop(road="dry", speed_kmh=50.0)], 3, seed=7
    )
    assert sample([Stop(road="dry", speed_kmh=50.0)], 3, seed=7) != sample(
        [Stop(road="dry", speed_kmh=50.0)], 3, seed=8
    )


def test_grid_has_every_cell_and_each_fault() -> None:
    cases = grid([Stop()], [5, 10], [0, 1, 2], faults=["crc", "sensor-stop"])
    assert len(cases) == 2 * 3 + 2
    assert len({c.key for c in cases}) == len(cases)
    assert len({c.seed for c in cases}) == len(cases)
