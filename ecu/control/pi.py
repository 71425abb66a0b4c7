"""Baseline: a plain PI slip controller, optionally around a static feed-forward torque.

Tb* = T_ff − Kp·(e + (1/Ti)·∫e dt), e = λ − λd (eq. 15) with λd from eq. (24), so it tracks
the same reference as the FBL. ``feedforward="static"`` (default) adds T_ff = r·μ(λd)·Fz, the
torque that balances the nominal tyre force at the reference slip (the wheel-inertia and
bearing terms are left to the integrator); ``"none"`` leaves everything to the PI. The integral
is backward Euler, kept in Nm, with conditional-integration anti-windup by default.

Gain choice. The slip dynamics dλ/dt = f + g·Tb have the input gain g = r/(J·v) (eq. 12), which
grows 20-fold from 80 to 4 km/h, and the brake reaches the wheel through the actuator lag τ
(0.3 s for Table 2). A fixed Kp tuned at speed is unstable behind that lag at low speed (the fixed
``kp_nm`` = 1500 Nm gives Kp·g ≈ 13 s⁻¹ at 80 km/h and ≈ 250 s⁻¹ at 4 km/h: the wheel locks). By
default Kp is therefore scheduled on the measured vehicle speed, Kp(v) = ``loop_gain_s``/g(v),
so the loop gain Kp·g is 2 s⁻¹ at every speed: a crossover near 2 rad/s, below the slow
actuator's corner 1/τ ≈ 3.3 rad/s, and far below the Nyquist rate of a 20 ms sample, which
leaves phase margin for the lag. ``ti_s`` = 1 s puts the PI zero at 1 rad/s, under the
crossover, so the integrator (which only trims the feed-forward) adds little phase lag. The
same gains then serve the fast actuator (τ = 0.03 s) with more margin than it needs;
``make_controller("pi", calibration="fast")`` takes the gains searched for it
(:mod:`ecu.control.calibration`). ``loop_gain_s=None`` restores a fixed ``kp_nm``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, get_args

from ecu.control.gate import Gate, clip, passive_command, require_dt, sanitise, torque_command
from ecu.control.types import Command, Measurement
from ecu.errors import require, require_choice, require_non_negative, require_positive
from ecu.model import NominalModel
from ecu.reference import ReferenceModel

Feedforward = Literal["static", "none"]
PiAntiWindup = Literal["none", "clamping"]


@dataclass(frozen=True, slots=True)
class PiState:
    """Reference λd, hand-back latch and the integral term (Nm)."""

    lambda_d: float = 0.0
    handed_back: bool = False
    integral: float = 0.0


@dataclass(frozen=True, slots=True)
class PiController:
    """PI slip controller (baseline).

    Parameters
    ----------
    kp_nm
        Fixed proportional gain, Nm per unit slip (used only with ``loop_gain_s=None``).
    ti_s
        Integral time.
    loop_gain_s
        Scheduled gain: Kp(v) = loop_gain_s·J·v/r, i.e. Kp·g = loop_gain_s [1/s]; None for a
        fixed ``kp_nm``.
    feedforward
        ``"static"`` (T_ff = r·μ(λd)·Fz, nominal) or ``"none"``.
    anti_windup
        ``"clamping"`` (default) or ``"none"``.
    """

    model: NominalModel = field(default_factory=NominalModel)
    gate: Gate = field(default_factory=Gate)
    reference: ReferenceModel = field(default_factory=ReferenceModel)
    kp_nm: float = 1500.0
    ti_s: float = 1.0
    feedforward: Feedforward = "static"
    anti_windup: PiAntiWindup = "clamping"
    loop_gain_s: float | None = 2.0

    def __post_init__(self) -> None:
        require_non_negative(self, ("kp_nm",))
        require_positive(self, ("ti_s",))
        require_choice(self, "feedforward", get_args(Feedforward))
        require_choice(self, "anti_windup", get_args(PiAntiWindup))
        require(
            self.loop_gain_s is None or (math.isfinite(self.loop_gain_s) and self.loop_gain_s >= 0),
            "loop_gain_s must be None or >= 0",
        )

    def _kp_nm(self, speed_m_s: float) -> float:
        """Kp(v): fixed, or scheduled so that Kp·g(v) = ``loop_gain_s`` (g = r/(J·v), eq. 12)."""
        if self.loop_gain_s is None:
            return self.kp_nm
        return self.loop_gain_s / self.model.input_gain(speed_m_s)

    def initial_state(self) -> PiState:
        """Rolling, not braking."""
        return PiState()

    def step(
        self, state: PiState, measurement: Measurement, dt_s: float
    ) -> tuple[PiState, Command]:
        """One PI sample."""
        require_dt(dt_s)
        inputs = sanitise(measurement)
        slip = self.model.slip(inputs.vehicle_speed_m_s, inputs.wheel_speed_rad_s)
        mode, latched = self.gate.mode(inputs, state.handed_back)
        if mode != "abs":
            return PiState(0.0, latched), passive_command(mode, inputs, self.model, slip)
        error = slip - state.lambda_d
        feedforward = 0.0
        if self.feedforward == "static":
            feedforward = self.model.wheel_radius_m * self.model.friction_force_n(state.lambda_d)
        limit = self.gate.torque_limit_nm(inputs, self.model)
        kp = self._kp_nm(inputs.vehicle_speed_m_s)
        # The integral is kept in Nm so that a gain changing with speed does not bump it.
        integral = state.integral + kp * dt_s * error / self.ti_s
        wanted = feedforward - kp * error - integral
        # Conditional integration: do not integrate when that deepens the saturation.
        if self.anti_windup == "clamping" and (
            (wanted > limit and error < 0.0) or (wanted < 0.0 and error > 0.0)
        ):
            integral = state.integral
            wanted = feedforward - kp * error - integral
        torque = clip(wanted, 0.0, limit)
        new_state = PiState(self.reference.step(state.lambda_d, dt_s), latched, integral)
        return new_state, torque_command(torque, self.model, slip)
