"""The brake never holds a pressure the driver is not asking for.

Closed form used throughout: the brake torque is a first-order lag of its target,
dTb/dt = (u - Tb)/tau, whatever the wheel does (plant/actuator.py, eq. 3). On a piece where the
target is linear, u(t) = u_a + s (t - a):

    Tb(t) = u(t) - s tau + (Tb(a) - u_a + s tau) exp(-(t - a)/tau).

The driver's own lag T_D is that closed form for u = min(kb P_driver(t), T_max), exactly (its
knots: the profile's breakpoints and where kb P crosses T_max). Two consequences are asserted:

- conventional hydraulics apply min(command, driver), so u <= u_D at every instant, and a lag
  is monotone in its input from the same start: Tb <= T_D;
- once the ECU no longer controls (from the hand-back instant t_h on, the plant's own pressure
  source is the driver), Tb - T_D decays as a lag's free response:
  |Tb(t) - T_D(t)| <= |Tb(t_h) - T_D(t_h)| exp(-(t - t_h)/tau).

Tolerance ``TOL_NM`` = 1 N m bounds the plant's integration against the exact lag, at its
default 2 ms step and tau = 0.03 s (the worse case): RK4 (relative error per step about
(h/tau)^5/120 = 7e-9) and the driver's ramp held per step at its mid-step value, which is the
step's exact mean: per ramp step the lag's response then differs by about s h^3/(12 tau^2) =
0.011 N m (s = 15000 N m/s, 1500 bar/s at 10 N m/bar), decaying with tau, about 0.17 N m at
most in all; at the one step where kb P crosses T_max the held target is off by at most s h/2
over the step, at most s h^2/(4 tau) = 0.5 N m on the torque. Measured worst case (printed by
``test_the_plant_alone_is_the_closed_form_lag``): 0.155 N m at tau = 0.03 s, 0.004 N m at 0.3 s.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import pytest

from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from plant.actuator import ActuatorParams
from plant.config import PlantConfig
from plant.driver import DriverProfile, PanicStop, PressHoldRelease
from plant.errors import ParameterError
from plant.hydraulics import applied_pressure_bar
from plant.node import PlantNode, TraceSample
from tests.helpers.frame_loop import run_frame_loop
from tests.nodes.nodekit import CODEC, MS, brake_demand, command, wheel_speed

TOL_NM = 1.0
S = 1_000_000_000


def driver_lag_nm(
    driver: DriverProfile, actuator: ActuatorParams, times_s: Iterable[float]
) -> list[float]:
    """The closed-form lag of the driver's target torque from Tb(0) = 0, at ``times_s``."""
    kb, t_max, tau = actuator.gain_nm_per_bar, actuator.max_torque_nm, actuator.time_constant_s
    wanted = sorted(set(times_s))
    horizon = wanted[-1] if wanted else 0.0
    saturation = driver.level_crossings_s(t_max / kb, 0.0, horizon)
    knots = sorted({0.0, *(b for b in driver.breakpoints_s if 0.0 < b < horizon), *saturation})
    knots += [t for t in wanted if t > 0.0]
    knots = sorted(set(knots))

    def target(t: float) -> float:
        return min(kb * driver.pressure_at(t), t_max)  # right-continuous at a step

    value = {0.0: 0.0}
    tb = 0.0
    for a, b in itertools.pairwise(knots):
        u_a = target(a)
        slope = 2.0 * (target(0.5 * (a + b)) - u_a) / (b - a)
        decay = math.exp(-(b - a) / tau)
        tb = u_a + slope * (b - a) - slope * tau + (tb - u_a + slope * tau) * decay
        value[b] = tb
    return [value[t] for t in times_s]


@dataclass
class Lossy:
    """A node that stops receiving ``lost`` messages from ``from_ns`` on (lost on its input)."""

    inner: PlantNode | EcuNode
    lost: frozenset[int]
    from_ns: int

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        if now_ns >= self.from_ns and frame.arbitration_id in self.lost:
            return []
        return self.inner.on_frame(frame, now_ns)

    def on_tick(self, now_ns: int) -> list[Frame]:
        return self.inner.on_tick(now_ns)

    def next_deadline_ns(self) -> int | None:
        return self.inner.next_deadline_ns()


