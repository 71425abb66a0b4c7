"""ABS valve hydraulics: inlet/outlet solenoid valves, caliper, low-pressure accumulator, pump.

The layout is the Bosch ABS hydraulic modulator's (Bosch, *Automotive Handbook*, ABS): per
wheel a normally open inlet valve between master cylinder and caliper (with a check valve that
lets the caliper return fluid to a lower master-cylinder pressure), a normally closed outlet
valve from the caliper to a low-pressure accumulator, and a return pump that empties the
accumulator back to the master-cylinder side. Build = inlet open, outlet closed; hold = both
closed; dump = inlet closed, outlet open.

Flow, caliper curve, accumulator and their typical figures are :mod:`plant.valve_params`
(orifice equation, Merritt; a fitted caliper pressure–volume curve, Gerdes & Hedrick): about
2 cm³ at 100 bar, inlet orifice 0.5 mm, outlet 0.8 mm, 3 ms valve dead time, 5 ms minimum
on-time.

The modulator's own valve logic realises a pressure command: build below ``command −
deadband/2``, dump above ``command + deadband/2``, hold between. It judges the pressure the
valves will meet when they switch, ``p + ṗ·Δt`` (ṗ the rate the valves give now, Δt the dead
time, or the time left to a switch already under way), so the dead time does not carry every
build and dump through the band. It knows the caliper pressure (a real modulator estimates it
from its valve timing; here the model's value is used). The logic runs on its own fixed
loop: at every multiple of ``logic_period_s`` (in the modulator's time), however
:meth:`ValveModulator.step` is called, the mode holding between two of them; so where a caller
cuts its steps (a frame arriving at the plant) changes no decision. A valve's effective state
follows its coil ``dead_time_s`` later, exactly (the step is cut at the switching time), and a
coil once energised stays so for ``min_on_time_s``. Build is limited by the master cylinder:
inlet flow stops at ``p = p_mc``; the integration cannot overshoot it.

Integration: with one open path the sub-step is exact for a locally constant caliper stiffness
k (``√|p_s − p|`` falls linearly in time at ``k·Cd·A·√(2/ρ)/2``); with two (a transient while
valves switch), backward Euler solved by bisection, which cannot cross the equilibrium.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from plant.errors import ParameterError, finite_input, non_negative_input, require_positive
from plant.valve_params import M3_PER_CM3, PA_PER_BAR, HydraulicsParams, orifice_flow_m3_s

__all__ = [
    "HydraulicsParams",
    "HydraulicsState",
    "Mode",
    "Valve",
    "ValveModulator",
    "build_and_dump_rates_bar_s",
    "orifice_flow_m3_s",
]

Mode = Literal["build", "hold", "dump"]


@dataclass(frozen=True, slots=True)
class Valve:
    """A solenoid valve: coil command, hydraulic state and pending switch.

    ``energised`` is the hydraulic state (inlet: closed; outlet: open), ``coil`` the command,
    ``switch_at_s`` when the hydraulic state takes the coil's (None: nothing pending),
    ``coil_on_at_s`` when the coil was last energised (for the minimum on-time).
    """

    energised: bool = False
    coil: bool = False
    switch_at_s: float | None = None
    coil_on_at_s: float = -math.inf

    def commanded(self, coil: bool, t_s: float, params: HydraulicsParams) -> Valve:
        """The valve after asking for ``coil`` at ``t_s`` (a release inside the on-time waits)."""
        if coil == self.coil:
            return self
        if coil:
            return Valve(self.energised, True, t_s + params.dead_time_s, t_s)
        if t_s - self.coil_on_at_s < params.min_on_time_s:
            return self
        return Valve(self.energised, False, t_s + params.dead_time_s, self.coil_on_at_s)

    def at(self, t_s: float) -> Valve:
        """The valve at ``t_s``: a due switch has happened."""
        if self.switch_at_s is not None and t_s >= self.switch_at_s:
            return Valve(self.coil, self.coil, None, self.coil_on_at_s)
        return self


@dataclass(frozen=True, slots=True)
class HydraulicsState:
    """Caliper pressure [bar], accumulator fluid [cm³], the two valves, the logic's mode, t [s].

    ``next_logic_index``: the logic's next decision is at ``next_logic_index ·
    logic_period_s`` (>= ``t_s``; equal: not yet taken at ``t_s``). An index, not a sum of
    periods, so the instants are the same floats however the time was stepped.
    """

    t_s: float
    pressure_bar: float
    accumulator_cm3: float
    inlet: Valve
    outlet: Valve
    mode: Mode
    next_logic_index: int


_COILS: dict[Mode, tuple[bool, bool]] = {
    "build": (False, False),
    "hold": (True, False),
    "dump": (True, True),
}


class ValveModulator:
    """One wheel's modulator: pressure command in, caliper pressure out. Pure: state in, out.

    Parameters
    ----------
    params : HydraulicsParams
        The channel.
    """

    def __init__(self, params: HydraulicsParams | None = None) -> None:
        self.params = params if params is not None else HydraulicsParams()
        self._c_in = self.params.orifice_factor(self.params.inlet_diameter_m)
        self._c_out = self.params.orifice_factor(self.params.outlet_diameter_m)

    def initial_state(self, pressure_bar: float = 0.0, t_s: float = 0.0) -> HydraulicsState:
        """Valves at rest (build: the caliper follows the master cylinder), accumulator empty.

        The logic's first decision is at the first multiple of ``logic_period_s`` at or after
        ``t_s`` (at ``t_s = 0``: at once).
        """
        p = non_negative_input("pressure_bar", pressure_bar)
        t = finite_input("t_s", t_s)
        index = math.ceil(t / self.params.logic_period_s)
        return HydraulicsState(t, p, 0.0, Valve(), Valve(), "build", index)

    def logic_instant_s(self, index: int) -> float:
        """The logic's ``index``-th decision instant [s]: ``index · logic_period_s``."""
        return index * self.params.logic_period_s

    def mode_for(self, pressure_cmd_bar: float, pressure_bar: float, master_bar: float) -> Mode:
        """The logic: build / hold / dump around the command with the deadband.

        A command at or above the master cylinder is plain braking: valves at rest (build),
        so the caliper follows the pedal without valve cycling.
        """
        half = 0.5 * self.params.deadband_bar
        if pressure_cmd_bar >= master_bar or pressure_bar < pressure_cmd_bar - half:
            return "build"
        return "dump" if pressure_bar > pressure_cmd_bar + half else "hold"

    def step(
        self, state: HydraulicsState, pressure_cmd_bar: float, master_bar: float, dt_s: float
    ) -> HydraulicsState:
        """Integrate the hydraulics over ``dt_s``, the logic deciding at its instants in it.

        The logic decides (:meth:`decide`) at each of its instants in ``[t, t + dt)``, with
        this call's command; between two, the mode and the coils it asked for hold. A call
        may be any length: cutting one call into several at arbitrary instants changes no
        decision's instant, and a decision's pressure input only by the sub-step error (the
        sub-steps restart at each call).

        Parameters
        ----------
        state : HydraulicsState
            The previous state.
        pressure_cmd_bar : float
            Commanded caliper pressure [bar] (>= 0), the logic's input at its instants in
            the step.
        master_bar : float
            Master-cylinder pressure, the driver's [bar] (>= 0), held over the step.
        dt_s : float
            Step [s] (>= 0).

        Raises
        ------
        InputError
            On a negative or non-finite input.
        """
        cmd = non_negative_input("pressure_cmd_bar", pressure_cmd_bar)
        p_mc = non_negative_input("master_bar", master_bar)
        dt = non_negative_input("dt_s", dt_s)
        t_end = state.t_s + dt
        while True:
            decision_s = self.logic_instant_s(state.next_logic_index)
            if decision_s >= t_end:
                return self._integrate(state, p_mc, t_end)
            state = self.decide(self._integrate(state, p_mc, decision_s), cmd, p_mc)

    def decide(
        self, state: HydraulicsState, pressure_cmd_bar: float, master_bar: float
    ) -> HydraulicsState:
        """The logic at ``state.t_s`` (one of its instants): the mode and the coils for it.

        The mode is :meth:`mode_for` the pressure the valves will meet when they switch,
        ``p + ṗ·Δt``. The next decision is the instant after this one.
        """
        t = state.t_s
        p_mc = master_bar
        # The present flow lasts until the valves meet the coils: until a pending switch if
        # one is under way (the coils already ask for the next mode), else a dead time.
        pending = [v.switch_at_s for v in (state.inlet, state.outlet) if v.switch_at_s is not None]
        lasts_s = min(pending) - t if pending else self.params.dead_time_s
        rate_bar_s = self.pressure_rate_bar_s(state, p_mc)
        predicted = state.pressure_bar + rate_bar_s * max(lasts_s, 0.0)
        mode = self.mode_for(pressure_cmd_bar, predicted, p_mc)
        coil_in, coil_out = _COILS[mode]
        # .at(t) after the command too: a zero dead time switches at once.
        outlet = state.outlet.at(t).commanded(coil_out, t, self.params).at(t)
        # The inlet opens only once the outlet's coil is released (an outlet held open by its
        # minimum on-time would otherwise pass master-cylinder fluid to the accumulator).
        inlet = state.inlet.at(t).commanded(coil_in or outlet.coil, t, self.params).at(t)
        return HydraulicsState(
            t,
            state.pressure_bar,
            state.accumulator_cm3,
            inlet,
            outlet,
            mode,
            state.next_logic_index + 1,
        )

    def _integrate(self, state: HydraulicsState, p_mc: float, t_end: float) -> HydraulicsState:
        """The hydraulics from ``state.t_s`` to ``t_end`` with the coils as they are."""
        t = state.t_s
        inlet, outlet = state.inlet, state.outlet
        p, acc = state.pressure_bar, state.accumulator_cm3
        while t < t_end:
            switches = [v.switch_at_s for v in (inlet, outlet) if v.switch_at_s is not None]
            segment_end = min([t_end, *(s for s in switches if s > t)])
            # Nothing flows into or out of the caliper with the outlet closed and the inlet
            # path at rest (open at p = p_mc, or closed with p <= p_mc): one sub-step then
            # (only the pump drains the accumulator, linearly).
            idle = not outlet.energised and (p == p_mc or (inlet.energised and p <= p_mc))
            while t < segment_end:
                h = segment_end - t if idle else min(self.params.max_substep_s, segment_end - t)
                p, acc = self._substep(p, acc, p_mc, inlet.energised, outlet.energised, h)
                t = t + h if segment_end - (t + h) > 1e-15 else segment_end
            inlet, outlet = inlet.at(t), outlet.at(t)
        return HydraulicsState(t_end, p, acc, inlet, outlet, state.mode, state.next_logic_index)

    def pressure_rate_bar_s(self, state: HydraulicsState, master_bar: float) -> float:
        """dp/dt of the caliper with the valves as they are now [bar/s] (k·ΣQ)."""
        p = state.pressure_bar
        paths = self._active_paths(
            p, state.accumulator_cm3, master_bar, state.inlet.energised, state.outlet.energised
        )
        q = sum(x.factor * _signed_sqrt((x.source_bar - p) * PA_PER_BAR) for x in paths)
        return self.params.caliper_stiffness_pa_m3(p) * q / PA_PER_BAR

    def _active_paths(
        self, p_bar: float, acc_cm3: float, p_mc_bar: float, inlet_closed: bool, outlet_open: bool
    ) -> list[_Path]:
        """The paths that carry flow at ``p_bar``."""
        prm = self.params
        p_acc_bar = prm.accumulator_preload_bar + prm.accumulator_stiffness_bar_per_cm3 * acc_cm3
        # The inlet (open: both ways; closed: its check valve, out of the caliper only).
        paths = [_Path(p_mc_bar, self._c_in, fills=not inlet_closed, to_accumulator=False)]
        if outlet_open and acc_cm3 < prm.accumulator_capacity_cm3:
            paths.append(_Path(p_acc_bar, self._c_out, fills=False, to_accumulator=True))
        return [x for x in paths if x.source_bar < p_bar or (x.fills and x.source_bar > p_bar)]

    def _substep(
        self,
        p_bar: float,
        acc_cm3: float,
        p_mc_bar: float,
        inlet_closed: bool,
        outlet_open: bool,
        h: float,
    ) -> tuple[float, float]:
        prm = self.params
        active = self._active_paths(p_bar, acc_cm3, p_mc_bar, inlet_closed, outlet_open)
        if len(active) == 1:
            path = active[0]
            k = prm.caliper_stiffness_pa_m3(p_bar)
            # Exact for constant k: d√|p_s − p|/dt = −k·c/2 until the gap closes.
            u = math.sqrt(abs(path.source_bar - p_bar) * PA_PER_BAR) - 0.5 * k * path.factor * h
            gap_bar = max(u, 0.0) ** 2 / PA_PER_BAR
            p_new = path.source_bar + (gap_bar if path.source_bar < p_bar else -gap_bar)
        elif active:
            p_new = self._backward_euler(p_bar, active, h)
        else:
            p_new = p_bar
        outflow_cm3 = 0.0
        if any(x.to_accumulator for x in active):
            v_old = prm.caliper_volume_cm3(p_bar)
            if len(active) == 1:
                outflow_cm3 = v_old - prm.caliper_volume_cm3(p_new)
            else:
                outlet = next(x for x in active if x.to_accumulator)
                q = outlet.factor * _signed_sqrt((p_bar - outlet.source_bar) * PA_PER_BAR)
                outflow_cm3 = q * h / M3_PER_CM3
            room = prm.accumulator_capacity_cm3 - acc_cm3
            if outflow_cm3 > room:  # the accumulator's piston reaches its stop
                if len(active) == 1:
                    p_new = prm.caliper_pressure_bar(v_old - room)
                outflow_cm3 = room
        acc_new = max(acc_cm3 + outflow_cm3 - prm.pump_flow_cm3_s * h, 0.0)
        return max(p_new, 0.0), acc_new

    def _backward_euler(self, p_bar: float, paths: list[_Path], h: float) -> float:
        """Solve ``p' = p + h·k·Q(p')`` by bisection; Q falls with p', so the root is unique."""
        k_bar_per_m3_s = self.params.caliper_stiffness_pa_m3(p_bar) / PA_PER_BAR * h

        def residual(x: float) -> float:
            q = sum(
                c.factor * _signed_sqrt((c.source_bar - x) * PA_PER_BAR)
                for c in paths
                if c.source_bar < x or c.fills
            )
            return x - p_bar - k_bar_per_m3_s * q

        low = min(p_bar, *(c.source_bar for c in paths))
        high = max(p_bar, *(c.source_bar for c in paths))
        for _ in range(50):  # 2⁻⁵⁰ of a few hundred bar: below float resolution of p
            mid = 0.5 * (low + high)
            if residual(mid) > 0.0:
                high = mid
            else:
                low = mid
        return 0.5 * (low + high)


