"""The PID of eq. (23) with a lead-lag derivative, discretised for the ECU's step.

Eq. (23): U(s) = Kp·(Ti·s + 1)/(Ti·s) · (Td·s + 1)/(ψ·Td·s + 1) · E(s), Table 1:
Kp = 1487, Ti = 0.1255 s, Td = 0.25 s, ψ = 0.025.

It is realised as a lead-lag W(s) = (Td·s + 1)/(ψ·Td·s + 1)·E(s) followed by a PI,
U = Kp·(W + I) with dI/dt = W/Ti, so the integral is a state of its own (anti-windup acts on it).

Discretisation: **backward Euler by default**, Tustin as an option. The lead-lag pole sits at
1/(ψ·Td) = 160 rad/s; at the 20 ms step p·dt = 3.2 > 2, so Tustin maps it to
z = (1 − p·dt/2)/(1 + p·dt/2) = −0.23, a negative real pole: every error step rings with
alternating sign, which is an artificial chattering of the torque, the very thing the study
measures. Backward Euler maps it to z = 1/(1 + p·dt) = +0.24 (monotone, unconditionally stable)
and lowers the high-frequency gain of the lead (16 instead of 1/ψ = 40 at 20 ms), which amplifies
the wheel-speed quantisation less. Its cost is an O(dt) phase error, negligible at 1 ms. Both
converge to eq. (23) as dt → 0 (tested against the continuous step response).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from ecu.errors import require_choice, require_non_negative, require_positive

Discretisation = Literal["backward_euler", "tustin"]


@dataclass(frozen=True, slots=True)
class PidState:
    """Integral I (in units of the error), previous error and previous lead-lag output."""

    integral: float = 0.0
    previous_error: float = 0.0
    previous_lead: float = 0.0


@dataclass(frozen=True, slots=True)
class LeadLagPid:
    """Discrete eq. (23). Gains of Table 1 by default.

    Parameters
    ----------
    kp
        Proportional gain (output units per unit error; Nm per unit slip in structure (a)),
        >= 0: with e = λ − λd (eq. 15) a negative gain feeds the error back with the wrong
        sign. 0 is the PID off (its output is 0 at every step).
    ti_s, td_s
        Integral and derivative times, > 0 (Ti divides the integral; Td = 0 would take the
        lead-lag pole 1/(ψ·Td) to infinity).
    psi
        Lead-lag ratio ψ > 0: the derivative filter pole is at 1/(ψ·Td).
    discretisation
        ``"backward_euler"`` (default) or ``"tustin"``; see the module docstring.
    """

    kp: float = 1487.0
    ti_s: float = 0.1255
    td_s: float = 0.25
    psi: float = 0.025
    discretisation: Discretisation = "backward_euler"

    def __post_init__(self) -> None:
        require_non_negative(self, ("kp",))
        require_positive(self, ("ti_s", "td_s", "psi"))
        require_choice(self, "discretisation", get_args(Discretisation))

    def initial_state(self) -> PidState:
        """At rest with zero error, as eq. (23)'s transfer function assumes."""
        return PidState()

    def step(
        self, state: PidState, error: float, dt_s: float, *, integrate: bool = True
    ) -> tuple[float, PidState]:
        """One sample of eq. (23).

        Parameters
        ----------
        state
            The state after the previous sample.
        error
            e = λ − λd (eq. 15), or whatever the caller feeds.
        dt_s
            Step length.
        integrate
            False freezes the integral this step (conditional-integration anti-windup).

        Returns
        -------
        tuple
            U = Kp·(W + I) and the new state.
        """
        # The lead-lag W first (one branch per discretisation, each with its integral).
        td, lag = self.td_s, self.psi * self.td_s
        x0, x1, y1 = error, state.previous_error, state.previous_lead
        integral = state.integral
        if self.discretisation == "tustin":
            # s = (2/dt)(1 − z⁻¹)/(1 + z⁻¹)
            a, b = 2.0 * td / dt_s, 2.0 * lag / dt_s
            lead = ((a + 1.0) * x0 + (1.0 - a) * x1 - (1.0 - b) * y1) / (b + 1.0)
            if integrate:
                integral += dt_s * (lead + y1) / (2.0 * self.ti_s)
        else:
            # s = (1 − z⁻¹)/dt
            a, b = td / dt_s, lag / dt_s
            lead = ((a + 1.0) * x0 - a * x1 + b * y1) / (b + 1.0)
            if integrate:
                integral += dt_s * lead / self.ti_s
        return self.kp * (lead + integral), PidState(integral, error, lead)

    def back_calculate(
        self, state: PidState, excess: float, dt_s: float, tracking_time_s: float
    ) -> PidState:
        """Back-calculation anti-windup: bleed the integral by the saturation excess.

        ``excess`` = achieved output − requested output (zero when not saturated);
        dI = dt/Tt · excess/Kp, so the integral tracks the saturated output with time Tt.
        """
        if self.kp == 0.0:
            return state
        bleed = dt_s / tracking_time_s * excess / self.kp
        return PidState(state.integral + bleed, state.previous_error, state.previous_lead)
