"""The empirical release-jitter kind: validation, inverse-CDF sampling, the FIFO clamp, files.

J's law for a table q_0 <= ... <= q_N is the equal-weight mixture of N pieces, piece i uniform
on [q_i, q_{i+1}] (a point mass where q_i = q_{i+1}); the sampler rounds each draw to the ns.
"""

import itertools
import json
import math
from pathlib import Path

import pytest

from tests.vbus.simnodes import Periodic, Sink, seq_of
from vbus.errors import ProfileError
from vbus.frame_time import frame_duration_ns
from vbus.impair import Impairment, message_rng
from vbus.presets import load_profile, profile_from_dict
from vbus.sim import Simulation
from vbus.timing import Jitter, MessageProfile, TimingProfile

MS = 1_000_000
US = 1_000

# A host-like lateness: 0 for over half the frames, a body of tens of µs, a stall tail to 6 ms.
TABLE = (0, 0, 0, 0, 0, 0, 20 * US, 40 * US, 90 * US, 800 * US, 6 * MS)


def _cdf(table: tuple[int, ...], y: float) -> float:
    """P(Q(U) <= y) of the piecewise-linear quantile function through ``table`` (continuous)."""
    n = len(table) - 1
    total = 0.0
    for lo, hi in itertools.pairwise(table):
        if hi == lo:
            total += 1.0 if y >= lo else 0.0
        else:
            total += min(max((y - lo) / (hi - lo), 0.0), 1.0)
    return total / n


def _ks_distance(draws: list[int], table: tuple[int, ...]) -> float:
    """sup_x |F_n(x) − F(x)| for integer draws against the rounded law, F(x) = cdf(x + 1/2).

    Both are step functions on the integers, so the sup is at a draw s (F_n jumps there) or
    just before one (s − 1), or at a table value.
    """
    xs = sorted(draws)
    n = len(xs)
    points = sorted({*xs, *(s - 1 for s in xs), *table})
    dist, k = 0.0, 0
    for x in points:
        while k < n and xs[k] <= x:
            k += 1
        dist = max(dist, abs(k / n - _cdf(table, x + 0.5)))
    return dist


def _draws(jitter: Jitter, n: int, seed: int = 11, latency: int = 0) -> list[int]:
    imp = Impairment(MessageProfile(latency_ns=latency, jitter=jitter), message_rng(seed, "X"))
    return [imp.delay_ns() - latency for _ in range(n)]


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"quantiles_ns": ()}, "at least 2 quantiles"),
        ({"quantiles_ns": (5,)}, "at least 2 quantiles"),
        ({"quantiles_ns": (0, 3, 2)}, r"non-decreasing, but \[2\] = 2 < \[1\] = 3"),
        ({"quantiles_ns": (0, -1)}, r"quantiles_ns\[1\] must be a non-negative integer"),
        ({"quantiles_ns": (0, 1.5)}, r"quantiles_ns\[1\] must be a non-negative integer"),
        ({"quantiles_ns": (0, math.inf)}, r"quantiles_ns\[1\]"),
        ({"quantiles_ns": (0, math.nan)}, r"quantiles_ns\[1\]"),
        ({"quantiles_ns": (0, True)}, r"quantiles_ns\[1\]"),
        ({"quantiles_ns": "0,5"}, "must be a sequence"),
        ({"quantiles_ns": (0, 5), "bound_ns": 4}, "largest quantile 5, got 4"),
        ({"quantiles_ns": (0, 5), "sigma_ns": 1}, "sigma_ns is for kind normal"),
    ],
)
def test_bad_tables_are_one_line_profile_errors(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ProfileError, match=match) as err:
        Jitter("empirical", **kwargs)  # type: ignore[arg-type]
    assert "\n" not in str(err.value)


def test_a_table_belongs_to_the_empirical_kind_only() -> None:
    for kind in ("none", "uniform"):
        with pytest.raises(ProfileError, match="quantiles are for kind empirical"):
            Jitter(kind, 5, quantiles_ns=(0, 5))  # type: ignore[arg-type]
    with pytest.raises(ProfileError, match="none, uniform, normal or empirical"):
        Jitter("table")  # type: ignore[arg-type]


