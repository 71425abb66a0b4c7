"""ABS valve hydraulics against closed forms: orifice flow, build/dump of a linear caliper,
the master-cylinder limit, dead time and minimum on-time."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest

from plant.errors import InputError, ParameterError
from plant.valves import (
    HydraulicsParams,
    HydraulicsState,
    ValveModulator,
    build_and_dump_rates_bar_s,
    orifice_flow_m3_s,
)

DEFAULT = HydraulicsParams()
# A linear caliper (b = 0), a constant-pressure accumulator and no pump: closed forms exist.
LINEAR = HydraulicsParams(
    caliper_linear_bar_per_cm3=50.0,
    caliper_quadratic_bar_per_cm6=0.0,
    accumulator_stiffness_bar_per_cm3=0.0,
    accumulator_capacity_cm3=100.0,
    pump_flow_cm3_s=0.0,
)


def _closed_form_bar(
    params: HydraulicsParams, diameter_m: float, p0: float, source: float, t: float
):
    """Orifice into a linear caliper: √|p_s − p| falls linearly at k·Cd·A·√(2/ρ)/2."""
    k = params.caliper_linear_bar_per_cm3 * 1e5 / 1e-6  # Pa/m³
    c = params.discharge_coefficient * math.pi * diameter_m**2 / 4.0 * math.sqrt(2.0 / 1050.0)
    u = max(math.sqrt(abs(source - p0) * 1e5) - 0.5 * k * c * t, 0.0)
    return source - math.copysign(u * u / 1e5, source - p0)


def test_orifice_equation() -> None:
    area = math.pi * 0.5e-3**2 / 4.0
    q = orifice_flow_m3_s(0.61, area, 100e5, 1050.0)
    assert q == pytest.approx(0.61 * area * math.sqrt(2.0 * 100e5 / 1050.0), rel=1e-15)
    assert q * 1e6 == pytest.approx(16.53, abs=0.005)  # cm³/s through 0.5 mm at 100 bar
    assert orifice_flow_m3_s(0.61, area, -100e5, 1050.0) == -q
    assert orifice_flow_m3_s(0.61, area, 4 * 100e5, 1050.0) == pytest.approx(2.0 * q)


def test_build_step_starts_at_the_orifice_flow_and_follows_the_closed_form() -> None:
    modulator = ValveModulator(LINEAR)
    state = modulator.initial_state(0.0)
    # First 10 µs: Δp = 120 bar nearly constant, dp/dt = k·Q(Δp).
    first = modulator.step(state, 120.0, 120.0, 1e-5)
    area = math.pi * LINEAR.inlet_diameter_m**2 / 4.0
    q = orifice_flow_m3_s(LINEAR.discharge_coefficient, area, 120e5, 1050.0)
    k_bar_per_cm3 = LINEAR.caliper_linear_bar_per_cm3
    assert first.pressure_bar / 1e-5 == pytest.approx(k_bar_per_cm3 * q * 1e6, rel=1e-3)
    for k in range(1, 400):
        state = modulator.step(state, 120.0, 120.0, 1e-3)
        expected = _closed_form_bar(LINEAR, LINEAR.inlet_diameter_m, 0.0, 120.0, k * 1e-3)
        assert state.pressure_bar == pytest.approx(expected, abs=1e-9)
        assert state.pressure_bar <= 120.0
    assert state.pressure_bar == 120.0  # reached in finite time, no overshoot


def test_dump_step_waits_the_dead_time_then_follows_the_closed_form() -> None:
    modulator = ValveModulator(LINEAR)
    state = modulator.initial_state(100.0)  # settled at the master cylinder, valves at rest
    t_d = LINEAR.dead_time_s
    closed_again = False
    for k in range(1, 200):
        state = modulator.step(state, 20.0, 100.0, 1e-3)
        t = k * 1e-3
        if t <= t_d + 1e-12:
            assert state.pressure_bar == 100.0  # coils energised, valves not yet switched
        elif state.outlet.energised and not closed_again:  # the first opening, since t_d
            p_acc = LINEAR.accumulator_preload_bar
            expected = _closed_form_bar(LINEAR, LINEAR.outlet_diameter_m, 100.0, p_acc, t - t_d)
            assert state.pressure_bar == pytest.approx(expected, abs=1e-9)
        closed_again = closed_again or (t > t_d + 1e-12 and not state.outlet.energised)
    assert closed_again
    # Held inside the band around the command; the dead-time prediction stopped the dump.
    assert state.mode == "hold" and not state.outlet.energised
    assert abs(state.pressure_bar - 20.0) <= 0.5 * LINEAR.deadband_bar


def test_fluid_is_conserved_between_caliper_and_accumulator() -> None:
    params = HydraulicsParams(pump_flow_cm3_s=0.0, deadband_bar=10.0)
    modulator = ValveModulator(params)
    state = modulator.initial_state(100.0)
    modes = set()
    for _ in range(100):
        state = modulator.step(state, 30.0, 100.0, 1e-3)
        modes.add(state.mode)
    assert modes == {"dump", "hold"}  # no build: the master cylinder added nothing
    lost = params.caliper_volume_cm3(100.0) - params.caliper_volume_cm3(state.pressure_bar)
    assert state.accumulator_cm3 == pytest.approx(lost, rel=1e-12)
    assert 25.0 - 1.0 <= state.pressure_bar <= 35.0  # the band, and the 1 ms logic step


def test_build_never_exceeds_the_master_cylinder() -> None:
    rng = np.random.default_rng(1)
    modulator = ValveModulator(DEFAULT)
    for master in (40.0, 120.0, 80.0):
        state = modulator.initial_state(float(rng.uniform(0.0, master)))
        peak = 0.0
        for _ in range(2000):
            # Mostly "more than the driver", now and then an ABS-like lower command.
            cmd = float(rng.uniform(0.0, master)) if rng.random() < 0.01 else 1.5 * master
            state = modulator.step(state, cmd, master, float(rng.uniform(1e-4, 2e-3)))
            assert state.pressure_bar <= master  # exactly: no tolerance
            peak = max(peak, state.pressure_bar)
        assert peak == master  # and it does reach it


def test_a_lower_master_cylinder_drains_the_caliper_through_the_check_valve() -> None:
    modulator = ValveModulator(DEFAULT)
    state = modulator.initial_state(100.0)
    for _ in range(5):
        state = modulator.step(state, 100.0, 100.0, 1e-3)  # hold at the command
    state = modulator.step(state, 100.0, 100.0, 0.0)
    for _ in range(300):  # the driver releases to 20 bar while the ECU still asks for 100
        state = modulator.step(state, 100.0, 20.0, 1e-3)
    assert state.pressure_bar == pytest.approx(20.0, abs=1e-6)


def test_measured_build_is_slower_than_dump() -> None:
    build, dump = build_and_dump_rates_bar_s(DEFAULT, 120.0)
    # Typical ABS: builds in some hundred bar/s through the small inlet, dumps faster.
    assert 300.0 < build < 1500.0
    assert dump > 1.5 * build
    coarse = build_and_dump_rates_bar_s(DEFAULT, 120.0, dt_s=1e-3)
    assert coarse == pytest.approx((build, dump), rel=0.03)  # the plant's step barely matters


def test_switching_is_cut_exactly_inside_a_long_step() -> None:
    modulator = ValveModulator(LINEAR)
    start = modulator.initial_state(100.0)
    one = modulator.step(start, 0.0, 100.0, 10e-3)
    fine = start
    for _ in range(100):  # the logic keeps the dump it chose at t = 0 (command far below)
        fine = modulator.step(fine, 0.0, 100.0, 1e-4)
        assert fine.mode == "dump"
    assert one.pressure_bar == pytest.approx(fine.pressure_bar, rel=1e-9)
    assert one.outlet.energised and one.inlet.energised
    assert one.pressure_bar == pytest.approx(
        _closed_form_bar(LINEAR, LINEAR.outlet_diameter_m, 100.0, 1.0, 10e-3 - 3e-3), abs=1e-9
    )


def test_minimum_on_time_holds_a_dump_pulse() -> None:
    params = HydraulicsParams(min_on_time_s=8e-3)
    modulator = ValveModulator(params)
    state = modulator.initial_state(100.0)
    state = modulator.step(state, 60.0, 100.0, 1e-4)  # dump asked at t = 0
    on_since: float | None = None
    on_times: list[float] = []
    for _ in range(400):
        # From the second step on, ask for a build: the outlet must stay open its on-time.
        state = modulator.step(state, 100.0, 100.0, 1e-4)
        if state.outlet.energised and on_since is None:
            on_since = state.t_s
        elif not state.outlet.energised and on_since is not None:
            on_times.append(state.t_s - on_since)
            on_since = None
    assert len(on_times) == 1
    assert params.min_on_time_s - 1e-4 - 1e-12 <= on_times[0] <= params.min_on_time_s + 2e-4
    assert state.pressure_bar < 100.0  # the pulse dumped fluid


def test_caliper_curve_and_its_inverse() -> None:
    assert DEFAULT.caliper_pressure_bar(2.0) == pytest.approx(100.0)  # 2 cm³ at 100 bar
    for p in (0.0, 0.5, 10.0, 100.0, 180.0):
        assert DEFAULT.caliper_pressure_bar(DEFAULT.caliper_volume_cm3(p)) == pytest.approx(p)
    assert LINEAR.caliper_volume_cm3(50.0) == pytest.approx(1.0)


def test_bad_inputs_raise() -> None:
    modulator = ValveModulator(DEFAULT)
    state = modulator.initial_state(0.0)
    for cmd, master, dt in ((-1.0, 100.0, 1e-3), (10.0, math.nan, 1e-3), (10.0, 100.0, -1e-3)):
        with pytest.raises(InputError):
            modulator.step(state, cmd, master, dt)
    with pytest.raises(InputError):
        modulator.initial_state(-1.0)
    for bad in (
        {"inlet_diameter_m": 0.0},
        {"dead_time_s": -1.0},
        {"caliper_linear_bar_per_cm3": 0.0},
        {"logic_period_s": 0.0},
    ):
        with pytest.raises(ParameterError):
            HydraulicsParams(**bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("command_bar", [15.0, 60.0, 100.0])
def test_a_held_command_settles_without_a_limit_cycle(command_bar: float) -> None:
    # The dead time would carry a build through the band and start a dump: the logic's
    # prediction of the pressure at the switch stops it inside the band instead.
    modulator = ValveModulator(DEFAULT)
    state = modulator.initial_state(0.0)
    modes = []
    for _ in range(1000):
        state = modulator.step(state, command_bar, 120.0, 1e-3)
        modes.append(state.mode)
    changes = sum(a != b for a, b in itertools.pairwise(modes))
    assert changes <= 2  # build, then hold (perhaps one correcting pulse)
    assert abs(state.pressure_bar - command_bar) <= 0.5 * DEFAULT.deadband_bar
    assert state.mode == "hold"


def test_the_logic_decides_on_its_own_grid_however_the_steps_are_cut() -> None:
    """The same inputs stepped in 1 ms calls and in calls of random length (0.01-3 ms, the
    command changing only at 10 ms boundaries, where both are cut): the logic decides at the
    same instants, the multiples of logic_period_s, with the same modes. Asserted: the
    sequence of (decision instant, mode) is identical, every coil energised on the grid, and
    the pressure at each 10 ms boundary equal within 0.01 bar: the cuts only move the
    hydraulics' sub-steps, exact for a caliper stiffness held over each (measured: up to
    0.007 bar apart at 30-80 bar)."""
    period = DEFAULT.logic_period_s
    rng = np.random.default_rng(7)
    commands = [float(c) for c in rng.uniform(10.0, 110.0, 40)]

    class Recording(ValveModulator):
        def __init__(self) -> None:
            super().__init__(DEFAULT)
            self.decisions: list[tuple[float, str]] = []

        def decide(self, state: HydraulicsState, cmd: float, master: float) -> HydraulicsState:
            out = super().decide(state, cmd, master)
            self.decisions.append((out.t_s, out.mode))
            return out

    def run(pieces_s: Callable[[], float]) -> tuple[Recording, list[HydraulicsState]]:
        modulator = Recording()
        state = modulator.initial_state(0.0)
        boundaries = []
        for k, cmd in enumerate(commands):
            end_s = (k + 1) * 10e-3
            while state.t_s < end_s:
                state = modulator.step(state, cmd, 120.0, min(pieces_s(), end_s - state.t_s))
            boundaries.append(state)
        return modulator, boundaries

    regular, at_regular = run(lambda: period)
    cut, at_cut = run(lambda: float(rng.uniform(1e-5, 3e-3)))
    assert cut.decisions == regular.decisions
    assert [t for t, _ in regular.decisions] == [k * period for k in range(400)]
    assert len({mode for _, mode in regular.decisions}) == 3  # build, hold and dump all met
    for a, b in zip(at_regular, at_cut, strict=True):
        assert b.pressure_bar == pytest.approx(a.pressure_bar, abs=0.01)
        for valve in (b.inlet, b.outlet):
            assert valve.coil_on_at_s == -math.inf or valve.coil_on_at_s / period == round(
                valve.coil_on_at_s / period
            )