@dataclass
class Watched:
    """The plant with a record, at every event, of whether the ECU controls it."""

    plant: PlantNode
    controls: list[tuple[int, bool, float]] = field(default_factory=list)

    def _note(self, now_ns: int) -> None:
        plant = self.plant
        self.controls.append((now_ns, plant.ecu_controls(now_ns), plant.applied_pressure_bar))

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        out = self.plant.on_frame(frame, now_ns)
        self._note(now_ns)
        return out

    def on_tick(self, now_ns: int) -> list[Frame]:
        out = self.plant.on_tick(now_ns)
        self._note(now_ns)
        return out

    def next_deadline_ns(self) -> int | None:
        return self.plant.next_deadline_ns()


MESSAGES = ("WHEEL_SPEED", "BRAKE_DEMAND", "BRAKE_PRESSURE_CMD")
LOSSES = [
    frozenset(c) for n in range(len(MESSAGES) + 1) for c in itertools.combinations(MESSAGES, n)
]
DRIVER = PressHoldRelease(pressure_bar=150.0, ramp_s=0.1, start_s=0.05, hold_s=0.6, release_s=0.1)
RUN_NS = 3 * S


def detection_bound_ns(lost: frozenset[str], plant: PlantNode) -> int:
    """Latest hand-back after the loss: the slowest receive timeout among the lost messages
    (the ECU's, 4 x its DBC period, answered at once by an AbsActive 0 command; the plant's
    own command timeout for BRAKE_PRESSURE_CMD)."""
    factor = EcuConfig().timeout_factor
    bounds = [0]
    for name in lost:
        if name == "BRAKE_PRESSURE_CMD":
            bounds.append(plant.command_timeout_ns)
        else:
            period = CODEC.period_ns(name)
            assert period is not None
            bounds.append(factor * period)
    return max(bounds)


def run_with_losses(
    lost: frozenset[str], loss_at_ns: int, tau_s: float, authority: str
) -> tuple[PlantNode, Watched, list[TraceSample]]:
    samples: list[TraceSample] = []
    plant = PlantNode(
        PlantConfig(
            actuator=ActuatorParams(time_constant_s=tau_s),
            driver=DRIVER,
            max_duration_ns=RUN_NS,
            hydraulics_authority=authority,  # type: ignore[arg-type]
        ),
        trace=samples.append,
    )
    ids = {name: CODEC.frame_id(name) for name in MESSAGES}
    ecu_lost = frozenset(ids[n] for n in lost if n != "BRAKE_PRESSURE_CMD")
    plant_lost = frozenset(ids[n] for n in lost if n == "BRAKE_PRESSURE_CMD")
    watched = Watched(plant)
    nodes = [
        Lossy(watched, plant_lost, loss_at_ns),  # type: ignore[arg-type]
        Lossy(EcuNode(EcuConfig(controller="fblpid")), ecu_lost, loss_at_ns),
    ]
    run_frame_loop(nodes, until_ns=RUN_NS, stop=lambda: plant.finished)
    return plant, watched, samples


