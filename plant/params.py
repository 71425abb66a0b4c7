"""Vehicle parameters of the quarter car (paper Table 2)."""

from __future__ import annotations

from dataclasses import dataclass

from plant.errors import range_checked


@dataclass(frozen=True, slots=True)
@range_checked(
    positive=("mass_kg", "wheel_inertia_kg_m2", "wheel_radius_m", "gravity_m_s2"),
    non_negative=("drag_coeff_kg_m", "bearing_friction_nm_s"),
)
class VehicleParams:
    """Quarter-car parameters; defaults are the paper's Table 2.

    Parameters
    ----------
    mass_kg : float
        Quarter-car mass m [kg] (Table 2: 395).
    wheel_inertia_kg_m2 : float
        Wheel moment of inertia J [kg m²] (Table 2: 1.6).
    wheel_radius_m : float
        Rolling radius r [m] (Table 2: 0.3).
    drag_coeff_kg_m : float
        Aerodynamic drag coefficient C of eq. (2), force C v² [kg/m] (Table 2: 0.856).
    bearing_friction_nm_s : float
        Viscous bearing friction B of eq. (1), torque B ω [N m s/rad] (Table 2: 0.08; the
        paper's unit "N kg m²/s" is garbled, the only consistent one is N m s).
    gravity_m_s2 : float
        Gravitational acceleration g [m/s²] (Table 2: 9.81).
    """

    mass_kg: float = 395.0
    wheel_inertia_kg_m2: float = 1.6
    wheel_radius_m: float = 0.3
    drag_coeff_kg_m: float = 0.856
    bearing_friction_nm_s: float = 0.08
    gravity_m_s2: float = 9.81

    @property
    def normal_force_n(self) -> float:
        """Normal load on the wheel, Fz = m g [N] (no load transfer in a quarter car)."""
        return self.mass_kg * self.gravity_m_s2
