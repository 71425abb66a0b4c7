"""Hydraulic brake actuator: pressure to torque through a first-order lag (paper eq. 3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from plant.errors import InputError, range_checked


@dataclass(frozen=True, slots=True)
@range_checked(positive=("time_constant_s", "gain_nm_per_bar", "max_torque_nm"))
class ActuatorParams:
    """First-order brake actuator, eq. (3): dTb/dt = (kb·Pb − Tb)/τ, with kb·Pb clipped.

    Parameters
    ----------
    time_constant_s : float
        Hydraulic time constant τ [s] (Table 2: 0.3).
    gain_nm_per_bar : float
        Brake gain kb [N m/bar]. The paper's kb = 0.8 has no unit; 10 N m/bar is a realistic
        value (1200 N m at 120 bar) and only Tb = kb·Pb matters once the ECU compensates kb.
    max_torque_nm : float
        Largest brake torque [N m] (paper: 1200). The target kb·Pb is clipped to
        [0, max_torque_nm]; a lag from a clipped target stays inside the same interval.
    """

    time_constant_s: float = 0.3
    gain_nm_per_bar: float = 10.0
    max_torque_nm: float = 1200.0

    @classmethod
    def table2(cls) -> ActuatorParams:
        """The paper's actuator, τ = 0.3 s (Table 2)."""
        return cls(time_constant_s=0.3)

    @classmethod
    def fast(cls) -> ActuatorParams:
        """A realistic fast hydraulic actuator, τ = 0.03 s (ERRATA: needed for the dry numbers)."""
        return cls(time_constant_s=0.03)

    def target_torque_nm(self, pressure_bar: float) -> float:
        """Steady-state torque kb·Pb for a held pressure, clipped to [0, max_torque_nm] [N m].

        Raises
        ------
        InputError
            If the pressure is negative or not finite (a pressure command is never negative).
        """
        p = float(pressure_bar)
        if not math.isfinite(p) or p < 0.0:
            raise InputError(f"pressure_bar must be finite and >= 0, got {pressure_bar!r}")
        return min(self.gain_nm_per_bar * p, self.max_torque_nm)

    def torque_rate_nm_s(self, torque_nm: float, target_torque_nm: float) -> float:
        """Right-hand side of eq. (3): (target − Tb)/τ [N m/s]."""
        return (target_torque_nm - torque_nm) / self.time_constant_s