@pytest.mark.parametrize("authority", ["conventional", "brake-by-wire"])
@pytest.mark.parametrize("tau_s", [0.03, 0.3])
@pytest.mark.parametrize("loss_at_ms", [300, 720])  # ABS regulating at 150 bar; pedal releasing
@pytest.mark.parametrize("lost", LOSSES, ids=lambda lost: "+".join(sorted(lost)) or "none")
def test_the_brake_follows_the_driver_whatever_is_lost(
    lost: frozenset[str], loss_at_ms: int, tau_s: float, authority: str
) -> None:
    loss_at = loss_at_ms * MS
    plant, watched, samples = run_with_losses(lost, loss_at, tau_s, authority)
    assert not plant.finished or plant.time_ns == RUN_NS  # released: the car rolls on
    times = [s.t_s for s in samples]
    torque = [s.torque_nm for s in samples]
    lag = driver_lag_nm(DRIVER, plant.car.actuator, times)
    if authority == "conventional":
        # Never above the driver: the applied pressure at every event, the torque everywhere.
        assert all(p <= DRIVER.pressure_at(t / 1e9) for t, _, p in watched.controls)
        assert max(tb - td for tb, td in zip(torque, lag, strict=True)) <= TOL_NM
    # The hand-back: the first event from which the ECU never controls again.
    events = watched.controls
    last = max(i for i, (_, controls, _) in enumerate(events) if controls)
    assert events[last][0] > DRIVER.start_s * S  # the ECU did regulate before
    handback_ns = events[last + 1][0]
    if lost:
        assert handback_ns <= loss_at + detection_bound_ns(lost, plant)
    else:  # the ECU hands back itself once it has seen the pedal released (sampled, stepped)
        sampling = CODEC.period_ns("BRAKE_DEMAND") + CODEC.period_ns("WHEEL_SPEED")  # type: ignore[operator]
        assert handback_ns <= round(DRIVER.breakpoints_s[-1] * S) + sampling
    # From the hand-back on the plant follows its driver: the lag's free response.
    h = next(i for i, t in enumerate(times) if t >= handback_ns / 1e9 - 1e-12)
    assert times[h] == pytest.approx(handback_ns / 1e9, abs=1e-12)  # a step ends there
    gap0 = abs(torque[h] - lag[h])
    for t, tb, td in zip(times[h:], torque[h:], lag[h:], strict=True):
        assert abs(tb - td) <= gap0 * math.exp(-(t - times[h]) / tau_s) + TOL_NM
    # So the released pedal releases the brake: at the end of the run the torque is the
    # driver's own residue (T_D, below 1 N m 2.15 s after the release at tau = 0.3 s) plus the
    # hand-back gap's, whatever the ECU last commanded.
    residue = plant.car.actuator.max_torque_nm * math.exp(-(times[-1] - times[h]) / tau_s)
    assert lag[-1] < 1.0 and torque[-1] <= lag[-1] + residue + TOL_NM


def test_the_plant_alone_is_the_closed_form_lag() -> None:
    """No ECU at all: the hydraulics follow the driver, the torque is T_D within TOL_NM."""
    for tau_s in (0.03, 0.3):
        samples: list[TraceSample] = []
        plant = PlantNode(
            PlantConfig(
                actuator=ActuatorParams(time_constant_s=tau_s), driver=DRIVER, max_duration_ns=S
            ),
            trace=samples.append,
        )
        plant.on_tick(S)
        lag = driver_lag_nm(DRIVER, plant.car.actuator, [s.t_s for s in samples])
        worst = max(abs(s.torque_nm - td) for s, td in zip(samples, lag, strict=True))
        print(f"tau {tau_s} s: worst |Tb - T_D| {worst:.3g} N m over {len(samples)} steps")
        assert worst <= TOL_NM


