"""Closed loops of the real plant and each controller, no bus (tools.common.direct_loop), 1 ms."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from ecu.control import make_controller
from plant.actuator import ActuatorParams
from plant.limits import actuator_limited_stopping_distance_m, min_stopping_distance_m
from plant.params import VehicleParams
from plant.road import constant
from plant.tyre import PaperFriction
from plant.vehicle import QuarterCar
from tools.common.direct_loop import LoopResult, run_direct_loop

V0_M_S, V_STOP_M_S = 80.0 / 3.6, 4.0 / 3.6
ROADS = {"dry": 0.85, "icy": 0.2}
ACTUATORS = {"fast": ActuatorParams.fast(), "table2": ActuatorParams.table2()}
TRANSIENT_S = 0.5  # five time constants of eq. (24): λd is within 0.18·e⁻⁵ ≈ 0.001 of λc


@cache
def run(name: str, road: str, actuator: str) -> LoopResult:
    mu0 = ROADS[road]
    car = QuarterCar(VehicleParams(), ACTUATORS[actuator], constant(PaperFriction(mu0)))
    # The ECU knows the road's μ0 (the paper's assumption, friction="nominal").
    options = {} if name == "none" else {"mu0": mu0}
    return run_direct_loop(make_controller(name, **options), car, dt_s=1e-3)


def slip_error(result: LoopResult) -> np.ndarray:
    lam_d = 0.18 * (1.0 - np.exp(-10.0 * result.t_s))  # eq. (24) from the first sample
    after = result.t_s > TRANSIENT_S
    return (result.slip - lam_d)[after]


@pytest.mark.parametrize("road", ROADS)
def test_fbl_holds_slip_within_0_01_with_fast_actuator(road: str) -> None:
    result = run("fbl", road, "fast")
    assert result.stopped
    assert np.max(np.abs(slip_error(result))) <= 0.01


@pytest.mark.parametrize("road", ROADS)
def test_fbl_with_slow_actuator_converges_and_stays_stable(road: str) -> None:
    # τ = 0.3 s is not in the FBL's model: tracking degrades but the loop stays stable, the wheel
    # never locks, and the error settles (its RMS in the last half of the stop is small).
    result = run("fbl", road, "table2")
    assert result.stopped
    assert np.max(result.slip) < 0.3
    err = slip_error(result)
    late = err[len(err) // 2 :]
    assert np.sqrt(np.mean(late**2)) < 0.02


@pytest.mark.parametrize("actuator", ACTUATORS)
@pytest.mark.parametrize("road", ROADS)
@pytest.mark.parametrize("name", ["none", "fbl", "fblpid", "pi", "rule"])
def test_every_controller_stops_above_the_closed_form_limits(
    name: str, road: str, actuator: str
) -> None:
    result = run(name, road, actuator)
    assert result.stopped
    vehicle = VehicleParams()
    floor = min_stopping_distance_m(ROADS[road], vehicle, V0_M_S, V_STOP_M_S)
    assert result.stopping_distance_m > floor
    if name in ("fbl", "fblpid"):
        bound = actuator_limited_stopping_distance_m(
            ROADS[road], vehicle, ACTUATORS[actuator], V0_M_S, V_STOP_M_S
        )
        assert result.stopping_distance_m > bound
        # And ABS is worth having: shorter than the locked-wheel stop of no ABS.
        assert result.stopping_distance_m < run("none", road, actuator).stopping_distance_m
    assert np.all(np.isfinite(result.pressure_bar)) and np.all(result.pressure_bar >= 0.0)
