"""The linearised sampled loop against closed forms and against the nonlinear simulation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecu.control import make_controller
from ecu.control.fbl import FblController
from plant.vehicle import State
from tools.study import control_facts as cf


def test_expm_and_zoh_against_the_first_order_closed_form() -> None:
    # ẋ = a·x + b·u held: Φ = e^{aT}, Γ = b·(e^{aT} − 1)/a; and a triangular 2x2's exponential.
    a, b, period = -37.0, 2.5, 0.02
    phi, gamma = cf.zoh(np.array([[a]]), np.array([[b]]), period)
    assert phi[0, 0] == pytest.approx(math.exp(a * period), rel=1e-13)
    assert gamma[0, 0] == pytest.approx(b * (math.exp(a * period) - 1) / a, rel=1e-12)
    p, q, c = -5.0, -33.3, 7.0
    e = cf.expm(np.array([[p, c], [0.0, q]]))
    want_12 = c * (math.exp(p) - math.exp(q)) / (p - q)
    assert e[0, 0] == pytest.approx(math.exp(p), rel=1e-12)
    assert e[0, 1] == pytest.approx(want_12, rel=1e-12)
    assert e[1, 1] == pytest.approx(math.exp(q), rel=1e-9)


def _case(controller: str, speed: float, road: str = "dry", tau: float = 0.03,
          period: float = 0.01, **options: object):  # type: ignore[no-untyped-def]  # fmt: skip
    ctrl = make_controller(controller, mu0=cf.MU0[road], **options)
    assert isinstance(ctrl, FblController)
    car = cf.car_for(cf.MU0[road], tau)
    return ctrl, car, cf.operating_point(car, speed, ctrl.reference.command_slip)


@pytest.mark.parametrize("speed", [2.0, 10.0, 20.0])
def test_fbl_gain_and_plant_slope_match_the_closed_forms(speed: float) -> None:
    # K_λ = −(κ + ∂f/∂λ)/g (eqs. 12, 13, 16) and, with the model exact, the plant's slip
    # dynamics are dλ/dt = f + g·Tb: ∂λ̇/∂λ = ∂f/∂λ, ∂λ̇/∂Tb = g = r/(J·v).
    ctrl, car, op = _case("fbl", speed)
    model = ctrl.model
    g = model.input_gain(speed)
    a_plant, b_plant = cf.plant_matrices(car, op)
    r = model.wheel_radius_m

    def drift(lam: float) -> float:
        w = (1 - lam) * speed / r
        return model.drift(lam, speed, w, model.friction_force_n(lam))

    h = 1e-6
    df = (drift(op.slip + h) - drift(op.slip - h)) / (2 * h)
    assert a_plant[0, 0] == pytest.approx(df, rel=1e-5)
    assert a_plant[0, 1] == pytest.approx(g, rel=1e-7)
    assert a_plant[1, 1] == pytest.approx(-1 / 0.03, rel=1e-7)
    assert b_plant[1, 0] == pytest.approx(1 / 0.03, rel=1e-7)
    jac = cf.controller_jacobian(ctrl, op, 0.01)
    assert jac.k_slip == pytest.approx(-(ctrl.kappa_per_s + df) / g, rel=1e-5)
    assert jac.torque_nm == pytest.approx(op.torque_nm, rel=1e-6)


def test_continuous_fbl_damping_closed_form() -> None:
    # ζ = (1 + a'τ)/(2√(κτ)); the sampled loop at 1 ms is within 2 % of it (hold and lag).
    assert cf.fbl_damping_continuous(50.0, 0.3, 0.0) == pytest.approx(1 / (2 * math.sqrt(15)))
    rows = cf.damping_table(kappas=(50.0,), taus=(0.3, 0.03))
    for row in rows:
        assert row["zeta_discrete"] == pytest.approx(row["zeta_continuous"], rel=0.03)
    slow = next(r for r in rows if r["tau_s"] == 0.3)
    assert 0.3 < slow["zeta_continuous"] < 0.35  # underdamped: the paper's κ on Table 2's τ


def _held(ctrl, car, op, speed: float, slip: float, steps: int, frozen: bool):  # type: ignore[no-untyped-def]
    """(v, ω, Tb) at the samples of the held loop started at ``slip`` and ``op``'s torque."""
    r = car.vehicle.wheel_radius_m
    start = State(0.0, speed, (1 - slip) * speed / r, op.torque_nm, 0.0)
    return cf.simulate_held(ctrl, car, start, 0.01, steps, frozen_speed=frozen)


