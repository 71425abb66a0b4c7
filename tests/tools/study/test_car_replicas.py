"""The "A real car" section's replicas: each starts at its own instant of the bus schedule with
its own noise, one replica is the single run of before, and the verdict reads their spread."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest

from dbc.codec import Codec
from plant.accelerometer import AccelerometerParams
from tools.common import runs
from tools.common.replica import NO_SHIFT, StartShift
from tools.study import car, car_verdict, report_car
from tools.study.car_records import CarRow

from .test_car import Ratios, _row, _rows


def _spec(variant: str = "default-fblpid", road: str = "dry") -> car.RunSpec:
    """The cell with the tone wheel and the estimated speed (behind the lag: a spread of well
    under a percent, so a test of it runs fast and stays meaningful)."""
    base = car.base_spec(variant, road)
    stop = dataclasses.replace(base.stop, wheel_sensor="tone-wheel", vehicle_speed="estimated")
    return dataclasses.replace(base, stop=stop)


def test_each_replica_starts_at_its_phase_of_the_schedule_with_its_seed() -> None:
    spec = _spec()
    period_ns = round(spec.timing.period_s * 1e9)
    unshifted_plant, unshifted_ecu = runs.spec_configs(spec, spec.stop.car())
    replicas = car.replicas([spec], 4)
    assert len({r.key for r in replicas}) == 4
    for k, replica in enumerate(replicas):
        offset_ns = k * period_ns // 4
        assert replica.shift == StartShift(offset_ns, k)
        assert replica.bus_seed(1) == 1 + k
        plant_cfg, ecu_cfg = runs.spec_configs(spec, spec.stop.car(), replica.shift)
        assert ecu_cfg == unshifted_ecu  # the ECU is the same; only the plant's start moves
        phases = {f.name: getattr(plant_cfg, f.name) for f in dataclasses.fields(plant_cfg)
                  if f.name.endswith("_phase_ns")}  # fmt: skip
        assert phases and set(phases.values()) == {offset_ns}
        assert plant_cfg.accelerometer.seed == AccelerometerParams().seed + k
        assert plant_cfg.driver == unshifted_plant.driver  # the pedal stays at t = 0
        plant, _ = runs.stop_nodes(plant_cfg, ecu_cfg, Codec())
        assert plant.next_deadline_ns() == offset_ns  # its first frames come then
        if k == 0:
            assert replica.shift == NO_SHIFT and plant_cfg == unshifted_plant
    with pytest.raises(ValueError, match="out of range"):
        car.Replica(spec, index=2, count=2)
    with pytest.raises(ValueError, match="schedule_offset_ns"):
        StartShift(-1, 0)


def _single_run_distance_m(spec: car.RunSpec, seed: int) -> float:
    """The stop as every tool ran it before replicas: the unshifted nodes on the bus."""
    codec = Codec()
    plant, ecu = runs.stop_nodes(*runs.spec_configs(spec, spec.stop.car()), codec)
    profile = runs.timing_profile(spec, seed)
    runs.run_stop(runs.stop_simulation(profile, codec, plant, ecu), plant)
    assert plant.stopping_distance_m is not None
    return plant.stopping_distance_m


def test_replica_zero_is_the_single_run_and_the_others_differ(tmp_path: Path) -> None:
    spec = _spec()
    alone = car.execute(car.Replica(spec, index=0, count=1), 1, tmp_path)
    first, second = (car.execute(car.Replica(spec, index=k, count=2), 1, tmp_path) for k in (0, 1))
    assert alone == first  # replica 0 of any count is the same run
    assert alone["stopping_distance_m"] == _single_run_distance_m(spec, 1)
    assert (second["start_offset_ns"], second["noise_seed_offset"]) == (5_000_000, 1)
    assert second["stopping_distance_m"] != first["stopping_distance_m"]
    # behind the lag the spread is small: the test_real_car_nodes measurement, ≤ 0.6 %
    assert second["stopping_distance_m"] == pytest.approx(first["stopping_distance_m"], rel=0.01)


def _measured(key: str, distances: list[float], limit_m: float) -> list[dict[str, Any]]:
    return [
        {"key": key, "index": k, "start_offset_ns": k, "noise_seed_offset": k, "stopped": True,
         "stopping_distance_m": d, "limit_distance_m": limit_m, "limit_ratio": d / limit_m,
         "stopping_time_s": d / 10.0, "lock_time_s": 0.1 * k, "chattering_rms_nm": 1.0 + k,
         "chattering_fraction": 0.01, "chattering_tv_per_s": 5.0, "estimation_rms_m_s": None,
         "estimation_worst_m_s": None}
        for k, d in enumerate(distances)
    ]  # fmt: skip


def test_rows_are_the_medians_of_the_replicas_in_index_order() -> None:
    config = car.CarConfig(variants=("default-fbl",), roads=("dry",), factors=(), replicas=3)
    (cell,) = car.build_cells(config)
    runs_ = _measured(cell.spec.key, [31.0, 30.0, 33.0], 28.0)
    (row,) = car_verdict.make_rows([cell], car_verdict.group_replicas(runs_[::-1]))
    assert (row.stopping_distance_m, row.stopping_distance_min_m, row.stopping_distance_max_m) == (
        31.0,
        30.0,
        33.0,
    )
    assert row.limit_ratio == 31.0 / 28.0 and row.limit_distance_m == 28.0
    assert (row.lock_time_s, row.chattering_rms_nm, row.estimation_rms_m_s) == (0.1, 2.0, None)
    assert [r.index for r in row.replicas] == [0, 1, 2]
    assert [r.stopping_distance_m for r in row.replicas] == [31.0, 30.0, 33.0]
    with pytest.raises(ValueError, match="replicas missing"):
        car_verdict.make_rows([cell], {cell.spec.key: runs_[1:]})


def _verdict(table: dict[str, dict[str, tuple[Ratios, Ratios]]]) -> car_verdict.CarVerdict:
    (v,) = car_verdict.verdict(_rows(table))
    return v


def test_outcome_of_replica_gains() -> None:
    m = car.MARGIN
    assert car_verdict.outcome([m, 2 * m, 0.2]) == "advantage"
    assert car_verdict.outcome([-m, -0.2]) == "disadvantage"
    assert car_verdict.outcome([0.5 * m, -0.5 * m]) == "even"
    assert car_verdict.outcome([2 * m, 0.5 * m]) == "within the spread"
    assert car_verdict.outcome([2 * m, -2 * m]) == "within the spread"
    # one replica: the single-run rule of before (advantage, disadvantage, else even)
    for gain in (m, 0.99 * m, 0.0, -0.99 * m, -m):
        old = "advantage" if gain >= m else "disadvantage" if gain <= -m else "even"
        assert car_verdict.outcome(gain) == car_verdict.outcome([gain]) == old


def test_verdict_on_replica_sets_advantage_disadvantage_and_within_the_spread() -> None:
    v = _verdict({
        # gains +16.7, +9.1, +4.8 %: an advantage in every replica
        "ideal": {"dry": ((1.0, 1.0, 1.0), (1.2, 1.1, 1.05)),
                  # -10.0, -4.8, -1.9 %: a disadvantage in every replica
                  "icy": ((1.1, 1.1, 1.1), (1.0, 1.05, 1.08))},
        # +4.8, -2.0, 0 %: the median says even, the replicas disagree
        "all": {"dry": ((1.0, 1.0, 1.0), (1.05, 0.98, 1.0)),
                "icy": ((1.1, 1.1, 1.1), (1.0, 1.05, 1.08))},
    })  # fmt: skip
    assert v.outcomes["ideal"] == {"dry": "advantage", "icy": "disadvantage"}
    assert v.outcomes["all"]["dry"] == "within the spread"
    assert v.gains["all"]["dry"] == 0.0  # the median pair
    low, high = v.gain_ranges["all"]["dry"]
    assert low == pytest.approx(1 - 1 / 0.98) and high == pytest.approx(1 - 1 / 1.05)
    assert v.ideal_roads == ["dry"] and v.unsettled_on == ["dry"] and v.lost_on == []
    assert v.survives == "within the spread" and v.worse_on == ["icy"]
    text = report_car.sentence(v, {}, replicas=3)
    assert "neither kept nor lost in a real car beyond the replicas' spread**" in text
    assert "(within the spread on dry)" in text and "dry +0.0 % [-2.0 … +4.8]" in text
    # every replica kept above the margin: it survives; every one within it: lost
    kept = _verdict({"ideal": {"dry": ((1.0,) * 3, (1.2, 1.1, 1.05))},
                     "all": {"dry": ((1.0,) * 3, (1.02, 1.05, 1.3))}})  # fmt: skip
    assert (kept.survives, kept.survives_on) == ("yes", ["dry"])
    lost = _verdict({"ideal": {"dry": ((1.0,) * 3, (1.2, 1.1, 1.05))},
                     "all": {"dry": ((1.0,) * 3, (1.005, 0.995, 1.0))}})  # fmt: skip
    assert (lost.survives, lost.lost_on, lost.outcomes["all"]["dry"]) == ("no", ["dry"], "even")


def test_a_deciding_factor_not_first_in_every_replica_is_within_the_spread() -> None:
    ideal = ((1.0, 1.0, 1.0), (1.2, 1.2, 1.2))  # +16.7 % in every replica
    v = _verdict({
        "ideal": {"dry": ideal},
        "tyre": {"dry": ((1.1, 1.1, 1.0), (1.2, 1.2, 1.2))},  # loses 8.3, 8.3, 0 points
        "kb-25": {"dry": ((1.05, 1.05, 1.05), (1.2, 1.2, 1.2))},  # 4.2 points in every one
        "all": {"dry": ideal},
    })  # fmt: skip
    assert v.decisive == "tyre" and v.decisive_per_replica == ["tyre", "tyre", "kb-25"]
    assert v.erosion_ranges["tyre"] == [pytest.approx(0.0), pytest.approx(0.1 / 1.2)]
    text = report_car.sentence(v, {}, replicas=3)
    assert "The factor lowering the median gain most: **tyre**" in text
    assert "within the spread: it lowers the gain most in 2 of 3 replicas (kb-25 in 1)" in text
    # a factor that alone leaves the advantage within the spread is named so, not as ending it
    unsettling = ((1.0, 1.0, 1.19), (1.2, 1.2, 1.2))  # +16.7, +16.7, +0.8 %
    unsettled = _verdict(
        {"ideal": {"dry": ideal}, "m+10": {"dry": unsettling}, "all": {"dry": ideal}}
    )
    assert unsettled.outcomes["m+10"]["dry"] == "within the spread" and unsettled.flips == {}
    assert "Within the spread alone: m+10 on dry." in report_car.sentence(unsettled, {}, 3)
    once = ((1.1,) * 3, (1.2,) * 3)
    settled = _verdict({"ideal": {"dry": ideal}, "tyre": {"dry": once}, "all": {"dry": ideal}})
    assert "The factor that decides it: **tyre**" in report_car.sentence(settled, {}, replicas=3)


def test_one_replica_reads_as_the_single_run_of_before() -> None:
    rows: list[CarRow] = [_row("ideal", "default-fblpid", "dry", 1.0),
                          _row("ideal", "default-fbl", "dry", 1.2)]  # fmt: skip
    (v,) = car_verdict.verdict(rows)
    assert v.gains["ideal"]["dry"] == 1.0 - 1.0 / 1.2
    assert v.gain_ranges["ideal"]["dry"] == [1.0 - 1.0 / 1.2] * 2
    assert "[" not in report_car.sentence(v, {})  # no range to show


def test_no_factor_decides_when_none_lowers_the_gain() -> None:
    # Each factor alone raises FBL+PID's gain (+16.7 % ideal; tyre +25 %, kb-25 +20 %): none
    # lowers it, so none is named the deciding factor, in the JSON as in the report.
    v = _verdict({
        "ideal": {"dry": ((1.0, 1.0), (1.2, 1.2))},
        "tyre": {"dry": ((0.9, 0.9), (1.2, 1.2))},
        "kb-25": {"dry": ((0.96, 0.96), (1.2, 1.2))},
        "all": {"dry": ((1.0, 1.0), (1.2, 1.2))},
    })  # fmt: skip
    assert v.erosion["tyre"] < 0.0 and v.erosion["kb-25"] < 0.0
    assert v.decisive is None and v.decisive_per_replica == [None, None]
    text = report_car.sentence(v, {}, replicas=2)
    assert "No single factor lowers the gain (mean over dry)." in text
    # One replica in which a factor lowers it: that replica names it, the other none.
    mixed = _verdict({
        "ideal": {"dry": ((1.0, 1.0), (1.2, 1.2))},
        "tyre": {"dry": ((1.1, 0.9), (1.2, 1.2))},  # loses 8.3 points, then gains 8.3
        "all": {"dry": ((1.0, 1.0), (1.2, 1.2))},
    })  # fmt: skip
    assert mixed.decisive_per_replica == ["tyre", None]
