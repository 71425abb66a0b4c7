"""The real-car options through the shared run builder (simulated time, the study's path)."""

from __future__ import annotations

import pytest

from plant.limits import road_min_stopping_distance_m
from plant.vehicle import STOP_SPEED_M_S
from tools.common import runs
from tools.common.presets import TIMINGS
from tools.common.stop import RunSpec, Stop


def spec_of(**options: str) -> RunSpec:
    stop = Stop(road="dry", controller="fblpid", tau_s=0.03, **options)  # type: ignore[arg-type]
    return RunSpec("real-car", "default-fblpid", stop, TIMINGS["can-10ms"])


def test_defaults_keep_the_key_and_options_name_it() -> None:
    plain = spec_of()
    assert plain.key == "default-fblpid_dry_tau0.03_can-10ms"
    real = spec_of(wheel_sensor="tone-wheel", vehicle_speed="estimated", hydraulics="valves")
    assert real.key == plain.key + "_ws-tone-wheel_v-estimated_hyd-valves"
    plant_cfg, ecu_cfg = runs.spec_configs(real, real.stop.car())
    assert (plant_cfg.wheel_sensor, plant_cfg.vehicle_speed, plant_cfg.hydraulics) == (
        "tone-wheel", "estimated", "valves")  # fmt: skip
    assert ecu_cfg.vehicle_speed == "estimated"


def test_node_options_need_the_bus() -> None:
    with pytest.raises(ValueError, match="runs no nodes"):
        RunSpec("g", "v", Stop(hydraulics="valves"), TIMINGS["continuous"])
    with pytest.raises(ValueError, match="conventional"):
        Stop(hydraulics="valves", hydraulics_authority="brake-by-wire")
    with pytest.raises(ValueError, match="wheel_sensor must be one of"):
        Stop(wheel_sensor="hall")  # type: ignore[arg-type]


def test_real_car_dry_stop_completes_with_its_estimate_logged() -> None:
    """Tone wheel, estimated speed and valves together: the dry FBL+PID stop completes within
    1.25x the friction limit (measured: 31.2 m against 27.0 m, ideal 29.3 m) and the run's
    estimate error is computed from the log (measured: RMS 0.09 m/s, worst 0.2 m/s; stated
    tolerance: RMS below 0.3 m/s, worst below 0.6 m/s on a dry stop)."""
    spec = spec_of(wheel_sensor="tone-wheel", vehicle_speed="estimated", hydraulics="valves")
    car = spec.stop.car()
    states, _, _, frames = runs.run_can(spec, car, 1, None)
    limit = road_min_stopping_distance_m(car.road, car.vehicle, states[0].v_m_s, STOP_SPEED_M_S)
    distance = states[-1].distance_m
    assert states[-1].v_m_s == pytest.approx(STOP_SPEED_M_S, abs=1e-6)
    assert limit < distance < 1.25 * limit
    estimate = frames["speed_estimate"]
    assert estimate["samples"] > 200
    assert estimate["rms_m_s"] < 0.3 and estimate["worst_m_s"] < 0.6
    assert frames["rejected"] == 0


def test_default_run_logs_no_estimate() -> None:
    spec = spec_of()
    _, _, _, frames = runs.run_can(spec, spec.stop.car(), 1, None)
    assert "speed_estimate" not in frames