def test_the_bound_is_the_tables_largest_value() -> None:
    j = Jitter("empirical", quantiles_ns=[0, 0, 7, 9])  # type: ignore[arg-type]
    assert j.bound_ns == 9 and j.quantiles_ns == (0, 0, 7, 9) and j.active
    assert j == Jitter("empirical", bound_ns=9, quantiles_ns=(0, 0, 7, 9))
    hash(j)  # a list is stored as a tuple: profiles stay hashable
    assert not Jitter("empirical", quantiles_ns=(0, 0)).active  # J = 0 always: as kind none


# ----------------------------------------------------------------------------- sampling
def test_a_constant_table_is_exactly_that_delay() -> None:
    draws = _draws(Jitter("empirical", quantiles_ns=(700 * US,) * 4), 2000, latency=50 * US)
    assert set(draws) == {700 * US}


def test_draws_follow_the_table_within_the_ks_bound() -> None:
    n = 20_000
    draws = _draws(Jitter("empirical", quantiles_ns=TABLE), n)
    assert min(draws) >= 0 and max(draws) <= TABLE[-1]
    tol = 3 / math.sqrt(n)  # Kolmogorov: P(sqrt(n) D > 3) < 1e-7 for a continuous law
    assert _ks_distance(draws, TABLE) < tol
    # Half the frames get no delay at all: the atom at 0 of mass 5/10.
    assert sum(d == 0 for d in draws) / n == pytest.approx(0.5, abs=tol)
    # The same draws are far from laws that differ: the test can fail.
    assert _ks_distance(draws, (0, TABLE[-1])) > 10 * tol  # the uniform of the same bound
    shifted = (*TABLE[:5], 20 * US, 20 * US, *TABLE[7:])  # one tenth of the mass moved 20 µs
    assert _ks_distance(draws, shifted) > tol


def test_one_seed_one_sequence_and_one_draw_per_frame() -> None:
    jitter = Jitter("empirical", quantiles_ns=TABLE)
    assert _draws(jitter, 500, seed=3) == _draws(jitter, 500, seed=3)
    assert _draws(jitter, 500, seed=3) != _draws(jitter, 500, seed=4)
    # One rng.random() per frame: the draw is the table's inverse CDF at that u.
    rng = message_rng(3, "X")
    assert _draws(jitter, 500, seed=3) == [jitter.quantile_ns(rng.random()) for _ in range(500)]


# ----------------------------------------------------------------------------- the quantile
def test_a_two_point_table_is_a_linear_map_of_u() -> None:
    j = Jitter("empirical", quantiles_ns=(1_000, 9_000))
    for k in range(101):
        u = k / 100
        assert j.quantile_ns(u) == 1_000 + round(8_000 * u)
    assert j.quantile_ns(0.0) == 1_000 and j.quantile_ns(1.0) == 9_000 == j.bound_ns
    assert j.quantile_ns(0.25) == 3_000 and j.quantile_ns(0.5) == 5_000
    assert j.quantile_ns(0.3 / 8_000) == 1_000 and j.quantile_ns(0.7 / 8_000) == 1_001  # the ns


def test_a_constant_table_has_one_quantile() -> None:
    j = Jitter("empirical", quantiles_ns=(700 * US,) * 5)
    assert {j.quantile_ns(k / 64) for k in range(65)} == {700 * US}