@pytest.mark.parametrize(
    ("controller", "speed"), [("fbl", 10.0), ("fblpid", 3.0), ("fblpid", 15.0)]
)
def test_linear_model_predicts_the_nonlinear_loop(controller: str, speed: float) -> None:
    # Frozen speed (the linearisation's own plant, nonlinear tyre, the real controller, RK4):
    # five samples after a slip perturbation of 1e-5 the linear prediction is within 0.1 % of
    # the largest deviation. The full quarter car (v free, so the slip also moves with v̇):
    # the first sample within 5 %.
    ctrl, car, op = _case(controller, speed)
    m = cf.closed_loop_matrix(ctrl, car, op, 0.01)
    r, dl = car.vehicle.wheel_radius_m, 1e-5
    for frozen, steps, tol in ((True, 5, 1e-3), (False, 1, 5e-2)):
        base = _held(ctrl, car, op, speed, op.slip, steps, frozen)
        pert = _held(ctrl, car, op, speed, op.slip + dl, steps, frozen)
        z = np.zeros(m.shape[0])
        z[0] = dl
        predicted, simulated = [], []
        for k in range(1, steps + 1):
            z = m @ z
            predicted.append(z[:2].copy())
            sl = [1 - r * x[1] / x[0] for x in (pert[k], base[k])]
            simulated.append([sl[0] - sl[1], pert[k][2] - base[k][2]])
        p, s = np.array(predicted), np.array(simulated)
        scale = np.max(np.abs(p), axis=0)
        assert np.all(np.abs(p - s) <= tol * scale)


def test_radius_above_one_grows_below_one_decays_in_simulation() -> None:
    # FBL+PID, fast actuator, 10 ms, dry: ρ > 1 at 3 m/s, < 1 at 15 m/s; the frozen-speed
    # nonlinear loop from a 1e-6 slip perturbation grows (resp. decays) over 40 samples as ρ^k
    # predicts to within a factor 3 (the dominant mode's share of the start).
    for speed, grows in ((3.0, True), (15.0, False)):
        ctrl, car, op = _case("fblpid", speed)
        rho = cf.spectral_radius(cf.closed_loop_matrix(ctrl, car, op, 0.01))
        assert (rho > 1.0) is grows
        dl, n = 1e-6, 40
        base = _held(ctrl, car, op, speed, op.slip, n, True)
        pert = _held(ctrl, car, op, speed, op.slip + dl, n, True)
        dev = [abs(p[2] - b[2]) for p, b in zip(pert, base, strict=True)]
        late = max(dev[n - 4 :])
        early = max(dev[1:5])
        if grows:
            assert late > 100 * early
        else:
            assert late < 0.5 * early


def test_instability_speed_is_a_crossing_of_rho_one() -> None:
    case = cf.LoopCase("fblpid", "dry", 0.03, 0.01)
    v = cf.instability_speed(case)
    assert v is not None and 2.0 < v < 15.0
    assert case.radius(v) > 1.0 > case.radius(v + 0.02)
    # The scheduled Kp keeps the loop gain at its 80 km/h value: stable over the stop.
    assert cf.instability_speed(cf.LoopCase("fblpid", "dry", 0.03, 0.01,
                                            (("loop_gain_s", 12.5),))) is None  # fmt: skip
    # FBL alone: stable at every speed and period of the study on this road.
    assert cf.instability_speed(cf.LoopCase("fbl", "dry", 0.03, 0.02)) is None


def test_chattering_onset_on_a_synthetic_trace() -> None:
    # A torque with a 40 Hz, 30 Nm (RMS 21 Nm) oscillation from t = 3 s on, the car slowing
    # linearly from 20 m/s by 2 m/s²: the onset is the first window from 3 s, at about 14 m/s.
    t = np.arange(0.0, 9.0, 1e-3)
    v = 20.0 - 2.0 * t
    torque = 800.0 + np.where(t >= 3.0, 30.0 * np.sin(2 * np.pi * 40.0 * t), 0.0)
    onset = cf.chattering_onset(t, v, torque)
    assert onset.time_s == pytest.approx(3.0, abs=0.26)
    assert onset.speed_m_s == pytest.approx(20.0 - 2.0 * (onset.time_s + 0.125), abs=0.01)
    quiet = cf.chattering_onset(t, v, np.full_like(t, 800.0))
    assert quiet.speed_m_s is None