def constant_speed_inputs(until_ns: int, demand_until_ns: int) -> list[tuple[int, Frame]]:
    """WHEEL_SPEED every 10 ms (a wheel rolling at 22 m/s) to ``until_ns``, BRAKE_DEMAND at
    150 bar every 20 ms to ``demand_until_ns``."""
    ws = [
        (k * 10 * MS, wheel_speed(k, omega=22.0 / 0.3, v=22.0))
        for k in range(until_ns // (10 * MS) + 1)
    ]
    bd = [(k * 20 * MS, brake_demand(k, 150.0)) for k in range(demand_until_ns // (20 * MS) + 1)]
    return sorted(ws + bd, key=lambda item: item[0])


def test_stale_pressure_reproducer_the_ecu_stops_claiming_150_bar() -> None:
    """Valid WHEEL_SPEED and BRAKE_DEMAND at 150 bar, then BRAKE_DEMAND stops: the ECU goes to
    FAULT and, still 6 s later, sends AbsActive 0 with no driver pressure claimed."""
    ecu = EcuNode(EcuConfig(controller="fblpid"))
    demand_stops = 200 * MS
    until = 6 * S + 200 * MS
    commands: list[tuple[int, dict[str, object]]] = []
    for t, frame in constant_speed_inputs(until, demand_stops):
        while (deadline := ecu.next_deadline_ns()) < t:
            commands += [(deadline, CODEC.decode(f).signals) for f in ecu.on_tick(deadline)
                         if f.arbitration_id == CODEC.frame_id("BRAKE_PRESSURE_CMD")]  # fmt: skip
        commands += [(t, CODEC.decode(f).signals) for f in ecu.on_frame(frame, t)]
    # The last BRAKE_DEMAND (at demand_stops) + its receive timeout (4 x its 20 ms period).
    fault_at = demand_stops + EcuConfig().timeout_factor * 20 * MS
    before = [s for t, s in commands if t < fault_at]
    after = [s for t, s in commands if t >= fault_at]
    assert before and all(s["PressureCmdInvalid"] == 0 and s["AbsActive"] == 1 for s in before)
    assert ecu.state.name == "FAULT"
    assert len(after) >= (until - fault_at) // (10 * MS)  # a command every cycle (or step)
    assert all(s == {"PressureCmd": 0.0, "AbsActive": 0, "PressureCmdInvalid": 1} for s in after)


@pytest.mark.parametrize("authority", ["conventional", "brake-by-wire"])
@pytest.mark.parametrize("valid", [0, 1])
def test_a_plant_whose_driver_released_releases_under_a_handback_command(
    authority: str, valid: int
) -> None:
    """The old FAULT command (150 bar, AbsActive 0) every 10 ms, as any third-party ECU might
    still send it: the plant's hydraulics follow its own driver, who releases."""
    driver = PressHoldRelease(pressure_bar=150.0, ramp_s=0.0, hold_s=0.3, release_s=0.0)
    samples: list[TraceSample] = []
    plant = PlantNode(
        PlantConfig(driver=driver, hydraulics_authority=authority, max_duration_ns=2 * S),  # type: ignore[arg-type]
        trace=samples.append,
    )
    for k in range(200):
        plant.on_frame(command(k, 150.0, active=0, valid=valid), k * 10 * MS)
        assert plant.command_active(k * 10 * MS) and not plant.ecu_controls(k * 10 * MS)
    plant.on_tick(2 * S)
    tau = plant.car.actuator.time_constant_s
    lag = driver_lag_nm(driver, plant.car.actuator, [s.t_s for s in samples])
    assert max(abs(s.torque_nm - td) for s, td in zip(samples, lag, strict=True)) <= TOL_NM
    assert samples[-1].torque_nm <= 1200.0 * math.exp(-(2.0 - 0.3) / tau) + TOL_NM
    assert plant.applied_pressure_bar == 0.0


def held_plant(driver: DriverProfile, authority: str) -> tuple[PlantNode, list[TraceSample]]:
    samples: list[TraceSample] = []
    plant = PlantNode(
        PlantConfig(
            driver=driver,
            actuator=ActuatorParams.fast(),
            hydraulics_authority=authority,  # type: ignore[arg-type]
            command_timeout_factor=1000,  # one command held throughout
            max_duration_ns=S,
        ),
        trace=samples.append,
    )
    return plant, samples


def lag_from(t0: float, tb0: float, target: float, t: float, tau: float) -> float:
    return target + (tb0 - target) * math.exp(-(t - t0) / tau)


@pytest.mark.parametrize(
    ("authority", "wheel_bar"), [("conventional", 50.0), ("brake-by-wire", 100.0)]
)
def test_a_command_above_the_driver_is_capped_only_by_conventional_hydraulics(
    authority: str, wheel_bar: float
) -> None:
    plant, samples = held_plant(PanicStop(50.0, ramp_s=0.0), authority)
    plant.on_frame(command(0, 100.0), 0)
    plant.on_tick(300 * MS)
    assert plant.applied_pressure_bar == wheel_bar
    assert applied_pressure_bar(authority, 100.0, 50.0) == wheel_bar  # type: ignore[arg-type]
    for s in samples:
        # RK4 at h = 2 ms against exp(-t/tau), h/tau = 1/15: measured within 1.1e-5 N m.
        want = lag_from(0.0, 0.0, 10.0 * wheel_bar, s.t_s, 0.03)
        assert s.torque_nm == pytest.approx(want, abs=1e-4)
        assert s.applied_pressure_bar == wheel_bar


def test_the_integration_is_cut_where_the_driver_ramp_crosses_the_command() -> None:
    """Driver ramps 0 -> 150 bar over 0.1 s, command 60 bar from t = 0: the wheel pressure is
    the driver's up to 0.04 s, then the command; a step ends exactly at 0.04 s."""
    plant, samples = held_plant(PanicStop(150.0, ramp_s=0.1), "conventional")
    plant.on_frame(command(0, 60.0), 0)
    plant.on_tick(200 * MS)
    crossing = 0.1 * 60.0 / 150.0
    times = [s.t_s for s in samples]
    assert min(abs(t - crossing) for t in times) < 1e-15
    lag = driver_lag_nm(PanicStop(60.0, ramp_s=0.04), plant.car.actuator, times)
    assert max(abs(s.torque_nm - td) for s, td in zip(samples, lag, strict=True)) <= TOL_NM
    assert all(s.applied_pressure_bar <= 60.0 for s in samples)
    assert [s.applied_pressure_bar for s in samples if s.t_s > crossing] == [60.0] * sum(
        t > crossing for t in times
    )


def test_a_command_claiming_active_but_invalid_is_not_applied() -> None:
    plant, samples = held_plant(PanicStop(100.0, ramp_s=0.0), "brake-by-wire")
    plant.on_frame(command(0, 10.0, active=1, valid=0), 0)
    assert not plant.ecu_controls(0)
    plant.on_tick(100 * MS)
    assert {s.applied_pressure_bar for s in samples} == {100.0}


def test_press_hold_release_profile() -> None:
    # Times exact in binary: breakpoints at 0.25, 0.5, 1.0, 1.25 s.
    d = PressHoldRelease(pressure_bar=100.0, ramp_s=0.25, start_s=0.25, hold_s=0.5, release_s=0.25)
    assert d.breakpoints_s == (0.25, 0.5, 1.0, 1.25)
    values = {0.0: 0.0, 0.25: 0.0, 0.375: 50.0, 0.5: 100.0, 0.75: 100.0, 1.125: 50.0, 1.25: 0.0}
    for t, p in values.items():
        assert d.pressure_at(t) == p
    assert d.is_constant(0.0, 0.25) and d.is_constant(0.5, 1.0) and d.is_constant(1.25, 5.0)
    assert not d.is_constant(0.3, 0.31) and not d.is_constant(0.99, 1.01)
    assert d.level_crossings_s(25.0, 0.0, 2.0) == (0.3125, 1.1875)
    assert d.level_crossings_s(25.0, 0.3125, 1.1875) == ()  # strictly inside only
    assert d.level_crossings_s(100.0, 0.0, 2.0) == ()  # the hold touches, never crosses
    with pytest.raises(ParameterError):
        PressHoldRelease(hold_s=-1.0)
    step = PressHoldRelease(pressure_bar=80.0, ramp_s=0.0, hold_s=0.1, release_s=0.0)
    assert (step.pressure_at(0.0), step.pressure_at(0.099), step.pressure_at(0.1)) == (80, 80, 0)
    assert step.level_crossings_s(40.0, -1.0, 1.0) == ()  # a step is a breakpoint, not a ramp


def test_panic_stop_crossings() -> None:
    d = PanicStop(150.0, ramp_s=0.1, start_s=0.05)
    assert d.level_crossings_s(75.0, 0.0, 1.0) == pytest.approx((0.1,))
    assert d.level_crossings_s(75.0, 0.1, 1.0) == ()
    assert d.level_crossings_s(0.0, 0.0, 1.0) == d.level_crossings_s(150.0, 0.0, 1.0) == ()


def test_an_unknown_authority_is_a_parameter_error() -> None:
    with pytest.raises(ParameterError, match="hydraulics_authority"):
        PlantConfig(hydraulics_authority="hydraulic-boost")  # type: ignore[arg-type]
