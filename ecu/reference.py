"""The slip reference model of eq. (24), discretised exactly for the ECU's step.

Eq. (24): dλd/dt + a·λd = a·λc with a = 10 s⁻¹, λc = 0.18 and λd(0) = 0. Between two control
steps the command λc is constant, so the zero-order-hold solution is exact:
λd(t + dt) = λc + (λd(t) − λc)·exp(−a·dt), whatever dt is (1 ms or 20 ms give the same samples
of the same curve, which a forward-Euler update would not).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ecu.errors import require, require_positive


@dataclass(frozen=True, slots=True)
class ReferenceModel:
    """First-order slip reference, eq. (24). The state is λd itself (a float).

    Parameters
    ----------
    command_slip
        λc, the slip command (paper: 0.18).
    bandwidth_rad_s
        a, the reference model's pole (paper: 10 s⁻¹).
    """

    command_slip: float = 0.18
    bandwidth_rad_s: float = 10.0

    def __post_init__(self) -> None:
        require(0.0 <= self.command_slip < 1.0, "command_slip must lie in [0, 1)")
        require_positive(self, ("bandwidth_rad_s",))

    def initial_state(self) -> float:
        """λd(0) = 0: the reference starts from free rolling (eq. 24's initial condition)."""
        return 0.0

    def rate(self, lambda_d: float) -> float:
        """dλd/dt = a·(λc − λd), eq. (24): the feed-forward of the FBL's virtual input (16)."""
        return self.bandwidth_rad_s * (self.command_slip - lambda_d)

    def step(self, lambda_d: float, dt_s: float) -> float:
        """Advance λd by ``dt_s`` with the exact (zero-order-hold) solution of eq. (24).

        Parameters
        ----------
        lambda_d
            λd at the start of the step.
        dt_s
            Step length in seconds (positive).

        Returns
        -------
        float
            λd at the end of the step.
        """
        # require(isfinite(dt) and dt > 0), with the call only on failure: once per step.
        if not 0.0 < dt_s < math.inf:
            require(False, "dt_s must be positive and finite")
        decay = math.exp(-self.bandwidth_rad_s * dt_s)
        return self.command_slip + (lambda_d - self.command_slip) * decay

    def closed_form(self, t_s: float) -> float:
        """λd(t) = λc·(1 − exp(−a·t)) from λd(0) = 0: the continuous solution of eq. (24)."""
        return self.command_slip * (1.0 - math.exp(-self.bandwidth_rad_s * max(t_s, 0.0)))
