"""Feedback linearization (eqs. 13, 15, 16) and the hybrid FBL+PID (eq. 23, ERRATA readings).

FBL: with the slip dynamics dλ/dt = f + g·Tb (eq. 12, corrected in docs/ERRATA.md), the torque
Tb* = (ν − f)/g (eq. 13) with ν = dλd/dt − κ·e (eq. 16), e = λ − λd (eq. 15) gives
de/dt + κ·e = 0 (eq. 17) when the model is exact and the torque acts at once.

FBL+PID, eq. (23) combined in one of the three readings of Figure 3 (ERRATA.md):

- ``"torque"`` (a, default): Tb* = (ν − f)/g − U, U = C(s)·e in Nm (Kp in Nm per unit slip);
- ``"virtual"`` (b): ν = dλd/dt − U, the PID replaces κ·e;
- ``"both"`` (c): ν = dλd/dt − κ·e − U.

The torque is clipped to [0, limit] (1200 Nm, and the driver's demand, see :mod:`gate`), then
Pb = Tb*/kb. Friction knowledge, ``friction``: ``"nominal"`` uses μ(λ)·Fz of the ECU's model
(the paper's assumption), ``"estimated"`` the force estimated from the vehicle deceleration
(:mod:`ecu.estimation`), to study model mismatch such as a dry-to-ice jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal, NamedTuple, get_args

from ecu.control.gate import (
    Gate,
    clip,
    passive_command,
    require_dt,
    sanitise,
    torque_command,
)
from ecu.control.pid import LeadLagPid, PidState
from ecu.control.types import Command, Measurement
from ecu.errors import require, require_choice, require_non_negative, require_positive
from ecu.estimation import EstimatorState, FrictionEstimator, estimate
from ecu.model import NominalModel
from ecu.reference import ReferenceModel

Friction = Literal["nominal", "estimated"]
Structure = Literal["torque", "virtual", "both"]
AntiWindup = Literal["none", "clamping", "back_calculation"]


@dataclass(frozen=True, slots=True)
class FblState:
    """Reference λd, hand-back latch, friction-estimator state and PID state (FBL+PID only)."""

    lambda_d: float = 0.0
    handed_back: bool = False
    estimator: EstimatorState = field(default_factory=EstimatorState)
    pid: PidState = field(default_factory=PidState)


class _Linearised(NamedTuple):
    """The pieces of eq. (13)–(16) for one sample, and the state parts of the next one."""

    slip: float
    error: float
    lambda_d_rate: float
    drift: float
    gain: float
    limit_nm: float
    # λd after this step, the hand-back latch and the estimator: the next FblState but its PID.
    lambda_d: float
    handed_back: bool
    estimator: EstimatorState


#: ``begin_step``'s hand-over to ``end_step``: the next state.
PendingState = FblState


@dataclass(frozen=True, slots=True)
class FblController:
    """FBL slip controller, eqs. (13) and (16).

    Parameters
    ----------
    model
        The ECU's nominal model (Table 2, friction μ0/λ0, ``slip_model`` corrected/printed).
    gate
        Pedal, hand-back and driver-cap rules.
    reference
        Eq. (24).
    kappa_per_s
        κ of eq. (16), the error decay rate (default 50 s⁻¹, ERRATA).
    friction
        ``"nominal"`` (default) or ``"estimated"``.
    estimator_time_constant_s
        Low-pass time constant of the friction estimator.
    """

    model: NominalModel = field(default_factory=NominalModel)
    gate: Gate = field(default_factory=Gate)
    reference: ReferenceModel = field(default_factory=ReferenceModel)
    kappa_per_s: float = 50.0
    friction: Friction = "nominal"
    estimator_time_constant_s: float = 0.05

    def __post_init__(self) -> None:
        require_non_negative(self, ("kappa_per_s",))
        require_choice(self, "friction", get_args(Friction))
        FrictionEstimator(self.model, self.estimator_time_constant_s)  # validates the constant

    def initial_state(self) -> FblState:
        """Rolling, not braking: λd = 0, no hand-back, estimator and PID at rest."""
        return FblState()

    def _front(
        self, state: FblState, measurement: Measurement, dt_s: float
    ) -> tuple[FblState, Command] | _Linearised:
        # Shared by FBL and FBL+PID: gate, estimator, and the linearisation terms (eqs. 13-16),
        # or, when the slip controller does not act, the next state and the passive command.
        require_dt(dt_s)
        inputs = sanitise(measurement)
        model = self.model
        v, w = inputs.vehicle_speed_m_s, inputs.wheel_speed_rad_s
        # FrictionEstimator.step() without building one per sample (__post_init__ validated it).
        est = estimate(model, self.estimator_time_constant_s, state.estimator, v, dt_s)
        slip = model.slip(v, w)
        gate = self.gate
        mode, latched = gate.mode(inputs, state.handed_back)
        reference = self.reference
        if mode != "abs":
            rest = FblState(reference.initial_state(), latched, est, PidState())
            return rest, passive_command(mode, inputs, model, slip)
        lambda_d = state.lambda_d
        force = est.force_n if self.friction == "estimated" else model.friction_force_n(slip)
        return _Linearised(
            slip,
            slip - lambda_d,
            reference.rate(lambda_d),
            model.drift(slip, v, w, force),
            model.input_gain(v),
            gate.torque_limit_nm(inputs, model),
            reference.step(lambda_d, dt_s),
            latched,
            est,
        )

    @staticmethod
    def _next_state(state: FblState, lin: _Linearised, pid: PidState) -> FblState:
        if type(state) is FblState:  # the constructor: dataclasses.replace() costs 3x more
            return FblState(lin.lambda_d, lin.handed_back, lin.estimator, pid)
        return replace(
            state, lambda_d=lin.lambda_d, estimator=lin.estimator, handed_back=lin.handed_back,
            pid=pid,
        )  # fmt: skip

    def step(
        self, state: FblState, measurement: Measurement, dt_s: float
    ) -> tuple[FblState, Command]:
        """One sample: the gate and the linearisation terms, then, while the slip controller
        acts, the torque law of :meth:`_control`."""
        lin = self._front(state, measurement, dt_s)
        if not isinstance(lin, _Linearised):
            return lin
        return self._control(state, lin, dt_s)

    def _control(self, state: FblState, lin: _Linearised, dt_s: float) -> tuple[FblState, Command]:
        """FBL: Tb* = (ν − f)/g, ν = dλd/dt − κ·e, clipped, Pb = Tb*/kb."""
        nu = lin.lambda_d_rate - self.kappa_per_s * lin.error
        torque = clip((nu - lin.drift) / lin.gain, 0.0, lin.limit_nm)
        return self._next_state(state, lin, state.pid), torque_command(torque, self.model, lin.slip)


@dataclass(frozen=True, slots=True)
class FblPidController(FblController):
    """Hybrid FBL+PID, eq. (23) in structure (a), (b) or (c) of docs/ERRATA.md.

    Parameters
    ----------
    pid
        The discrete eq. (23) (Table 1 gains, backward Euler by default).
    structure
        ``"torque"`` (a, default), ``"virtual"`` (b) or ``"both"`` (c).
    anti_windup
        ``"none"`` (default, as in the paper), ``"clamping"`` (conditional integration: the
        integral is frozen while the torque is saturated and integrating would push it
        further) or ``"back_calculation"`` (the integral bleeds by the saturation excess with
        time constant ``tracking_time_s``).
    tracking_time_s
        Back-calculation time constant Tt; None means Ti.
    loop_gain_s
        Speed-scheduled Kp of structure (a), as the PI baseline schedules its own: None
        (default) keeps the PID's fixed ``kp`` in Nm; a value L [1/s] makes the effective gain
        Kp(v) = L·J·v/r = L/g(v) (g of eq. 12), so the loop gain Kp·g = L at every speed
        instead of growing twentyfold as the car slows from 80 to 4 km/h. Table 1's
        Kp = 1487 Nm is L = Kp·r/(J·v) = 12.5 s⁻¹ at 80 km/h. The PID's integral and lead
        states are those of the fixed-gain PID; only the output scales (U·L/(g·kp)), so
        anti-windup acts as without scheduling. Structure (a) scheduled so is structure (c)
        with ``kp`` = L (there U enters as −U/g): the same torque, by another name.
    """

    pid: LeadLagPid = field(default_factory=LeadLagPid)
    structure: Structure = "torque"
    anti_windup: AntiWindup = "none"
    tracking_time_s: float | None = None
    loop_gain_s: float | None = None

    def __post_init__(self) -> None:
        FblController.__post_init__(self)
        require_choice(self, "structure", get_args(Structure))
        require_choice(self, "anti_windup", get_args(AntiWindup))
        if self.tracking_time_s is not None:
            require_positive(self, ("tracking_time_s",))
        if self.loop_gain_s is not None:
            require(
                math.isfinite(self.loop_gain_s) and self.loop_gain_s > 0.0,
                "loop_gain_s must be None or positive",
            )
            require(self.structure == "torque", "loop_gain_s schedules structure (a) only")
            require(self.pid.kp != 0.0, "loop_gain_s needs a non-zero pid kp (its scale)")

    def _affine(self, lin: _Linearised) -> tuple[float, float]:
        # Tb* = offset + slope·U: how the PID output U enters the torque in each structure.
        if self.structure == "torque":
            nu = lin.lambda_d_rate - self.kappa_per_s * lin.error
            if self.loop_gain_s is not None:
                # Kp(v) = L/g(v): U (computed with the PID's kp) rescaled to that gain.
                return (nu - lin.drift) / lin.gain, -self.loop_gain_s / (lin.gain * self.pid.kp)
            return (nu - lin.drift) / lin.gain, -1.0
        kappa = self.kappa_per_s if self.structure == "both" else 0.0
        nu = lin.lambda_d_rate - kappa * lin.error
        return (nu - lin.drift) / lin.gain, -1.0 / lin.gain

    def begin_step(
        self, state: FblState, measurement: Measurement, dt_s: float
    ) -> tuple[Command, PendingState]:
        """:meth:`step` in two halves: the command now, the next state from :meth:`end_step`.

        ``end_step(pending)`` must be called, once, before the next sample; together they
        give exactly what :meth:`step` gives. This controller computes both in one pass (the
        readable path is the only one), so ``pending`` is the next state itself; the split
        is the ECU node's protocol for controllers that can defer work past the command.
        """
        next_state, command = self.step(state, measurement, dt_s)
        return command, next_state

    def end_step(self, pending: PendingState) -> FblState:
        """The state after the sample :meth:`begin_step` began (see there)."""
        return pending

    def _control(self, state: FblState, lin: _Linearised, dt_s: float) -> tuple[FblState, Command]:
        """FBL+PID (eqs. 13, 16, 23): the chosen structure, clipped, with the chosen
        anti-windup."""
        offset, slope = self._affine(lin)
        u, pid_state = self.pid.step(state.pid, lin.error, dt_s)
        wanted = offset + slope * u
        if self.anti_windup == "clamping" and not 0.0 <= wanted <= lin.limit_nm:
            u_frozen, frozen = self.pid.step(state.pid, lin.error, dt_s, integrate=False)
            held = offset + slope * u_frozen
            # Freeze only if integrating drives the torque further into saturation.
            if (wanted > lin.limit_nm and wanted > held) or (wanted < 0.0 and wanted < held):
                u, pid_state, wanted = u_frozen, frozen, held
        torque = clip(wanted, 0.0, lin.limit_nm)
        if self.anti_windup == "back_calculation" and math.isfinite(wanted):
            tracking = self.pid.ti_s if self.tracking_time_s is None else self.tracking_time_s
            pid_state = self.pid.back_calculate(
                pid_state, (torque - wanted) / slope, dt_s, tracking
            )
        return self._next_state(state, lin, pid_state), torque_command(torque, self.model, lin.slip)
