"""The quarter car's fast path: RK4 steps on one eq. (6) surface while the wheel rolls.

The reference is :class:`plant.vehicle.QuarterCar`'s general integrator (``_integrate`` →
``_rk4`` → ``_rates`` → :meth:`plant.tyre.PaperFriction.mu`): :func:`rolling_steps` does the
same floating-point operations in the same order, on one surface's constants
(:meth:`RollingConstants.rates`: no friction-model dispatch, no lock or standstill branches),
so it gives the same bits (``tests/plant/test_fast_path.py`` compares the two), for the
regime it covers only: a single eq. (6) surface, v > 0 and ω > 0 at every stage, no event
inside the step. It stays because it pays: ``docs/BENCHMARKS.md``, "Fast paths".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

Vector = tuple[float, float, float, float]
"""(v [m/s], ω [rad/s], Tb [N m], s [m])."""

StepSink = Callable[[float, Vector], None]
"""Called with the time and the state after every step it takes."""


@dataclass(frozen=True, slots=True)
class RollingConstants:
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

    def rates(self, v: float, w: float, tb: float, target: float) -> tuple[float, float, float]:
        """(v̇, ω̇, Ṫb) at (v, ω, Tb) towards ``target``: ``QuarterCar._rates`` on this
        surface for v > 0 and ω > 0, the same operations in the same order."""
        r = self.wheel_radius_m
        wheel = r * w
        den = v if v > wheel else wheel
        floor = self.slip_floor_m_s
        if den < floor:
            den = floor
        lam = (v - wheel) / den
        fx = self.mu_numerator * lam / (self.lambda0_squared + lam * lam) * self.normal_force_n
        return (
            -(fx + self.drag_coeff_kg_m * v * v) / self.mass_kg,
            (r * fx - self.bearing_friction_nm_s * w - tb) / self.wheel_inertia_kg_m2,
            (target - tb) / self.time_constant_s,
        )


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
    r = constants.wheel_radius_m
    floor = constants.slip_floor_m_s
    stiff_slope = constants.stiffness_per_slope
    slope = constants.max_slope
    stable_hk = constants.stable_hk
    max_substeps = constants.max_substeps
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
            # The four stages of _rk4. The rates hold for v > 0 and ω > 0 only: a stage point
            # outside declines the whole step (nothing of it is kept), checked once all four
            # are evaluated (the rates stay finite there: the slip's denominator is >= floor).
            a1, b1, c1 = constants.rates(v, w, tb, target)
            v2, w2, tb2 = v + half * a1, w + half * b1, tb + half * c1
            a2, b2, c2 = constants.rates(v2, w2, tb2, target)
            v3, w3, tb3 = v + half * a2, w + half * b2, tb + half * c2
            a3, b3, c3 = constants.rates(v3, w3, tb3, target)
            v4, w4, tb4 = v + hs * a3, w + hs * b3, tb + hs * c3
            a4, b4, c4 = constants.rates(v4, w4, tb4, target)
            if not (v2 > 0.0 and w2 > 0.0 and v3 > 0.0 and w3 > 0.0 and v4 > 0.0 and w4 > 0.0):
                ok = False
                break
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
