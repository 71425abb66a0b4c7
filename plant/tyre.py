"""Tyre-road friction μ(λ, v): the paper's eq. (6) (corrected) and Burckhardt's eq. (5).

Slip λ is the braking slip of eq. (4); a friction model maps it (and the vehicle speed, used only
by Burckhardt's wetness term) to the longitudinal friction coefficient. Both models are odd in
λ: a negative slip (wheel faster than the car) gives a driving force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from plant.errors import ParameterError, range_checked, require_finite, require_positive


class FrictionModel(Protocol):
    """What the quarter car needs from a tyre/road model."""

    def mu(self, slip: float, speed_m_s: float) -> float:
        """Friction coefficient at slip λ (ratio, in [−1, 1]) and vehicle speed v [m/s]."""
        ...

    @property
    def peak_mu(self) -> float:
        """Largest μ over λ ∈ [0, 1] and v ≥ 0: the road's μ0 (closed-form limits use it)."""
        ...

    @property
    def max_slope(self) -> float:
        """An upper bound of |dμ/dλ| (sets the step refinement where the wheel is stiff)."""
        ...


@dataclass(frozen=True, slots=True)
class PaperFriction:
    """Eq. (6) with ERRATA's sign fix: μ = 2 μ0 λ0 λ / (λ0² + λ²).

    The printed denominator λ0² − λ² is singular at λ0; with "+" the peak is exactly μ0 at
    λ = λ0, μ(0) = 0, and μ → 0 as λ → ∞, as the paper's text describes (the static model it
    cites as [32]: Lin & Ting, "Nonlinear control design of anti-lock braking systems with
    assistance of active suspension", IET Control Theory & Applications 1(1), 2007).

    Parameters
    ----------
    mu0 : float
        Peak friction coefficient (dry 0.85, icy 0.2 in the paper).
    lambda0 : float
        Slip of the peak, the "optimal slip" (not given in the paper; ERRATA default 0.2).
    """

    mu0: float
    lambda0: float = 0.2

    def __post_init__(self) -> None:
        require_positive("mu0", self.mu0)
        lam0 = require_positive("lambda0", self.lambda0)
        if lam0 > 1.0:
            raise ParameterError(f"lambda0 must be in (0, 1], got {self.lambda0!r}")

    def mu(self, slip: float, speed_m_s: float) -> float:
        """Eq. (6) corrected; ``speed_m_s`` is unused (the model has no speed dependence)."""
        lam0 = self.lambda0
        return 2.0 * self.mu0 * lam0 * slip / (lam0 * lam0 + slip * slip)

    @property
    def peak_mu(self) -> float:
        """μ0 (attained at λ = λ0)."""
        return self.mu0

    @property
    def max_slope(self) -> float:
        """|dμ/dλ| is largest at λ = 0, where it is 2 μ0/λ0."""
        return 2.0 * self.mu0 / self.lambda0


@dataclass(frozen=True, slots=True)
@range_checked(positive=("c1", "c2"), non_negative=("c3", "c4"))
class Burckhardt:
    """Burckhardt's model, eq. (5): μ = [c1(1 − e^(−c2 λ)) − c3 λ] · e^(−c4 λ v).

    Parameters
    ----------
    c1 : float
        Maximum of the friction curve (without the speed term).
    c2 : float
        Shape of the curve [1].
    c3 : float
        Difference between the maximum and the value at λ = 1.
    c4 : float
        Wetness/speed characteristic [s/m]; the paper gives 0.02 ≤ c4 ≤ 0.04 s/m.

    Notes
    -----
    Coefficient sets of :data:`BURCKHARDT_SURFACES` are the ones published by Burckhardt
    (M. Burckhardt, *Fahrwerktechnik: Radschlupf-Regelsysteme*, Vogel, 1993) as tabulated in
    U. Kiencke and L. Nielsen, *Automotive Control Systems*, Springer, 2000/2005 (Table of
    Burckhardt parameters). The dry-asphalt set (1.2801, 23.99, 0.52) was cross-checked against
    independent public implementations; the others are those of the commonly reproduced
    table.
    """

    c1: float
    c2: float
    c3: float
    c4: float = 0.02

    def mu(self, slip: float, speed_m_s: float) -> float:
        """Eq. (5), extended oddly to λ < 0; speeds below 0 are treated as 0."""
        lam = abs(slip)
        v = speed_m_s if speed_m_s > 0.0 else 0.0
        value = (self.c1 * (1.0 - math.exp(-self.c2 * lam)) - self.c3 * lam) * math.exp(
            -self.c4 * lam * v
        )
        return value if slip >= 0.0 else -value

    @property
    def peak_mu(self) -> float:
        """Maximum over λ ∈ [0, 1] at v = 0 (the speed term only lowers μ).

        dμ/dλ = c1 c2 e^(−c2 λ) − c3 = 0 gives λ* = ln(c1 c2 / c3)/c2, clipped to [0, 1].
        """
        if self.c3 == 0.0:
            lam_star = 1.0
        else:
            ratio = self.c1 * self.c2 / self.c3
            lam_star = min(1.0, max(0.0, math.log(ratio) / self.c2)) if ratio > 1.0 else 0.0
        return self.mu(lam_star, 0.0)

    @property
    def max_slope(self) -> float:
        """Bound of |dμ/dλ|: c1 c2 at λ = 0 dominates, plus c3 and the speed term's share."""
        return self.c1 * self.c2 + self.c3 + self.c1 * self.c4 * 50.0


DRY = PaperFriction(mu0=0.85)
"""Paper's dry road, eq. (6) with μ0 = 0.85, λ0 = 0.2."""

ICY = PaperFriction(mu0=0.2)
"""Paper's icy road, eq. (6) with μ0 = 0.2, λ0 = 0.2."""

BURCKHARDT_SURFACES: dict[str, Burckhardt] = {
    "dry_asphalt": Burckhardt(1.2801, 23.99, 0.52),
    "wet_asphalt": Burckhardt(0.857, 33.822, 0.347),
    "dry_cobblestone": Burckhardt(1.3713, 6.4565, 0.6691),
    "wet_cobblestone": Burckhardt(0.4004, 33.7080, 0.1204),
    "snow": Burckhardt(0.1946, 94.129, 0.0646),
    "ice": Burckhardt(0.05, 306.39, 0.0),
}
"""Burckhardt's published coefficient sets (c1, c2, c3), c4 = 0.02 s/m (see :class:`Burckhardt`)."""


def burckhardt(surface: str, c4: float = 0.02) -> Burckhardt:
    """The Burckhardt model of a named surface (a key of :data:`BURCKHARDT_SURFACES`).

    Raises
    ------
    ParameterError
        For an unknown surface name.
    """
    try:
        base = BURCKHARDT_SURFACES[surface]
    except KeyError:
        known = ", ".join(sorted(BURCKHARDT_SURFACES))
        raise ParameterError(f"unknown surface {surface!r}; known: {known}") from None
    return Burckhardt(base.c1, base.c2, base.c3, require_finite("c4", c4))
