"""plant.vehicle_fast (RK4 on one eq. (6) surface) gives the bits of the general path."""

from __future__ import annotations

import pytest

from plant.actuator import ActuatorParams
from plant.road import constant
from plant.tyre import DRY, ICY, PaperFriction
from plant.vehicle import STOP_SPEED_M_S, QuarterCar, State


def _general(car: QuarterCar) -> QuarterCar:
    """The same car with the fast path switched off."""
    slow = QuarterCar(car.vehicle, car.actuator, car.road)
    slow._rolling = None
    return slow


def _stop(car: QuarterCar, pressures: list[float], period_s: float, step_s: float) -> list[State]:
    states = [car.initial_state(80.0 / 3.6)]
    k = 0
    while states[-1].v_m_s > STOP_SPEED_M_S and k < 5000:
        p = pressures[k % len(pressures)]
        # A command arriving mid-period splits the interval, as on the bus.
        mid = states[-1].t_s + 0.37 * period_s
        s = car.advance(states[-1], p, mid, step_s, stop_speed_m_s=STOP_SPEED_M_S)
        states.append(
            car.advance(s, 0.8 * p, (k + 1) * period_s, step_s, stop_speed_m_s=STOP_SPEED_M_S)
        )
        k += 1
    return states


@pytest.mark.parametrize("surface", [DRY, ICY, PaperFriction(0.5, 0.1)], ids=["dry", "icy", "mid"])
@pytest.mark.parametrize("tau", [0.3, 0.03])
@pytest.mark.parametrize(
    "pressures", [[150.0], [40.0, 90.0, 0.0, 120.0], [30.0]], ids=["lock", "pumping", "gentle"]
)
def test_fast_path_is_bit_identical_to_the_general_one(
    surface: PaperFriction, tau: float, pressures: list[float]
) -> None:
    car = QuarterCar(actuator=ActuatorParams(time_constant_s=tau), road=constant(surface))
    assert car._rolling is not None
    fast = _stop(car, pressures, 0.01, 1e-3)
    slow = _stop(_general(car), pressures, 0.01, 1e-3)
    assert fast == slow  # State equality: every float exactly equal


def test_fast_path_trace_matches() -> None:
    car = QuarterCar(road=constant(ICY))
    got: list[State] = []
    want: list[State] = []
    start = car.initial_state(3.0)  # low speed: substeps and the stop-speed crossing
    end = car.advance(start, 60.0, 2.0, 2e-3, stop_speed_m_s=STOP_SPEED_M_S, sink=got.append)
    ref = _general(car).advance(
        start, 60.0, 2.0, 2e-3, stop_speed_m_s=STOP_SPEED_M_S, sink=want.append
    )
    assert end == ref
    assert got == want
