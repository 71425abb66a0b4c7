"""The ECU's nominal model of the quarter car: its own copy of Table 2, never the plant's.

The feedback linearization of eqs. (12)–(13) needs the vehicle parameters and the friction
curve. A real ECU is calibrated, it cannot look inside the vehicle, so these values are the
ECU's configuration: they may differ from the plant's on purpose (model mismatch studies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from ecu.errors import require_choice, require_within

SlipModel = Literal["corrected", "printed"]

PLAUSIBLE_RANGES: dict[str, tuple[float, float]] = {
    "mass_kg": (1.0, 1e5),
    "wheel_inertia_kg_m2": (1e-3, 1e3),
    "wheel_radius_m": (0.01, 10.0),
    "drag_coeff_kg_m": (0.0, 1e3),
    "bearing_friction_nm_s": (0.0, 1e3),
    "gravity_m_s2": (0.1, 100.0),
    "gain_nm_per_bar": (1e-3, 1e4),
    "max_torque_nm": (1e-3, 1e6),
    "mu0": (0.0, 10.0),
    "lambda0": (1e-3, 1.0),
}
"""The closed range of each numeric field of :class:`NominalModel` (SI units, as the field).

Physical plausibility with orders of magnitude to spare: a quarter of anything from a scooter
to a loaded truck, on any planet one brakes on, λ0 a slip. Finite and positive is not enough
(r = 1e300 m is finite and r² overflows). Within these ranges every term of eqs. (6) and
(12) is finite (below 1e16) and ``g`` non-zero for any slip and any speeds the wire carries
(v of at least 0.01 m/s, its quantum, ω up to 1e6 rad/s), and λ0² does not underflow to 0
(μ(0) = 0/0).
"""


@dataclass(frozen=True, slots=True)
class NominalModel:
    """Nominal vehicle, tyre and actuator parameters of the ECU (Table 2, docs/ERRATA.md).

    Each numeric field must lie in its :data:`PLAUSIBLE_RANGES` entry.

    Parameters
    ----------
    mass_kg, wheel_inertia_kg_m2, wheel_radius_m, drag_coeff_kg_m, bearing_friction_nm_s,
    gravity_m_s2
        m, J, r, C, B, g of Table 2.
    gain_nm_per_bar
        kb, the brake gain the ECU compensates: Pb = Tb*/kb (ERRATA, eqs. 1 and 3).
    max_torque_nm
        Upper clip of the torque command (the paper's 1200 Nm).
    mu0, lambda0
        Peak friction coefficient and optimal slip of the friction model, eq. (6) corrected.
    slip_model
        ``"corrected"``: slip dynamics derived from eq. (4) with eqs. (1)–(2) (ERRATA);
        ``"printed"``: eq. (12) exactly as printed, to study what building the FBL on it does.
    """

    mass_kg: float = 395.0
    wheel_inertia_kg_m2: float = 1.6
    wheel_radius_m: float = 0.3
    drag_coeff_kg_m: float = 0.856
    bearing_friction_nm_s: float = 0.08
    gravity_m_s2: float = 9.81
    gain_nm_per_bar: float = 10.0
    max_torque_nm: float = 1200.0
    mu0: float = 0.85
    lambda0: float = 0.2
    slip_model: SlipModel = "corrected"

    def __post_init__(self) -> None:
        require_within(self, PLAUSIBLE_RANGES)
        require_choice(self, "slip_model", get_args(SlipModel))

    @property
    def normal_force_n(self) -> float:
        """Fz = m·g (quarter car, no load transfer)."""
        return self.mass_kg * self.gravity_m_s2

    @property
    def max_pressure_bar(self) -> float:
        """The pressure that gives the torque limit: 1200 Nm / kb."""
        return self.max_torque_nm / self.gain_nm_per_bar

    def mu(self, slip: float) -> float:
        """Friction coefficient, eq. (6) corrected: μ = 2μ0·λ0·λ / (λ0² + λ²)."""
        return 2.0 * self.mu0 * self.lambda0 * slip / (self.lambda0**2 + slip**2)

    def friction_force_n(self, slip: float) -> float:
        """Nominal longitudinal tyre force μ(λ)·Fz in N (eq. 6 with the nominal μ0, λ0)."""
        return self.mu(slip) * self.normal_force_n

    def slip(self, speed_m_s: float, wheel_speed_rad_s: float) -> float:
        """Braking slip λ = (v − rω)/v (eq. 4), made total for any input.

        v ≤ 0 (or not finite) leaves λ undefined: report 0 (no slip to control; the
        controllers hand back to the driver far above v = 0 anyway). The result is clipped
        to [0, 1]: a wheel faster than the vehicle (rω > v) is treated as free rolling, and a
        negative wheel speed as a locked wheel. Never NaN.
        """
        if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
            return 0.0
        if not math.isfinite(wheel_speed_rad_s):
            return 0.0
        raw = (speed_m_s - self.wheel_radius_m * wheel_speed_rad_s) / speed_m_s
        return min(max(raw, 0.0), 1.0)

    def drift(
        self, slip: float, speed_m_s: float, wheel_speed_rad_s: float, friction_force_n: float
    ) -> float:
        """The drift term f of the slip dynamics dλ/dt = f + g·Tb, in 1/s.

        Corrected (ERRATA, from eq. 4 with eqs. 1–2)::

            f = −(1/v)[(1−λ)/m + r²/J]·μFz − (1−λ)·C·v/m + r·B·ω/(J·v)

        As printed, eq. (12): f = −(1/v)(ω/(m·v) + r²/J)·μFz.

        Parameters
        ----------
        slip
            λ (ratio).
        speed_m_s
            v, vehicle speed; must be positive (the caller guards small speeds).
        wheel_speed_rad_s
            ω, wheel angular speed.
        friction_force_n
            μFz: nominal μ(λ)·Fz, or an estimate (see :mod:`ecu.estimation`).
        """
        m, J, r = self.mass_kg, self.wheel_inertia_kg_m2, self.wheel_radius_m
        v, w = speed_m_s, wheel_speed_rad_s
        if self.slip_model == "printed":
            return -(1.0 / v) * (w / (m * v) + r**2 / J) * friction_force_n
        return (
            -(1.0 / v) * ((1.0 - slip) / m + r**2 / J) * friction_force_n
            - (1.0 - slip) * self.drag_coeff_kg_m * v / m
            + r * self.bearing_friction_nm_s * w / (J * v)
        )

    def input_gain(self, speed_m_s: float) -> float:
        """The input gain g = r/(J·v) of the slip dynamics (eq. 12), in 1/(N·m·s)."""
        return self.wheel_radius_m / (self.wheel_inertia_kg_m2 * speed_m_s)
