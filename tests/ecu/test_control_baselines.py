"""The baselines (`pi`, `rule`) behave like what they claim: ABS without lock, in a direct loop.

Each baseline brakes from 80 km/h with the driver's panic pressure on the dry (μ0 0.85) and icy
(μ0 0.2) roads behind both actuator presets, at a 10 ms control period, with spot checks at
1 ms and 20 ms. A wheel counts as locked where its slip reaches 0.9 (on the paper's friction
curve μ(0.9) is 43 % of the peak: the wheel has run far down the unstable branch); the tolerance
is at most ``LOCK_TOLERANCE_S`` of such samples while v > 4 km/h.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from ecu.control import make_controller
from plant.actuator import ActuatorParams
from plant.limits import min_stopping_distance_m
from plant.params import VehicleParams
from plant.road import constant
from plant.tyre import PaperFriction
from plant.vehicle import STOP_SPEED_M_S, QuarterCar
from tools.common.direct_loop import LoopResult, run_direct_loop

V0_M_S = 80.0 / 3.6
ROADS = {"dry": 0.85, "icy": 0.2}
ACTUATORS = {"table2": ActuatorParams.table2(), "fast": ActuatorParams.fast()}
LOCK_SLIP = 0.9
LOCK_TOLERANCE_S = 0.005  # "a few ms": less than one 10 ms sample may read as locked
MIN_DUMP_CYCLES = 3

GRID = [
    (name, road, actuator, 0.01)
    for name in ("pi", "rule")
    for road in ROADS
    for actuator in ACTUATORS
]
SPOT = [
    ("rule", "icy", "table2", 0.001),
    ("rule", "dry", "fast", 0.02),
    ("pi", "icy", "table2", 0.02),
    ("pi", "dry", "fast", 0.001),
]


@cache
def run(name: str, road: str, actuator: str, dt_s: float) -> LoopResult:
    mu0 = ROADS[road]
    car = QuarterCar(VehicleParams(), ACTUATORS[actuator], constant(PaperFriction(mu0)))
    # The PI's feed-forward uses the ECU's μ0 (the paper's nominal-friction assumption); the
    # rule-based ABS knows nothing of the road.
    options = {"mu0": mu0} if name == "pi" else {}
    return run_direct_loop(make_controller(name, **options), car, dt_s=dt_s)


def locked_time_s(result: LoopResult, dt_s: float) -> float:
    moving = result.v_m_s > STOP_SPEED_M_S
    return float(np.count_nonzero(result.slip[moving] >= LOCK_SLIP)) * dt_s


def dump_cycles(result: LoopResult) -> int:
    """Number of pressure dumps: starts of a fall of the command after a rise or a hold."""
    falling = np.diff(result.pressure_bar[result.abs_active]) < 0.0
    return int(np.count_nonzero(falling[1:] & ~falling[:-1]))


@pytest.mark.parametrize(("name", "road", "actuator", "dt_s"), GRID + SPOT)
def test_baseline_never_locks_the_wheel(name: str, road: str, actuator: str, dt_s: float) -> None:
    result = run(name, road, actuator, dt_s)
    assert result.stopped
    assert locked_time_s(result, dt_s) <= LOCK_TOLERANCE_S


@pytest.mark.parametrize(("name", "road", "actuator", "dt_s"), GRID + SPOT)
def test_baseline_stops_between_the_physical_limit_and_the_locked_wheel(
    name: str, road: str, actuator: str, dt_s: float
) -> None:
    result = run(name, road, actuator, dt_s)
    floor = min_stopping_distance_m(ROADS[road], VehicleParams(), V0_M_S, STOP_SPEED_M_S)
    locked = run("none", road, actuator, dt_s)
    assert locked_time_s(locked, dt_s) > 1.0  # the reference really is a locked-wheel stop
    assert floor < result.stopping_distance_m < locked.stopping_distance_m
    # "Well short" of the locked stop: at least half of the gap to the limit is recovered.
    assert result.stopping_distance_m < 0.5 * (floor + locked.stopping_distance_m)


@pytest.mark.parametrize(("road", "actuator"), [(r, a) for r in ROADS for a in ACTUATORS])
def test_rule_abs_cycles_the_pressure(road: str, actuator: str) -> None:
    """The saw-tooth of production ABS: dump, hold, stepped reapply until the next dump."""
    result = run("rule", road, actuator, 0.01)
    assert dump_cycles(result) >= MIN_DUMP_CYCLES
    # A saw-tooth, not a clamp: the command spans a real range while ABS regulates.
    regulated = result.pressure_bar[result.abs_active]
    assert np.ptp(regulated) > 0.3 * np.max(regulated)
