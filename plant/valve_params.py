"""Hydraulic parameters of one ABS modulator channel: orifice flow, caliper curve, accumulator.

Flow through an open valve is the orifice equation ``Q = Cd·A·√(2Δp/ρ)`` (Merritt, *Hydraulic
Control Systems*, Wiley 1967; Cd ≈ 0.61 for a sharp-edged orifice). The caliper's pressure is
a function fitted to its fluid volume, as brake-system models take it (e.g. Gerdes & Hedrick,
"Brake system modeling for simulation and control", ASME J. Dyn. Syst. Meas. Control 121(3),
1999): here the quadratic ``p = a·V + b·V²`` (clearance taken up, then stiffening). The
numbers are typical of a passenger-car front caliper and ABS valve, not one part's data. The
valves and their logic are :mod:`plant.valves`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from plant.errors import require_non_negative, require_positive

PA_PER_BAR = 1e5
M3_PER_CM3 = 1e-6


def orifice_flow_m3_s(
    discharge_coefficient: float, area_m2: float, delta_p_pa: float, density_kg_m3: float
) -> float:
    """Orifice equation ``Q = Cd·A·√(2|Δp|/ρ)``, signed as Δp [m³/s] (from high to low)."""
    magnitude = discharge_coefficient * area_m2 * math.sqrt(2.0 * abs(delta_p_pa) / density_kg_m3)
    return math.copysign(magnitude, delta_p_pa)


@dataclass(frozen=True, slots=True)
class HydraulicsParams:
    """One wheel's modulator channel; typical figures (module docstring).

    Parameters
    ----------
    density_kg_m3 : float
        Brake fluid density ρ [kg/m³] (DOT 4 about 1050 at 20 °C).
    discharge_coefficient : float
        Orifice discharge coefficient Cd [-] (sharp-edged: 0.61, Merritt).
    inlet_diameter_m, outlet_diameter_m : float
        Orifice diameters of the inlet and outlet valves [m] (the check valve is taken as
        large as the inlet orifice).
    caliper_linear_bar_per_cm3, caliper_quadratic_bar_per_cm6 : float
        Caliper curve ``p = a·V + b·V²`` [bar/cm³, bar/cm⁶] (V in cm³; a > 0).
    accumulator_preload_bar, accumulator_stiffness_bar_per_cm3 : float
        Low-pressure accumulator: ``p_acc = preload + stiffness·V_acc`` [bar, bar/cm³].
    accumulator_capacity_cm3 : float
        Accumulator volume at its stop [cm³]; a full accumulator takes no more fluid.
    pump_flow_cm3_s : float
        Return pump delivery while the accumulator holds fluid [cm³/s].
    dead_time_s : float
        Delay from a coil command to the valve's hydraulic switch [s].
    min_on_time_s : float
        Shortest time a coil stays energised once energised [s].
    deadband_bar : float
        Width of the logic's hold band around the command [bar].
    logic_period_s : float
        Period of the valve logic's own loop [s]: it decides at the multiples of it (in the
        modulator's time), whenever it is stepped. 1 ms: a modulator's valve driver runs on a
        fixed millisecond loop, a third of the dead time and a fifth of the minimum on-time
        (so both are resolved to a third and a fifth), ten times the ECU's 10 ms command period.
    max_substep_s : float
        Longest integration sub-step [s].
    """

    density_kg_m3: float = 1050.0
    discharge_coefficient: float = 0.61
    inlet_diameter_m: float = 0.5e-3
    outlet_diameter_m: float = 0.8e-3
    caliper_linear_bar_per_cm3: float = 10.0
    caliper_quadratic_bar_per_cm6: float = 20.0
    accumulator_preload_bar: float = 1.0
    accumulator_stiffness_bar_per_cm3: float = 2.0
    accumulator_capacity_cm3: float = 2.5
    pump_flow_cm3_s: float = 3.0
    dead_time_s: float = 3e-3
    min_on_time_s: float = 5e-3
    deadband_bar: float = 2.0
    logic_period_s: float = 1e-3
    max_substep_s: float = 2e-4

    def __post_init__(self) -> None:
        for name in (
            "density_kg_m3",
            "discharge_coefficient",
            "inlet_diameter_m",
            "outlet_diameter_m",
            "caliper_linear_bar_per_cm3",
            "accumulator_capacity_cm3",
            "logic_period_s",
            "max_substep_s",
        ):
            require_positive(name, getattr(self, name))
        for name in (
            "caliper_quadratic_bar_per_cm6",
            "accumulator_preload_bar",
            "accumulator_stiffness_bar_per_cm3",
            "pump_flow_cm3_s",
            "dead_time_s",
            "min_on_time_s",
            "deadband_bar",
        ):
            require_non_negative(name, getattr(self, name))

    def orifice_factor(self, diameter_m: float) -> float:
        """``Cd·A·√(2/ρ)`` [m³/s per √Pa]: the flow is this times √Δp."""
        area = math.pi * diameter_m * diameter_m / 4.0
        return orifice_flow_m3_s(self.discharge_coefficient, area, 1.0, self.density_kg_m3)

    def caliper_pressure_bar(self, volume_cm3: float) -> float:
        """Caliper pressure of a fluid volume: ``a·V + b·V²`` [bar]."""
        v = max(volume_cm3, 0.0)
        return self.caliper_linear_bar_per_cm3 * v + self.caliper_quadratic_bar_per_cm6 * v * v

    def caliper_volume_cm3(self, pressure_bar: float) -> float:
        """Inverse of :meth:`caliper_pressure_bar` [cm³] (0 at and below 0 bar)."""
        a, b, p = self.caliper_linear_bar_per_cm3, self.caliper_quadratic_bar_per_cm6, pressure_bar
        if p <= 0.0:
            return 0.0
        return p / a if b == 0.0 else 2.0 * p / (a + math.sqrt(a * a + 4.0 * b * p))

    def caliper_stiffness_pa_m3(self, pressure_bar: float) -> float:
        """dp/dV of the caliper at a pressure [Pa/m³]."""
        v = self.caliper_volume_cm3(pressure_bar)
        slope_bar_cm3 = (
            self.caliper_linear_bar_per_cm3 + 2.0 * self.caliper_quadratic_bar_per_cm6 * v
        )
        return slope_bar_cm3 * PA_PER_BAR / M3_PER_CM3