def test_the_quantile_is_piecewise_linear_through_the_table() -> None:
    j = Jitter("empirical", quantiles_ns=(0, 10, 10, 40))  # N = 3: points at 0, 1/3, 2/3, 1
    assert [j.quantile_ns(u) for u in (0.0, 1 / 6, 1 / 3, 0.5, 2 / 3, 5 / 6, 1.0)] == [
        0, 5, 10, 10, 10, 25, 40,
    ]  # fmt: skip
    # The atom: every u of the flat step [1/3, 2/3] gives 10; the table's values are the
    # quantiles at i / N.
    assert {j.quantile_ns(1 / 3 + k / 300) for k in range(101)} == {10}
    table = Jitter("empirical", quantiles_ns=TABLE)
    assert [table.quantile_ns(i / 10) for i in range(11)] == list(TABLE)
    us = [k / 1000 for k in range(1001)]
    values = [table.quantile_ns(u) for u in us]
    assert values == sorted(values) and values[0] == 0 and values[-1] == TABLE[-1]


def test_the_quantile_wants_a_probability_and_a_table() -> None:
    j = Jitter("empirical", quantiles_ns=(0, 5))
    for u in (-0.01, 1.01, math.nan):
        with pytest.raises(ValueError, match=r"u must be a probability in \[0, 1\]"):
            j.quantile_ns(u)
    with pytest.raises(ValueError, match="kind empirical, not 'uniform'"):
        Jitter("uniform", 5).quantile_ns(0.5)


# ----------------------------------------------------------------------------- on the bus
def test_the_fifo_clamp_holds_under_a_table_wider_than_the_period() -> None:
    # Period 1 ms, J up to 6 ms: unclamped, frames of the id would overtake each other.
    latency, period, seed = 100 * US, MS, 9
    msg = MessageProfile(latency_ns=latency, jitter=Jitter("empirical", quantiles_ns=TABLE))
    sender, sink = Periodic(0x100, period), Sink()
    sim = Simulation(TimingProfile(messages={"0x100": msg}), seed=seed)
    sim.add_node("tx", sender)
    sim.add_node("rx", sink)
    result = sim.run(until_ns=2_000 * MS)
    seqs = [seq_of(f) for _, f in sink.received]
    assert seqs == list(range(len(seqs))) and len(seqs) >= 1990
    # The same stream (no loss, no duplicates: delay_ns is its only draw) unclamped...
    imp = Impairment(msg, message_rng(seed, "0x100"))
    raw = [tick + imp.delay_ns() for tick in sender.ticks[: len(result.log)]]
    assert any(b < a for a, b in itertools.pairwise(raw))  # ...would reorder
    # ...and clamped: ready = running max; start = max(ready, end of the previous frame).
    ready, end = 0, 0
    for r, t in zip(result.log, raw, strict=False):
        ready = max(ready, t)
        assert r.start_ns == max(ready, end)
        assert r.time_ns - r.start_ns == frame_duration_ns(r.frame)
        end = r.time_ns


# ----------------------------------------------------------------------------- profile files
def test_profile_dict_json_and_toml_round_trip(tmp_path: Path) -> None:
    data = {
        "seed": 4,
        "messages": {
            "WHEEL_SPEED": {
                "latency_us": 150,
                "jitter": {"kind": "empirical", "quantiles_ns": list(TABLE)},
            },
            "BRAKE_PRESSURE_CMD": {
                "jitter": {"kind": "empirical", "quantiles_us": [0, 0.5, 2.25, 10]},
            },
        },
    }
    profile = profile_from_dict(data, name="tw")
    ws = profile.message("WHEEL_SPEED")
    assert ws.jitter == Jitter("empirical", TABLE[-1], quantiles_ns=TABLE)
    assert profile.message("BRAKE_PRESSURE_CMD").jitter.quantiles_ns == (0, 500, 2250, 10_000)
    (tmp_path / "tw.json").write_text(json.dumps(data), encoding="utf-8")
    assert load_profile(tmp_path / "tw.json") == profile
    toml = (
        "seed = 4\n[messages.WHEEL_SPEED]\nlatency_us = 150\n"
        f'jitter = {{ kind = "empirical", quantiles_ns = {list(TABLE)} }}\n'
        "[messages.BRAKE_PRESSURE_CMD]\n"
        'jitter = { kind = "empirical", quantiles_us = [0, 0.5, 2.25, 10] }\n'
    )
    (tmp_path / "tw.toml").write_text(toml, encoding="utf-8")
    assert load_profile(tmp_path / "tw.toml") == profile
    # The profile's jitter written back as a dict reads back equal (what the twin does).
    back = {"kind": ws.jitter.kind, "quantiles_ns": list(ws.jitter.quantiles_ns)}
    again = profile_from_dict({"messages": {"WHEEL_SPEED": {"latency_us": 150, "jitter": back}}})
    assert again.message("WHEEL_SPEED") == ws


