"""The real-car options in the jitter suite's case: named in the key, passed to both nodes,
run in simulated time; a default case is the case it was."""

from __future__ import annotations

import pytest

from tools.campaign import cases
from tools.common.stop import Stop

REAL = Stop(road="dry", wheel_sensor="tone-wheel", vehicle_speed="estimated", hydraulics="valves")


def test_real_car_case_key_configs_and_scenario() -> None:
    plain, real = cases.grid([Stop(road="dry"), REAL], [10.0], [0.0])
    assert real.key == plain.key + "_ws-tone-wheel_v-estimated_hyd-valves"
    plant, ecu = cases.plant_config(real), cases.ecu_config(real)
    assert (plant.wheel_sensor, plant.vehicle_speed, plant.hydraulics) == (
        "tone-wheel", "estimated", "valves")  # fmt: skip
    assert ecu.vehicle_speed == "estimated"
    scenario = real.as_dict()["scenario"]
    assert scenario["hydraulics"] == "conventional" and scenario["hydraulics_model"] == "valves"
    assert scenario["wheel_sensor"] == "tone-wheel" and scenario["vehicle_speed"] == "estimated"
    # A default case's JSON has no real-car keys ("hydraulics" stays the authority).
    assert set(plain.as_dict()["scenario"]) == {
        "road", "speed_kmh", "controller", "actuator", "friction", "hydraulics"}  # fmt: skip
    assert plain.as_dict()["scenario"]["hydraulics"] == "conventional"


def test_real_car_case_runs_to_a_stop() -> None:
    (case,) = cases.grid([REAL], [10.0], [0.0])
    record = cases.run_sim(case)
    assert record.stopped and record.stopping_distance_m is not None
    assert 27.0 < record.stopping_distance_m < 36.0  # ideal 29.3 m, limit 27.8 m


def test_brake_jitter_flags_make_real_car_cases() -> None:
    from tools.jitter import cli

    args = cli.build_parser().parse_args(
        ["--wheel-sensor", "tone-wheel", "--vehicle-speed", "estimated", "--hydraulics", "valves"]
    )
    built = cli.build_cases(args)
    assert built and all(c.stop.real_car_suffix == REAL.real_car_suffix for c in built)
    bad = cli.build_parser().parse_args(
        ["--hydraulics", "valves", "--hydraulics-authority", "brake-by-wire"]
    )
    with pytest.raises(ValueError, match="conventional"):
        cli.build_cases(bad)
