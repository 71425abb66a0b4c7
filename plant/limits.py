"""Limits every stop must respect, and the torque impulse identity (ERRATA "Limits").

These are derived from the model's equations, not fitted: a simulated stop shorter than
:func:`min_stopping_distance_m` or :func:`actuator_limited_stopping_distance_m`, or a trace whose
:func:`torque_impulse_residual` is not ≈ 0, points at a bug in the plant or its integrator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from plant.actuator import ActuatorParams
from plant.errors import InputError, require_non_negative, require_positive
from plant.params import VehicleParams
from plant.road import Road, constant
from plant.tyre import PaperFriction
from plant.vehicle import QuarterCar, State


def _check_speeds(v1_m_s: float, v2_m_s: float) -> tuple[float, float]:
    v1 = require_non_negative("v1_m_s", v1_m_s)
    v2 = require_non_negative("v2_m_s", v2_m_s)
    if v2 > v1:
        raise InputError(f"v2_m_s={v2_m_s!r} must not exceed v1_m_s={v1_m_s!r}")
    return v1, v2


def min_stopping_distance_m(
    mu0: float, vehicle: VehicleParams, v1_m_s: float, v2_m_s: float
) -> float:
    """Shortest distance from v1 to v2 with friction μ0 all the time and drag, eq. (2).

    m v̇ = −(μ0 m g + C v²) with v̇ = v dv/ds integrates to
    d = m/(2C) · ln[(μ0 m g + C v1²)/(μ0 m g + C v2²)], written with log1p so that C → 0 tends
    to the drag-free (v1² − v2²)/(2 μ0 g).

    Parameters
    ----------
    mu0 : float
        Constant friction coefficient (the road's peak μ0 for the lower limit).
    vehicle : VehicleParams
        Mass, drag, gravity.
    v1_m_s, v2_m_s : float
        Start and end speeds [m/s], v1 ≥ v2 ≥ 0.

    Returns
    -------
    float
        Distance [m].
    """
    mu = require_positive("mu0", mu0)
    v1, v2 = _check_speeds(v1_m_s, v2_m_s)
    m, c, g = vehicle.mass_kg, vehicle.drag_coeff_kg_m, vehicle.gravity_m_s2
    if c == 0.0:
        return (v1 * v1 - v2 * v2) / (2.0 * mu * g)
    base = mu * m * g + c * v2 * v2
    return m / (2.0 * c) * math.log1p(c * (v1 * v1 - v2 * v2) / base)


def actuator_limited_stopping_distance_m(
    mu0: float,
    vehicle: VehicleParams,
    actuator: ActuatorParams,
    v1_m_s: float,
    v2_m_s: float,
    step_s: float = 1e-4,
) -> float:
    """Shortest stop when the brake torque starts at 0 behind a first-order actuator.

    A first-order actuator driven from Tb(0) = 0 by at most Tmax obeys
    Tb(t) ≤ Tmax (1 − e^(−t/τ)) (eq. 3), so the road force is bounded by
    F(t) ≤ min(μ0 m g, Tmax (1 − e^(−t/τ))/r) and m v̇ ≥ −F(t) − C v² (eq. 2). This integrates
    that bounding ODE with RK4 (landing on the kink where the two bounds meet) and locates the
    v2 crossing inside the last step.

    Notes
    -----
    As in docs/ERRATA.md (≈ 31.4 m dry, τ = 0.3 s, 80 → 4 km/h) the bound takes F ≤ Tb/r. The
    wheel's spin-down keeps that conservative: r F = Tb + b ω + J ω̇ (eq. 1), and while the
    wheel slows (ω̇ < 0) its angular momentum is removed by the brake torque, which is then
    not all passed to the road. Bearing drag b ω acts as extra braking torque on the wheel
    (about 6 N m at 80 km/h, 0.5 % of Tmax); the bound neglects it. Use it as the sanity bound
    ERRATA asks for.

    Returns
    -------
    float
        Distance [m].
    """
    # One surface is the piecewise bound on a constant road: the same RK4 steps, the same
    # kink and the same bisection (only the surface's peak μ enters, not the model's λ0).
    surface = PaperFriction(mu0=require_positive("mu0", mu0))
    return road_actuator_limited_stopping_distance_m(
        constant(surface), vehicle, actuator, v1_m_s, v2_m_s, step_s
    )


def torque_impulse_residual(car: QuarterCar, trace: Sequence[State]) -> float:
    """Relative residual of the torque impulse identity over a trace (ERRATA).

    Integrating eqs. (1)–(2) over [t0, t_end] and eliminating ∫μFz dt gives
    ∫Tb dt = r[m(v0 − v_end) − C∫v² dt] − B∫ω dt + J(ω0 − ω_end),
    with Tb the torque acting on the wheel (:meth:`QuarterCar.applied_brake_torque_nm`; equal
    to the actuator torque unless the wheel is locked). Integrals use the trapezoidal rule over
    the trace, so its samples must be a few milliseconds apart at most.

    Parameters
    ----------
    car : QuarterCar
        The plant that produced the trace.
    trace : sequence of State
        States in time order, the first being the start state.

    Returns
    -------
    float
        (lhs − rhs)/lhs; dimensionless.
    """
    if len(trace) < 2:
        raise InputError("a trace needs at least two states")
    p = car.vehicle
    torque_impulse = v2_integral = omega_integral = 0.0
    prev = trace[0]
    prev_tb = car.applied_brake_torque_nm(prev)
    for cur in trace[1:]:
        dt = cur.t_s - prev.t_s
        if dt < 0.0:
            raise InputError("trace times must not decrease")
        cur_tb = car.applied_brake_torque_nm(cur)
        torque_impulse += 0.5 * dt * (prev_tb + cur_tb)
        v2_integral += 0.5 * dt * (prev.v_m_s**2 + cur.v_m_s**2)
        omega_integral += 0.5 * dt * (prev.omega_rad_s + cur.omega_rad_s)
        prev, prev_tb = cur, cur_tb
    first, last = trace[0], trace[-1]
    momentum = p.mass_kg * (first.v_m_s - last.v_m_s) - p.drag_coeff_kg_m * v2_integral
    rhs = (
        p.wheel_radius_m * momentum
        - p.bearing_friction_nm_s * omega_integral
        + p.wheel_inertia_kg_m2 * (first.omega_rad_s - last.omega_rad_s)
    )
    if torque_impulse == 0.0:
        raise InputError("no brake torque in the trace: the relative residual is undefined")
    return (torque_impulse - rhs) / torque_impulse


# ---------------------------------------------------------------------------- piecewise roads
def _speed_after_distance_m_s(
    mu0: float, vehicle: VehicleParams, v_m_s: float, s_m: float
) -> float:
    """Speed after ``s_m`` of peak braking at μ0 from ``v_m_s`` (eq. 2 in v dv/ds form; 0 if
    the car stops first): f + C v² = (f + C v0²) e^(−2Cs/m), f = μ0 m g."""
    m, c, g = vehicle.mass_kg, vehicle.drag_coeff_kg_m, vehicle.gravity_m_s2
    f = mu0 * m * g
    if c == 0.0:
        v_sq = v_m_s * v_m_s - 2.0 * f * s_m / m
    else:
        x = -2.0 * c * s_m / m
        v_sq = f * math.expm1(x) / c + v_m_s * v_m_s * math.exp(x)
    return math.sqrt(v_sq) if v_sq > 0.0 else 0.0


def _peak_braking_time_s(mu0: float, vehicle: VehicleParams, v1_m_s: float, v2_m_s: float) -> float:
    """Time from v1 down to v2 under peak braking at μ0 with drag (eq. 2 integrated in t)."""
    m, c, g = vehicle.mass_kg, vehicle.drag_coeff_kg_m, vehicle.gravity_m_s2
    f = mu0 * m * g
    if c == 0.0:
        return (v1_m_s - v2_m_s) * m / f
    w, k = math.sqrt(c / f), math.sqrt(f * c) / m
    return (math.atan(v1_m_s * w) - math.atan(v2_m_s * w)) / k


def _speed_after_time_m_s(mu0: float, vehicle: VehicleParams, v_m_s: float, t_s: float) -> float:
    """Speed after ``t_s`` of peak braking at μ0 from ``v_m_s`` (0 if the car stops first).

    m v̇ = −(f + C v²) gives v(t) = tan(atan(v0 w) − k t)/w with w = √(C/f), k = √(f C)/m.
    """
    m, c, g = vehicle.mass_kg, vehicle.drag_coeff_kg_m, vehicle.gravity_m_s2
    f = mu0 * m * g
    if c == 0.0:
        return max(v_m_s - f * t_s / m, 0.0)
    w, k = math.sqrt(c / f), math.sqrt(f * c) / m
    theta = math.atan(v_m_s * w) - k * t_s
    return math.tan(theta) / w if theta > 0.0 else 0.0


def road_min_stopping_distance_m(
    road: Road, vehicle: VehicleParams, v1_m_s: float, v2_m_s: float
) -> float:
    """Shortest distance from v1 to v2 on a piecewise road: each surface's peak μ, with drag.

    The lower bound of :func:`min_stopping_distance_m` taken surface by surface. Braking at
    the surface's peak friction everywhere minimises the speed at every point, whichever the
    road's basis: along distance, d(v²)/ds = −2(μ(s) g + C v²/m) compares pointwise in s;
    along time, m v̇ = −(μ(t) m g + C v²) compares pointwise in t, and a car slower at every
    instant reaches v2 sooner having covered less ground. So, segment by segment:

    - ``basis="distance"`` (a change at travelled distance s_c): if the stop on the current
      surface ends before s_c, that closed form is the answer; otherwise the closed form is
      inverted for the speed at s_c, f + C v_c² = (f + C v²) e^(−2C(s_c − s)/m), and the next
      surface takes it from there.
    - ``basis="time"`` (a change at time t_c): the distance at t_c under peak braking is
      needed, not a fixed position. With f = μ m g, w = √(C/f), k = √(f C)/m, the speed is
      v(t) = tan(atan(v w) − k t)/w (C = 0: v − f t/m); if v2 is reached before t_c the
      closed form finishes the stop, else the car is at v_c = v(t_c − t) and has covered the
      closed-form distance from v to v_c, m/(2C) ln[(f + C v²)/(f + C v_c²)].

    Each surface counts with its ``peak_mu`` (the largest μ over slip and speed), so the result
    stays a lower bound for speed-dependent models too.

    Parameters
    ----------
    road : Road
        The plant's road (:mod:`plant.road`), in either basis.
    vehicle : VehicleParams
        Mass, drag, gravity.
    v1_m_s, v2_m_s : float
        Start and end speeds [m/s], v1 ≥ v2 ≥ 0.

    Returns
    -------
    float
        Distance [m]; equal to :func:`min_stopping_distance_m` on a one-surface road.
    """
    v, v2 = _check_speeds(v1_m_s, v2_m_s)
    starts = road.starts
    s = t = 0.0
    for i, (_, model) in enumerate(road.segments):
        mu = require_positive("peak_mu", model.peak_mu)
        end = starts[i + 1] if i + 1 < len(starts) else math.inf
        rest = min_stopping_distance_m(mu, vehicle, v, v2)
        if road.basis == "distance":
            if s + rest <= end:
                return s + rest
            v_next = max(_speed_after_distance_m_s(mu, vehicle, v, end - s), v2)
            s = end
        else:
            if t + _peak_braking_time_s(mu, vehicle, v, v2) <= end:
                return s + rest
            v_next = max(_speed_after_time_m_s(mu, vehicle, v, end - t), v2)
            s += min_stopping_distance_m(mu, vehicle, v, v_next)
            t = end
        v = v_next
    raise AssertionError("unreachable: the last segment of a road never ends")


def road_actuator_limited_stopping_distance_m(
    road: Road,
    vehicle: VehicleParams,
    actuator: ActuatorParams,
    v1_m_s: float,
    v2_m_s: float,
    step_s: float = 1e-4,
) -> float:
    """:func:`actuator_limited_stopping_distance_m` on a piecewise road.

    The road force is bounded by F ≤ min(μ_peak(t or s) m g, Tmax (1 − e^(−t/τ))/r), the
    surface's peak μ taken where the car is (by time or by travelled distance, as the road's
    basis says). The bound holds on either basis: in time the bound is a function of t alone;
    along distance a car slower at every point has spent longer to get there, so its actuator
    bound is at least as high while the surface is the same. The bounding ODE is integrated
    with RK4 (steps of at most ``step_s``; the distance from the same stages), each step
    landing on the actuator kink of the current surface and on the next change of surface (a
    time boundary directly, a distance boundary by bisection on the step length), so no step
    mixes two surfaces; the v2 crossing is located by bisection inside the last step.
    :func:`actuator_limited_stopping_distance_m` is this on a one-surface road.

    Returns
    -------
    float
        Distance [m].
    """
    v1, v2 = _check_speeds(v1_m_s, v2_m_s)
    h_max = require_positive("step_s", step_s)
    m, c, r = vehicle.mass_kg, vehicle.drag_coeff_kg_m, vehicle.wheel_radius_m
    fz = vehicle.normal_force_n
    t_max, tau = actuator.max_torque_nm, actuator.time_constant_s

    def rk4(t: float, v: float, s: float, h: float, f_tyre: float) -> tuple[float, float]:
        def accel(tt: float, vv: float) -> float:
            force = min(f_tyre, t_max * -math.expm1(-tt / tau) / r)
            return -(force + c * vv * vv) / m

        k1 = accel(t, v)
        k2 = accel(t + 0.5 * h, v + 0.5 * h * k1)
        k3 = accel(t + 0.5 * h, v + 0.5 * h * k2)
        k4 = accel(t + h, v + h * k3)
        v_new = v + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        s_new = s + h / 6.0 * (
            v + 2.0 * (v + 0.5 * h * k1) + 2.0 * (v + 0.5 * h * k2) + (v + h * k3)
        )
        return v_new, s_new

    def first_step(
        t: float, v: float, s: float, h: float, f_tyre: float, to_s: float | None
    ) -> float:
        """The shortest step in (0, h] that reaches distance ``to_s`` (None: speed v2)."""
        lo, hi = 0.0, h
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            v_mid, s_mid = rk4(t, v, s, mid, f_tyre)
            if (s_mid >= to_s) if to_s is not None else (v_mid <= v2):
                hi = mid
            else:
                lo = mid
        return hi

    t, v, s = 0.0, v1, 0.0
    while v > v2:
        f_tyre = require_positive("peak_mu", road.friction(t, s).peak_mu) * fz
        ratio = f_tyre * r / t_max
        t_kink = -tau * math.log1p(-ratio) if ratio < 1.0 else math.inf
        h = min(h_max, t_kink - t) if t < t_kink else h_max
        boundary = road.next_change(t, s)
        if road.basis == "time" and boundary is not None:
            h = min(h, boundary - t)
        v_new, s_new = rk4(t, v, s, h, f_tyre)
        if road.basis == "distance" and boundary is not None and s_new > boundary:
            h = first_step(t, v, s, h, f_tyre, boundary)
            v_new, s_new = rk4(t, v, s, h, f_tyre)
        if v_new > v2:
            t, v, s = t + h, v_new, s_new
            continue
        return rk4(t, v, s, first_step(t, v, s, h, f_tyre, None), f_tyre)[1]
    return s