@dataclass(frozen=True, slots=True)
class _Path:
    """An open hydraulic path from the caliper to a pressure source."""

    source_bar: float
    factor: float  # Cd·A·√(2/ρ) [m³/s per √Pa]
    fills: bool  # may flow into the caliper (else only out of it)
    to_accumulator: bool


def _signed_sqrt(x: float) -> float:
    return math.copysign(math.sqrt(abs(x)), x)


def build_and_dump_rates_bar_s(
    params: HydraulicsParams | None = None, master_bar: float = 120.0, dt_s: float = 1e-4
) -> tuple[float, float]:
    """Mean build and dump rates of a full step [bar/s], from 10 % to 90 % of ``master_bar``.

    Build: from 0 bar, command = master (the inlet is open at rest: no dead time). Dump: from
    ``master_bar``, command 0; the dead time passes before the 90 % crossing, so it is not in
    the rate. Crossing times are resolved to ``dt_s``.
    """
    require_positive("master_bar", master_bar)
    modulator = ValveModulator(params)
    low, high = 0.1 * master_bar, 0.9 * master_bar

    def crossing_times(p0: float, cmd: float) -> tuple[float, float]:
        state = modulator.initial_state(p0)  # valves at rest, settled at p0
        marks: dict[float, float] = {}
        while len(marks) < 2 and state.t_s < 5.0:
            state = modulator.step(state, cmd, master_bar, dt_s)
            for level in (low, high):
                crossed = state.pressure_bar >= level if cmd > p0 else state.pressure_bar <= level
                if crossed and level not in marks:
                    marks[level] = state.t_s
        if len(marks) < 2:
            raise ParameterError("the step never crossed 10 % and 90 % within 5 s")
        return marks[low], marks[high]

    t10, t90 = crossing_times(0.0, master_bar)
    build = (high - low) / (t90 - t10)
    t_low, t_high = crossing_times(master_bar, 0.0)  # falling: 90 % is crossed first
    dump = (high - low) / (t_low - t_high)
    return build, dump
