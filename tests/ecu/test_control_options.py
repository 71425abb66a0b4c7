"""The controller options: Tustin against the bilinear transform's exact frequency response,
backward Euler against its own, and the speed-scheduled Kp of FBL+PID (Kp·g constant)."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from ecu.control import Measurement, make_controller
from ecu.control.fbl import FblPidController, FblState
from ecu.control.pid import LeadLagPid
from ecu.errors import EcuError

KP, TI, TD, PSI = 1487.0, 0.1255, 0.25, 0.025


def eq23(s: complex) -> complex:
    """Eq. (23): C(s) = Kp·(Ti·s + 1)/(Ti·s)·(Td·s + 1)/(ψ·Td·s + 1)."""
    return KP * (TI * s + 1) / (TI * s) * (TD * s + 1) / (PSI * TD * s + 1)


def sine_response(pid: LeadLagPid, omega: float, dt: float, n: int) -> tuple[float, float]:
    """Amplitude and phase of the steady output for e_k = sin(ω·k·dt), by projection."""
    state = pid.initial_state()
    k = np.arange(n)
    out = np.empty(n)
    for i in k:
        out[i], state = pid.step(state, math.sin(omega * i * dt), dt)
    # The integrator's response to the start leaves a constant and a decaying transient: fit
    # the last half to a·sin + b·cos + c.
    tail = slice(n // 2, n)
    phase = omega * dt * k[tail]
    basis = np.column_stack([np.sin(phase), np.cos(phase), np.ones(phase.size)])
    (a, b, _), *_ = np.linalg.lstsq(basis, out[tail], rcond=None)
    return math.hypot(a, b), math.atan2(b, a)


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.02])
@pytest.mark.parametrize("omega", [5.0, 40.0, 120.0])
def test_tustin_is_eq23_at_the_prewarped_frequency(dt: float, omega: float) -> None:
    # The bilinear transform s = (2/dt)(z − 1)/(z + 1) maps z = e^{jωdt} to
    # s = j·(2/dt)·tan(ω·dt/2): the discrete gain and phase are eq. (23)'s there, exactly.
    got_gain, got_phase = sine_response(LeadLagPid(discretisation="tustin"), omega, dt, 2000)
    want = eq23(1j * (2.0 / dt) * math.tan(omega * dt / 2.0))
    assert got_gain == pytest.approx(abs(want), rel=1e-6)
    assert got_phase == pytest.approx(cmath.phase(want), abs=1e-6)


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.02])
def test_backward_euler_is_eq23_at_its_own_map(dt: float) -> None:
    # Backward Euler, s = (1 − z⁻¹)/dt: at z = e^{jωdt}, s = (1 − e^{−jωdt})/dt.
    omega = 40.0
    got_gain, got_phase = sine_response(LeadLagPid(), omega, dt, 2000)
    want = eq23((1.0 - cmath.exp(-1j * omega * dt)) / dt)
    assert got_gain == pytest.approx(abs(want), rel=1e-6)
    assert got_phase == pytest.approx(cmath.phase(want), abs=1e-6)


def test_tustin_ramp_matches_the_bilinear_closed_form() -> None:
    # A ramp e_k = k·dt. The lead-lag's ramp response past its transient is
    # W(t) = t + (1 − ψ)·Td (it leads by (1 − ψ)Td); Tustin reproduces it at the samples once
    # the pole's transient ((1 − b)/(1 + b))^k has died (b = 2ψTd/dt). Its integral is the
    # trapezoid of W: ΔI = dt·(W_k + W_{k−1})/(2·Ti), so ΔU/dt = Kp·(1 + W_k/Ti − dt/(2·Ti))
    # exactly, with W_k the lead at the later sample.
    dt, n = 0.01, 400
    pid = LeadLagPid(discretisation="tustin")
    state = pid.initial_state()
    u_prev = 0.0
    for k in range(n):
        u_prev, state = pid.step(state, k * dt, dt)
    lead_prev = (n - 1) * dt + (1 - PSI) * TD
    assert state.previous_lead == pytest.approx(lead_prev, rel=1e-12)
    u, state = pid.step(state, n * dt, dt)
    lead = lead_prev + dt
    assert state.previous_lead == pytest.approx(lead, rel=1e-12)
    assert (u - u_prev) / dt == pytest.approx(KP * (1 + lead / TI - 0.5 * dt / TI), rel=1e-9)


def _measure(slip: float, v: float = 10.0, r: float = 0.3) -> Measurement:
    return Measurement((1 - slip) * v / r, v, 150.0)


@pytest.mark.parametrize("v", [2.0, 10.0, 20.0])
def test_scheduled_kp_is_structure_c_with_kp_equal_to_the_loop_gain(v: float) -> None:
    # (a) with Kp(v) = L/g(v) is eq. (23) entering as −U/g with Kp = L, i.e. structure (c).
    loop_gain = 12.5
    scheduled = make_controller("fblpid", loop_gain_s=loop_gain, cap_to_driver=False)
    both = make_controller("fblpid", structure="both", kp=loop_gain, cap_to_driver=False)
    sa = sb = FblState(lambda_d=0.15)
    for k in range(30):
        meas = _measure(0.15 + 0.01 * math.sin(k), v)
        sa, ca = scheduled.step(sa, meas, 0.01)
        sb, cb = both.step(sb, meas, 0.01)
        assert ca.torque_nm == pytest.approx(cb.torque_nm, rel=1e-9, abs=1e-9)


def test_scheduled_kp_gain_is_proportional_to_speed() -> None:
    # dTb*/de of the PID part at two speeds: the ratio is the speed ratio (Kp ∝ J·v/r).
    def pid_slope(ctrl: FblPidController, v: float) -> float:
        lin = ctrl._front(FblState(lambda_d=0.15), _measure(0.15, v), 0.01)
        return ctrl._affine(lin)[1]  # type: ignore[arg-type]

    ctrl = make_controller("fblpid", loop_gain_s=12.5)
    assert isinstance(ctrl, FblPidController)
    assert pid_slope(ctrl, 20.0) / pid_slope(ctrl, 2.0) == pytest.approx(10.0, rel=1e-12)
    # And the effective Kp at 80 km/h is L·J·v/r: Table 1's 1487 Nm for L = 12.5 s⁻¹ (0.4 %).
    kp_eff = -pid_slope(ctrl, 80 / 3.6) * ctrl.pid.kp
    assert kp_eff == pytest.approx(12.5 * 1.6 * (80 / 3.6) / 0.3, rel=1e-12)
    assert kp_eff == pytest.approx(KP, rel=0.005)


def test_default_is_unscheduled_and_bad_values_raise() -> None:
    assert make_controller("fblpid").loop_gain_s is None  # type: ignore[attr-defined]
    for bad in ({"loop_gain_s": 0.0}, {"loop_gain_s": math.inf},
                {"loop_gain_s": 5.0, "structure": "virtual"},
                {"loop_gain_s": 5.0, "kp": 0.0}):  # fmt: skip
        with pytest.raises(EcuError):
            make_controller("fblpid", **bad)
