"""Shared scenario code for the plant tests: an ideal slip-holding loop and constant friction."""

from __future__ import annotations

from dataclasses import dataclass, field

from plant.actuator import ActuatorParams
from plant.road import Road
from plant.vehicle import STOP_SPEED_M_S, QuarterCar, Sink, State

V0_M_S = 80.0 / 3.6
LAMBDA_D = 0.18


@dataclass(frozen=True)
class ConstantFriction:
    """μ independent of slip and speed: the vehicle equation then has a closed-form solution."""

    #: The friction coefficient at every slip and speed, hence also its peak.
    peak_mu: float
    #: μ does not move with slip: dμ/dλ is 0 everywhere.
    max_slope: float = field(default=0.0, init=False)

    def mu(self, slip: float, speed_m_s: float) -> float:
        return self.peak_mu


def hold_slip_torque_nm(car: QuarterCar, state: State, lambda_d: float = LAMBDA_D) -> float:
    """Ideal torque law: the wheel equation (1) solved for Tb with λ ≡ λd, plus slip feedback.

    With λ constant, ω = (1 − λd) v/r, so J ω̇ = J (1 − λd) v̇/r and eq. (1) gives
    Tb = r μ(λd) Fz − B ω + J (1 − λd)(μ Fz + C v²)/(m r). The feedback term corrects the
    actuator lag.
    """
    p = car.vehicle
    v, w = state.v_m_s, state.omega_rad_s
    fx = car.friction_model(state).mu(lambda_d, v) * p.normal_force_n
    tb = (
        p.wheel_radius_m * fx
        - p.bearing_friction_nm_s * w
        + p.wheel_inertia_kg_m2
        * (1.0 - lambda_d)
        * (fx + p.drag_coeff_kg_m * v * v)
        / (p.mass_kg * p.wheel_radius_m)
    )
    tb += 3000.0 * (lambda_d - car.slip(state))
    return min(max(tb, 0.0), car.actuator.max_torque_nm)


def hold_slip_stop(
    road: Road,
    actuator: ActuatorParams,
    max_step_s: float = 1e-3,
    control_period_s: float = 2e-3,
    sink: Sink | None = None,
) -> tuple[QuarterCar, State]:
    """Run the hold-slip loop from 80 km/h to 4 km/h; the controller runs every period."""
    car = QuarterCar(actuator=actuator, road=road)
    state = car.initial_state(V0_M_S)
    if sink is not None:
        sink(state)
    k = 0
    while state.v_m_s > STOP_SPEED_M_S:
        k += 1
        pressure = hold_slip_torque_nm(car, state) / actuator.gain_nm_per_bar
        state = car.advance(
            state,
            pressure,
            k * control_period_s,
            max_step_s,
            stop_speed_m_s=STOP_SPEED_M_S,
            sink=sink,
        )
        assert k < 100_000, "the stop did not end"
    return car, state


def full_pressure_stop(
    road: Road, actuator: ActuatorParams, max_step_s: float = 1e-3, sink: Sink | None = None
) -> tuple[QuarterCar, State]:
    """Full pressure from 80 km/h, no ABS, to 4 km/h."""
    car = QuarterCar(actuator=actuator, road=road)
    state = car.initial_state(V0_M_S)
    if sink is not None:
        sink(state)
    pressure = actuator.max_torque_nm / actuator.gain_nm_per_bar
    end = car.advance(state, pressure, 600.0, max_step_s, stop_speed_m_s=STOP_SPEED_M_S, sink=sink)
    return car, end
