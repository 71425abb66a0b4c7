"""When the slip controller may act: pedal, low-speed hand-back, and the driver-demand cap.

Shared by every controller so that they differ only in their control law:

- a driver pressure at or below ``pedal_threshold_bar`` (pedal released) means no braking:
  pressure 0, controller state reset;
- below ``handback_speed_m_s`` (4 km/h, as in the paper) ABS hands back to the driver's demand,
  and stays handed back until the pedal is released or the speed rises above
  ``rearm_speed_m_s`` (hysteresis: a speed signal dithering at 4 km/h must not toggle ABS);
- with ``cap_to_driver`` (default) the slip controller never commands more torque than the
  driver's pressure would give: a production ABS can only reduce the driver's pressure. The
  paper's study commands up to 1200 Nm; give a driver pressure ≥ 1200 Nm / kb (a panic stop,
  120 bar at kb = 10 Nm/bar) to reproduce it, or set ``cap_to_driver=False``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from ecu.control.types import Command, Measurement
from ecu.errors import require
from ecu.model import NominalModel

Mode = Literal["released", "driver", "abs"]


@dataclass(frozen=True, slots=True)
class Inputs:
    """A measurement made safe: finite, non-negative speeds and pressure."""

    wheel_speed_rad_s: float
    vehicle_speed_m_s: float
    driver_pressure_bar: float


PLAUSIBLE_LIMIT = 1.0e6
"""Any speed or pressure is capped here: far above anything on the wire, and it keeps v², ω/dt
and the FBL's v·f finite, so no arithmetic downstream can overflow into inf − inf = NaN."""


def _finite_non_negative(value: float) -> float:
    # A measurement is never an exception: NaN, ±inf and negative values read as 0.
    if not (math.isfinite(value) and value > 0.0):
        return 0.0
    return min(value, PLAUSIBLE_LIMIT)


def sanitise(measurement: Measurement) -> Inputs:
    """Map any measurement (NaN, inf, negative, absurd) onto finite inputs in [0, 1e6]."""
    return Inputs(
        _finite_non_negative(measurement.wheel_speed_rad_s),
        _finite_non_negative(measurement.vehicle_speed_m_s),
        _finite_non_negative(measurement.driver_pressure_bar),
    )


@dataclass(frozen=True, slots=True)
class Gate:
    """Activation rules common to all controllers (see the module docstring).

    Parameters
    ----------
    handback_speed_m_s
        Below this vehicle speed ABS hands back to the driver (default 4 km/h).
    rearm_speed_m_s
        After a hand-back, ABS re-arms above this speed (default 8 km/h).
    pedal_threshold_bar
        Driver pressures at or below this mean the pedal is released.
    cap_to_driver
        Never command more than the driver's demand (realistic ABS; default True).
    """

    handback_speed_m_s: float = 4.0 / 3.6
    rearm_speed_m_s: float = 8.0 / 3.6
    pedal_threshold_bar: float = 0.1
    cap_to_driver: bool = True

    def __post_init__(self) -> None:
        require(
            math.isfinite(self.handback_speed_m_s) and self.handback_speed_m_s > 0.0,
            "handback_speed_m_s must be positive (slip is undefined at v = 0)",
        )
        require(
            math.isfinite(self.rearm_speed_m_s) and self.rearm_speed_m_s >= self.handback_speed_m_s,
            "rearm_speed_m_s must be at least handback_speed_m_s",
        )
        require(
            math.isfinite(self.pedal_threshold_bar) and self.pedal_threshold_bar >= 0.0,
            "pedal_threshold_bar must be non-negative",
        )

    def mode(self, inputs: Inputs, handed_back: bool) -> tuple[Mode, bool]:
        """Decide who sets the pressure this step.

        Returns
        -------
        tuple
            The mode and the new hand-back latch.
        """
        if inputs.driver_pressure_bar <= self.pedal_threshold_bar:
            return "released", False
        v = inputs.vehicle_speed_m_s
        latched = (handed_back and v <= self.rearm_speed_m_s) or v < self.handback_speed_m_s
        return ("driver" if latched else "abs"), latched

    def torque_limit_nm(self, inputs: Inputs, model: NominalModel) -> float:
        """Upper clip of the torque command: 1200 Nm, and the driver's demand if capped."""
        if self.cap_to_driver:
            return min(model.max_torque_nm, model.gain_nm_per_bar * inputs.driver_pressure_bar)
        return model.max_torque_nm


def passive_command(mode: Mode, inputs: Inputs, model: NominalModel, slip: float) -> Command:
    """The command when the slip controller is not acting: nothing, or the driver's demand."""
    pressure = inputs.driver_pressure_bar if mode == "driver" else 0.0
    return Command(pressure, pressure * model.gain_nm_per_bar, False, slip)


def torque_command(torque_nm: float, model: NominalModel, slip: float) -> Command:
    """An ABS command for an already clipped torque: Pb = Tb*/kb (ERRATA, eqs. 1 and 3)."""
    return Command(torque_nm / model.gain_nm_per_bar, torque_nm, True, slip)


def clip(value: float, low: float, high: float) -> float:
    """Clip to [low, high]; a NaN (which no input should produce) maps to ``low``."""
    if not value >= low:  # also catches NaN
        return low
    return min(value, high)


def require_dt(dt_s: float) -> None:
    """The step is a parameter of the call, not a measurement: a bad one is a caller's bug."""
    require(math.isfinite(dt_s) and dt_s > 0.0, "dt_s must be positive and finite")
