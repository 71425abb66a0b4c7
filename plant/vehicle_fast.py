"""The quarter car's fast path: RK4 steps on one eq. (6) surface while the wheel rolls.

The reference is :class:`plant.vehicle.QuarterCar`'s general integrator (``_integrate`` →
``_rk4`` → ``_rates`` → :meth:`plant.tyre.PaperFriction.mu`): :func:`rolling_steps` does the
same floating-point operations in the same order, with the four RK4 stages written out, so
it gives the same bits (``tests/plant/test_fast_path.py`` compares the two), for the regime
it covers only: a single eq. (6) surface, v > 0 and ω > 0 at every stage, no event inside
the step. It stays because it pays: ``docs/BENCHMARKS.md``, "Fast paths".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

Vector = tuple[float, float, float, float]
"""(v [m/s], ω [rad/s], Tb [N m], s [m])."""

StepSink = Callable[[float, Vector], None]
"""Called with the time and the state after every step it takes."""


class RollingConstants(NamedTuple):
    """What :func:`rolling_steps` reads, from the car, its surface and its integrator."""

    wheel_radius_m: float
    normal_force_n: float
    bearing_friction_nm_s: float
    wheel_inertia_kg_m2: float
    drag_coeff_kg_m: float
    mass_kg: float
    time_constant_s: float
    mu_numerator: float  # 2 μ0 λ0, the factors of PaperFriction.mu grouped as Python does
    lambda0_squared: float
    stiffness_per_slope: float  # r² Fz / J: the slip stiffness numerator per |μ'|
    max_slope: float
    slip_floor_m_s: float
    stable_hk: float
    max_substeps: int


def rolling_steps(
    constants: RollingConstants,
    x: Vector,
    t: float,
    k: int,
    n: int,
    t0: float,
    until: float,
    span: float,
    target: float,
    stop: float | None,
    sink: StepSink | None,
) -> tuple[Vector, float, int]:
    """Steps ``k``..``n`` of :meth:`plant.vehicle.QuarterCar.advance_target` of ``span``
    from ``t0`` to ``until``, at the target torque ``target``.

    Returns the state and time before the first step it declines (a stage with v ≤ 0 or
    ω ≤ 0, or an event inside the step: lock, standstill, stop speed ``stop``), and that
    step's index, for the general integrator to take; ``n + 1`` once all are done.
    """
    (
        r,
        fz,
        bear,
        inertia,
        drag,
        mass,
        tau,
        num,
        lam0_sq,
        stiff_slope,
        slope,
        floor,
        stable_hk,
        max_substeps,
    ) = constants
    v0, w0, tb0, s0 = x
    while k <= n:
        if not (v0 > 0.0 and w0 > 0.0):
            break
        t_end = until if k == n else t0 + span * k / n
        h = t_end - t
        wheel = r * w0
        den = v0 if v0 > wheel else wheel  # max(v0, r ω, floor), as _rk4
        if den < floor:
            den = floor
        m = 1
        hk = h * stiff_slope * slope / den
        if hk > stable_hk:
            m = min(max_substeps, math.ceil(hk / stable_hk))
        hs = h / m
        half = 0.5 * hs
        v, w, tb, s = v0, w0, tb0, s0
        ok = True
        for i in range(m):
            if i and not (v > 0.0 and w > 0.0):
                ok = False
                break
            # Stage 1 at (v, w, tb).
            wheel = r * w
            den = v if v > wheel else wheel
            if den < floor:
                den = floor
            lam = (v - wheel) / den
            fx = num * lam / (lam0_sq + lam * lam) * fz
            b1 = (r * fx - bear * w - tb) / inertia
            a1 = -(fx + drag * v * v) / mass
            c1 = (target - tb) / tau
            # Stage 2.
            v2 = v + half * a1
            w2 = w + half * b1
            tb2 = tb + half * c1
            if not (v2 > 0.0 and w2 > 0.0):
                ok = False
                break
            wheel = r * w2
            den = v2 if v2 > wheel else wheel
            if den < floor:
                den = floor
            lam = (v2 - wheel) / den
            fx = num * lam / (lam0_sq + lam * lam) * fz
            b2 = (r * fx - bear * w2 - tb2) / inertia
            a2 = -(fx + drag * v2 * v2) / mass
            c2 = (target - tb2) / tau
            # Stage 3.
            v3 = v + half * a2
            w3 = w + half * b2
            tb3 = tb + half * c2
            if not (v3 > 0.0 and w3 > 0.0):
                ok = False
                break
            wheel = r * w3
            den = v3 if v3 > wheel else wheel
            if den < floor:
                den = floor
            lam = (v3 - wheel) / den
            fx = num * lam / (lam0_sq + lam * lam) * fz
            b3 = (r * fx - bear * w3 - tb3) / inertia
            a3 = -(fx + drag * v3 * v3) / mass
            c3 = (target - tb3) / tau
            # Stage 4.
            v4 = v + hs * a3
            w4 = w + hs * b3
            tb4 = tb + hs * c3
            if not (v4 > 0.0 and w4 > 0.0):
                ok = False
                break
            wheel = r * w4
            den = v4 if v4 > wheel else wheel
            if den < floor:
                den = floor
            lam = (v4 - wheel) / den
            fx = num * lam / (lam0_sq + lam * lam) * fz
            b4 = (r * fx - bear * w4 - tb4) / inertia
            a4 = -(fx + drag * v4 * v4) / mass
            c4 = (target - tb4) / tau
            sixth = hs / 6.0
            s += sixth * (v + 2.0 * (v2 + v3) + v4)
            v += sixth * (a1 + 2.0 * (a2 + a3) + a4)
            w += sixth * (b1 + 2.0 * (b2 + b3) + b4)
            tb += sixth * (c1 + 2.0 * (c2 + c3) + c4)
        # The events of _integrate: ω or v crossing 0, v crossing the stop speed.
        if not ok or w < 0.0 or v < 0.0 or (stop is not None and v0 > stop >= v):
            break
        # No event: _integrate takes the trial step as it is, clamping round-off at 0.
        v0 = v if v > 0.0 else 0.0
        w0 = w if w > 0.0 else 0.0
        tb0 = tb if tb > 0.0 else 0.0
        s0 = s
        t = t_end
        if sink is not None:
            sink(t, (v0, w0, tb0, s0))
        k += 1
    return (v0, w0, tb0, s0), t, k