@pytest.mark.parametrize(
    ("jitter", "match"),
    [
        ({"kind": "empirical"}, "at least 2 quantiles"),
        ({"kind": "empirical", "quantiles_ns": [0, 1.0]}, r"quantiles_ns\[1\] must be an integer"),
        ({"kind": "empirical", "quantiles_us": [0, -1]}, r"quantiles_us\[1\] must be finite"),
        ({"kind": "empirical", "quantiles_us": [0, "1"]}, r"quantiles_us\[1\] must be a number"),
        ({"kind": "empirical", "quantiles_ms": 3}, "quantiles_ms must be a list"),
        ({"kind": "empirical", "quantiles_ns": [0, 5], "quantiles_us": [0, 5]}, "once"),
        ({"kind": "empirical", "quantiles_ns": [0, 5000], "bound_us": 4}, "largest quantile"),
        ({"kind": "uniform", "bound_us": 4, "quantiles_us": [0, 4]}, "kind empirical"),
        ({"kind": "empirical", "quantiles_ns": [0, 5], "spread": 1}, "unknown key"),
    ],
)
def test_bad_empirical_entries_in_a_file_are_one_line(
    jitter: dict[str, object], match: str
) -> None:
    with pytest.raises(ProfileError, match=match) as err:
        profile_from_dict({"messages": {"WHEEL_SPEED": {"jitter": jitter}}})
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("key", "table", "values"),
    [
        ("quantiles_us", [0, 3, 2], "[2] = 2 < [1] = 3"),
        ("quantiles_ms", [0, 0.5, 0.25, 1], "[2] = 0.25 < [1] = 0.5"),
        ("quantiles_ns", [0, 3000, 2000], "[2] = 2000 < [1] = 3000"),
    ],
)
def test_a_decreasing_table_in_a_file_is_told_in_its_own_key_and_values(
    key: str, table: list[float], values: str
) -> None:
    data = {"messages": {"WHEEL_SPEED": {"jitter": {"kind": "empirical", key: table}}}}
    with pytest.raises(ProfileError) as err:
        profile_from_dict(data)
    assert str(err.value) == (
        f"messages.WHEEL_SPEED.jitter: {key} must be non-decreasing, but {values}"
    )


def test_the_jitters_own_errors_in_a_file_name_where(tmp_path: Path) -> None:
    data = {"default": {"jitter": {"kind": "empirical", "quantiles_us": [0, 5], "bound_us": 4}}}
    with pytest.raises(ProfileError) as err:
        profile_from_dict(data)
    assert str(err.value) == (
        "default.jitter: an empirical bound_ns is its largest quantile 5000, got 4000"
    )
    path = tmp_path / "twin.json"
    path.write_text(
        json.dumps({"messages": {"BRAKE_PRESSURE_CMD": {"jitter": {"kind": "normal"}}}}),
        encoding="utf-8",
    )
    with pytest.raises(ProfileError) as err:
        load_profile(path)
    assert str(err.value) == (
        f"{path}: messages.BRAKE_PRESSURE_CMD.jitter: a normal jitter needs sigma_ns > 0"
    )


def test_nan_in_a_json_table_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "nan.json"
    path.write_text(
        '{"default": {"jitter": {"kind": "empirical", "quantiles_us": [0, NaN]}}}',
        encoding="utf-8",
    )
    with pytest.raises(ProfileError, match=r"nan.json: .*quantiles_us\[1\] must be finite"):
        load_profile(path)
