"""The discrete eq. (23) against its continuous step response, and its behaviour at 20 ms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ecu.control.factory import make_controller
from ecu.control.pid import LeadLagPid
from ecu.errors import EcuError

KP, TI, TD, PSI = 1487.0, 0.1255, 0.25, 0.025


def continuous_step(t_s: np.ndarray) -> np.ndarray:
    """Unit-step response of eq. (23), U = Kp·(1 + 1/(Ti s))·(Td s + 1)/(ψ Td s + 1)·E.

    The lead-lag alone gives w(t) = 1 + (1/ψ − 1)·exp(−t/(ψTd)); the PI adds
    (1/Ti)∫w = (1/Ti)·[t + (1 − ψ)·Td·(1 − exp(−t/(ψTd)))].
    """
    decay = np.exp(-t_s / (PSI * TD))
    lead = 1.0 + (1.0 / PSI - 1.0) * decay
    integral = (t_s + (1.0 - PSI) * TD * (1.0 - decay)) / TI
    return KP * (lead + integral)


def discrete_step(pid: LeadLagPid, dt_s: float, n: int) -> np.ndarray:
    state = pid.initial_state()
    out = np.empty(n)
    for k in range(n):
        out[k], state = pid.step(state, 1.0, dt_s)
    return out


@pytest.mark.parametrize("discretisation", ["backward_euler", "tustin"])
def test_step_response_matches_eq23(discretisation: str) -> None:
    # At dt = 0.1 ms both schemes must match the continuous response within 2 % of its initial
    # value Kp/ψ (the lead's kick) over 0.5 s. Backward Euler's leading error is first order:
    # its first sample is Kp/ψ·(1 − dt/(ψTd)) to first order, dt/(ψTd) = 1.6 % low; Tustin's is
    # second order in the transient.
    dt = 1e-4
    n = 5000
    pid = LeadLagPid(discretisation=discretisation)  # type: ignore[arg-type]
    got = discrete_step(pid, dt, n)
    # Sample k is the response at t = k·dt: the step is applied at sample 0.
    want = continuous_step(dt * np.arange(n))
    peak = KP / PSI
    assert np.max(np.abs(got - want)) < 0.02 * peak
    # Past the lead's transient the ramp is tracked to 0.1 % (relative).
    assert got[-1] == pytest.approx(want[-1], rel=1e-3)


@pytest.mark.parametrize("discretisation", ["backward_euler", "tustin"])
def test_integral_slope_at_20ms(discretisation: str) -> None:
    # Both schemes integrate a constant error exactly: slope Kp/Ti per second once the lead settled.
    dt = 0.02
    got = discrete_step(LeadLagPid(discretisation=discretisation), dt, 100)  # type: ignore[arg-type]
    assert (got[-1] - got[-2]) / dt == pytest.approx(KP / TI, rel=1e-9)


def test_backward_euler_lead_is_monotone_at_20ms_tustin_rings() -> None:
    # The reason for the default (module docstring): at 20 ms Tustin maps the 160 rad/s pole to
    # z ≈ −0.23, so the step response of the lead alternates about its final value.
    dt = 0.02
    ti_huge = 1e12  # remove the integral to look at the lead alone
    be = discrete_step(LeadLagPid(ti_s=ti_huge), dt, 8) / KP
    tu = discrete_step(LeadLagPid(ti_s=ti_huge, discretisation="tustin"), dt, 8) / KP
    be_excess, tu_excess = be - 1.0, tu - 1.0
    assert np.all(be_excess > 0.0) and np.all(np.diff(be_excess) < 0.0)
    assert np.any(np.sign(tu_excess[1:6]) != np.sign(tu_excess[0]))
    pole = (1.0 - 160.0 * dt / 2.0) / (1.0 + 160.0 * dt / 2.0)
    assert tu_excess[2] / tu_excess[1] == pytest.approx(pole, rel=1e-6)


def test_frozen_integral_and_back_calculation() -> None:
    pid = LeadLagPid()
    state = pid.initial_state()
    _, frozen = pid.step(state, 1.0, 0.01, integrate=False)
    assert frozen.integral == 0.0
    bled = pid.back_calculate(frozen, excess=-KP, dt_s=0.01, tracking_time_s=0.1)
    assert bled.integral == pytest.approx(-0.1)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"ti_s": 0.0},
        {"ti_s": -0.1255},
        {"td_s": -0.25},
        {"psi": -1.0},
        {"kp": -1487.0},
        {"kp": -math.inf},
        {"kp": math.nan},
        {"discretisation": "zoh"},
    ],
)
def test_bad_parameters_raise(kwargs: dict[str, object]) -> None:
    with pytest.raises(EcuError, match=next(iter(kwargs))):
        LeadLagPid(**kwargs)  # type: ignore[arg-type]


def test_a_negative_kp_is_refused_by_every_controller_made_with_it() -> None:
    # Table 1's gains are positive: with e = λ − λd (eq. 15) a negative Kp feeds the slip
    # error back with the wrong sign. The study's and the jitter suite's configurations make
    # their controllers through make_controller, so the dataclass's check is theirs too.
    with pytest.raises(EcuError, match="kp must be >= 0"):
        make_controller("fblpid", kp=-1.0)


def test_kp_0_is_the_pid_off() -> None:
    pid = LeadLagPid(kp=0.0)
    output, _ = pid.step(pid.initial_state(), 0.3, 0.01)
    assert output == 0.0


def test_continuous_reference_is_self_consistent() -> None:
    assert continuous_step(np.array([0.0]))[0] == pytest.approx(KP / PSI)
    assert math.isclose(
        float(continuous_step(np.array([10.0]))[0]), KP * (1 + (10 + 0.975 * TD) / TI)
    )
