"""Quarter-car braking dynamics (paper eqs. 1–4) and its fixed-step RK4 integrator.

State x = (v, ω, Tb, s): vehicle speed [m/s], wheel speed [rad/s], actuator brake torque [N m],
travelled distance [m]. With Fz = m g and μ = μ(λ, v) of the road at the current place:

- wheel, eq. (1): J ω̇ = r μ Fz − B ω − Tb for ω > 0. The brake only opposes rotation (ERRATA):
  a locked wheel (ω = 0) stays locked while the brake can hold it, Tb ≥ r μ Fz, and otherwise
  spins up with J ω̇ = r μ Fz − Tb. It never spins backwards.
- vehicle, eq. (2): m v̇ = −μ Fz − C v²; the car does not roll backwards (v ≥ 0).
- actuator, eq. (3): τ Ṫb = kb Pb − Tb, Pb held between commands.
- ṡ = v.

Crossings of ω = 0, v = 0, a surface boundary and (optionally) the stop speed are located inside
the step by regula falsi on the step length, so the clamps act at the crossing instant rather
than at the next step boundary.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from plant.actuator import ActuatorParams
from plant.errors import InputError
from plant.params import VehicleParams
from plant.road import Road, constant
from plant.tyre import DRY, FrictionModel, PaperFriction
from plant.vehicle_fast import RollingConstants, Vector, rolling_steps

STOP_SPEED_M_S = 4.0 / 3.6
"""The run ends at 4 km/h (paper section 5; ABS hands back to the driver below it)."""

SLIP_SPEED_FLOOR_M_S = 1e-3
"""Slip denominator floor [m/s]: below 1 mm/s the slip fades to 0 instead of dividing by 0."""

DEFAULT_STEP_S = 2e-3
"""Default largest integration step [s], chosen by a convergence test.

Criterion: the largest step (of 4, 2, 1, 0.5 ms) at which, against a 0.125 ms reference, the
stopping distance 80 → 4 km/h changes by < 0.01 mm (1 % of the 1 mm requirement) and the slip
along the stop by < 1e-6, in six scenarios: full-pressure lock and an ideal slip-holding loop
(τ = 0.3 s and 0.03 s), dry and icy. Measured (tests/plant/test_convergence.py re-checks it):
distance errors at 4/2/1/0.5 ms ≤ 9.1e-3/2.9e-3/1.0e-4/1.3e-4 mm (the lock cases plateau at the
event-location tolerance), slip errors ≤ 4.2e-6/2.3e-7/1.3e-8/7.9e-10, i.e. the 16× per halving
of RK4. 4 ms fails the slip criterion, so 2 ms. At 2 ms the free-rolling slip dynamics (rate
r² Fz μ'(0)/(J v) ≈ 1.85e3/v s⁻¹ dry) are inside RK4's stability region for v ≳ 1.9 m/s;
below that :meth:`QuarterCar.step` subdivides the step automatically.
"""

_RK4_STABLE_HK = 2.0
"""Largest h·k per substep; RK4's real-axis stability limit is 2.785, 2.0 keeps a margin."""

_MAX_SUBSTEPS = 100_000

Sink = Callable[["State"], None]


@dataclass(frozen=True, slots=True)
class State:
    """Quarter-car state at one instant.

    Attributes
    ----------
    t_s : float
        Time [s].
    v_m_s : float
        Vehicle speed v [m/s], ≥ 0.
    omega_rad_s : float
        Wheel angular speed ω [rad/s], ≥ 0.
    torque_nm : float
        Actuator brake torque Tb [N m] (the caliper's torque; a locked wheel transmits less,
        see :meth:`QuarterCar.applied_brake_torque_nm`).
    distance_m : float
        Distance travelled since the start [m].
    """

    t_s: float
    v_m_s: float
    omega_rad_s: float
    torque_nm: float
    distance_m: float


def slip_ratio(v_m_s: float, omega_rad_s: float, wheel_radius_m: float) -> float:
    """Longitudinal slip, eq. (4), λ = (v − rω)/v, made safe as v → 0.

    The denominator is max(v, rω, 1 mm/s): identical to eq. (4) while braking (rω ≤ v, v ≥
    1 mm/s), bounded in [−1, 1] when the wheel is faster than the car, and 0 at standstill
    instead of 0/0. A locked wheel (ω = 0) of a moving car has slip exactly 1 at any speed, so a
    sliding car stops in finite time rather than creeping below 1 mm/s.
    """
    if omega_rad_s <= 0.0 and v_m_s > 0.0:
        return 1.0
    wheel_m_s = wheel_radius_m * omega_rad_s
    den = v_m_s
    if wheel_m_s > den:
        den = wheel_m_s
    if den < SLIP_SPEED_FLOOR_M_S:
        den = SLIP_SPEED_FLOOR_M_S
    return (v_m_s - wheel_m_s) / den


class QuarterCar:
    """The quarter-car plant: parameters, road, and a fixed-step RK4 integrator.

    Parameters
    ----------
    vehicle : VehicleParams
        Mass, inertia, radius, drag, bearing friction (Table 2 by default).
    actuator : ActuatorParams
        Brake actuator (τ = 0.3 s, 10 N m/bar, 1200 N m by default).
    road : Road
        Surface profile (constant dry road, μ0 = 0.85, by default).
    """

    def __init__(
        self,
        vehicle: VehicleParams | None = None,
        actuator: ActuatorParams | None = None,
        road: Road | None = None,
    ) -> None:
        self.vehicle = vehicle if vehicle is not None else VehicleParams()
        self.actuator = actuator if actuator is not None else ActuatorParams()
        self.road = road if road is not None else constant(DRY)
        p = self.vehicle
        self._m = p.mass_kg
        self._j = p.wheel_inertia_kg_m2
        self._r = p.wheel_radius_m
        self._c = p.drag_coeff_kg_m
        self._b = p.bearing_friction_nm_s
        self._fz = p.normal_force_n
        self._tau = self.actuator.time_constant_s
        # Slip-dynamics stiffness is k ≈ r² Fz |μ'| / (J · den); this is its numerator per |μ'|.
        self._stiff = self._r * self._r * self._fz / self._j
        # The fast path (plant.vehicle_fast) covers one eq. (6) surface everywhere.
        segments = self.road.segments
        model = segments[0][1] if type(self.road) is Road and len(segments) == 1 else None
        self._rolling: RollingConstants | None = None
        if type(model) is PaperFriction:
            lam0 = model.lambda0
            self._rolling = RollingConstants(
                self._r,
                self._fz,
                self._b,
                self._j,
                self._c,
                self._m,
                self._tau,
                2.0 * model.mu0 * lam0,
                lam0 * lam0,
                self._stiff,
                model.max_slope,
                SLIP_SPEED_FLOOR_M_S,
                _RK4_STABLE_HK,
                _MAX_SUBSTEPS,
            )

    # ----------------------------------------------------------------- public helpers
    def initial_state(self, v0_m_s: float, t_s: float = 0.0, torque_nm: float = 0.0) -> State:
        """A free-rolling start at ``v0_m_s`` (ω = v0/r, slip 0) with brake torque ``torque_nm``."""
        v0 = float(v0_m_s)
        if not math.isfinite(v0) or v0 < 0.0:
            raise InputError(f"v0_m_s must be finite and >= 0, got {v0_m_s!r}")
        tb = float(torque_nm)
        if not math.isfinite(tb) or not 0.0 <= tb <= self.actuator.max_torque_nm:
            raise InputError(f"torque_nm must be in [0, max_torque_nm], got {torque_nm!r}")
        return State(float(t_s), v0, v0 / self._r, tb, 0.0)

    def slip(self, state: State) -> float:
        """True slip λ of ``state`` (eq. 4, safe as v → 0; see :func:`slip_ratio`)."""
        return slip_ratio(state.v_m_s, state.omega_rad_s, self._r)

    def friction_model(self, state: State) -> FrictionModel:
        """The road surface under the wheel at ``state``."""
        return self.road.friction(state.t_s, state.distance_m)

    def mu(self, state: State) -> float:
        """Friction coefficient μ(λ, v) acting at ``state``."""
        model = self.friction_model(state)
        return model.mu(self.slip(state), state.v_m_s)

    def applied_brake_torque_nm(self, state: State) -> float:
        """Brake torque actually acting on the wheel [N m].

        Equal to Tb while the wheel turns. A locked wheel held by the brake transmits only the
        tyre torque r μ Fz (static friction in the caliper), not the larger Tb; this is the
        torque of the impulse identity (:func:`plant.limits.torque_impulse_residual`).
        """
        tb = state.torque_nm
        if state.omega_rad_s > 0.0:
            return tb
        tyre_nm = self._r * self.mu(state) * self._fz
        return min(tb, max(tyre_nm, 0.0))

    def derivatives(self, t_s: float, x: Vector, pressure_bar: float) -> Vector:
        """Right-hand side f(t, x, u) of eqs. (1)–(3) with the lock and standstill clamps.

        Parameters
        ----------
        t_s : float
            Time [s] (selects the road surface of a time-based profile).
        x : tuple of float
            (v [m/s], ω [rad/s], Tb [N m], s [m]).
        pressure_bar : float
            Brake pressure held at the actuator input [bar].

        Returns
        -------
        tuple of float
            (v̇ [m/s²], ω̇ [rad/s²], Ṫb [N m/s], ṡ [m/s]).
        """
        target = self.actuator.target_torque_nm(pressure_bar)
        model = self.road.friction(t_s, x[3])
        return self._rates(x[0], x[1], x[2], target, model)

    # ----------------------------------------------------------------- integration
    def step(self, state: State, pressure_bar: float, dt_s: float) -> State:
        """Advance ``state`` by one RK4 step of ``dt_s`` [s] at a held ``pressure_bar``.

        Events inside the step (wheel lock, standstill, a change of surface) are landed on
        exactly; where the wheel dynamics are stiff (v → 0) the step is subdivided.
        """
        dt = float(dt_s)
        if not math.isfinite(dt) or dt <= 0.0:
            raise InputError(f"dt_s must be finite and > 0, got {dt_s!r}")
        target = self.actuator.target_torque_nm(pressure_bar)
        x = (state.v_m_s, state.omega_rad_s, state.torque_nm, state.distance_m)
        t_end = state.t_s + dt
        x, t, _ = self._integrate(x, state.t_s, t_end, target, None)
        return State(t, *x)

    def advance(
        self,
        state: State,
        pressure_bar: float,
        until_t_s: float,
        max_step_s: float = DEFAULT_STEP_S,
        *,
        stop_speed_m_s: float | None = None,
        sink: Sink | None = None,
    ) -> State:
        """Integrate at a held pressure from ``state.t_s`` to exactly ``until_t_s``.

        The interval is cut into the fewest equal steps no longer than ``max_step_s``; the
        returned state has ``t_s == until_t_s`` exactly. A command arriving mid-interval is
        applied by advancing to its arrival time first, then calling again with the new pressure.

        Parameters
        ----------
        state : State
            Start state.
        pressure_bar : float
            Pressure held at the actuator input over the whole interval [bar].
        until_t_s : float
            End time [s], ≥ ``state.t_s``.
        max_step_s : float
            Largest step [s] (default :data:`DEFAULT_STEP_S`).
        stop_speed_m_s : float, optional
            If given, stop early where v falls to this speed (e.g. :data:`STOP_SPEED_M_S`): the
            crossing is located inside the step and the returned state has v equal to it (within
            1e-12 m/s). A state already at or below it is returned unchanged.
        sink : callable, optional
            Called with the state after every step (for recording a trace).

        Returns
        -------
        State
            The state at ``until_t_s``, or at the stop-speed crossing.

        Raises
        ------
        InputError
            Negative or non-finite pressure, step or end time before the start.
        """
        h_max = float(max_step_s)
        if not math.isfinite(h_max) or h_max <= 0.0:
            raise InputError(f"max_step_s must be finite and > 0, got {max_step_s!r}")
        until = float(until_t_s)
        t0 = state.t_s
        if not math.isfinite(until) or until < t0:
            raise InputError(f"until_t_s={until_t_s!r} is before the state time {t0!r}")
        target = self.actuator.target_torque_nm(pressure_bar)
        return self.advance_target(state, target, until, h_max, stop_speed_m_s, sink)

    def advance_target(
        self,
        state: State,
        target_nm: float,
        until_t_s: float,
        max_step_s: float,
        stop_speed_m_s: float | None = None,
        sink: Sink | None = None,
    ) -> State:
        """:meth:`advance` from its validated arguments, the pressure as its target torque.

        The plant node's per-event path: it checks its inputs once (a command is range-checked by
        the codec, the step by :class:`plant.config.PlantConfig`) and keeps the target torque
        of the held command, so each call skips the checks and ``target_torque_nm``.
        ``advance`` itself ends here: the same steps, the same bits.
        """
        until = until_t_s
        h_max = max_step_s
        target = target_nm
        t0 = state.t_s
        if stop_speed_m_s is not None and state.v_m_s <= stop_speed_m_s:
            return state
        span = until - t0
        if span == 0.0:
            return state
        # (1 − 1e-12) keeps 0.01/0.001 = 10.000000000000002 at 10 steps.
        n = max(1, math.ceil(span / h_max * (1.0 - 1e-12)))
        x = (state.v_m_s, state.omega_rad_s, state.torque_nm, state.distance_m)
        t = t0
        # The fast path (plant.vehicle_fast) holds for a single eq. (6) surface from t, s >= 0
        # (no boundary ahead); a step it declines (an event, a stage outside v, ω > 0) is
        # taken by _integrate, the reference.
        rolling = self._rolling if t0 >= 0.0 <= x[3] else None
        step_sink = None if sink is None else (lambda t_s, y: sink(State(t_s, *y)))
        k = 1
        while k <= n:
            if rolling is not None:
                x, t, k = rolling_steps(
                    rolling, x, t, k, n, t0, until, span, target, stop_speed_m_s, step_sink
                )
                if k > n:
                    break
            t_end = until if k == n else t0 + span * k / n
            x, t, stopped = self._integrate(x, t, t_end, target, stop_speed_m_s)
            if sink is not None:
                sink(State(t, *x))
            if stopped:
                break
            k += 1
        return State(t, *x)

    # ----------------------------------------------------------------- internals
    def _rates(self, v: float, w: float, tb: float, target: float, model: FrictionModel) -> Vector:
        r = self._r
        if w <= 0.0 and v > 0.0:
            lam = 1.0  # locked and sliding (as slip_ratio)
        else:
            wheel = r * w
            den = v if v > wheel else wheel
            if den < SLIP_SPEED_FLOOR_M_S:
                den = SLIP_SPEED_FLOOR_M_S
            lam = (v - wheel) / den
        fx = model.mu(lam, v) * self._fz
        if w > 0.0:
            w_dot = (r * fx - self._b * w - tb) / self._j
        else:
            # Locked: the caliper holds the wheel unless the tyre torque exceeds Tb.
            spin = r * fx - tb
            w_dot = spin / self._j if spin > 0.0 else 0.0
        if v > 0.0:
            v_dot = -(fx + self._c * v * v) / self._m
            s_dot = v
        else:
            # Stopped: friction cannot push the car backwards; a driven wheel (μ < 0) may pull it.
            v_dot = -fx / self._m if fx < 0.0 else 0.0
            s_dot = 0.0
        return (v_dot, w_dot, (target - tb) / self._tau, s_dot)

    def _rk4(self, x: Vector, h: float, target: float, model: FrictionModel) -> Vector:
        v, w, tb, s = x
        if v == 0.0 and w == 0.0:
            # At rest slip and μ are 0, so no force acts: only the actuator moves, exactly.
            tb_end = target + (tb - target) * math.exp(-h / self._tau)
            return (0.0, 0.0, tb_end, s)
        den = max(v, self._r * w, SLIP_SPEED_FLOOR_M_S)
        n = 1
        # A locked wheel has no slip dynamics; otherwise bound the stiffness of eq. (12).
        hk = 0.0 if w <= 0.0 else h * self._stiff * model.max_slope / den
        if hk > _RK4_STABLE_HK:
            n = min(_MAX_SUBSTEPS, math.ceil(hk / _RK4_STABLE_HK))
        hs = h / n
        half = 0.5 * hs
        rates = self._rates
        for _ in range(n):
            a1, b1, c1, d1 = rates(v, w, tb, target, model)
            a2, b2, c2, d2 = rates(v + half * a1, w + half * b1, tb + half * c1, target, model)
            a3, b3, c3, d3 = rates(v + half * a2, w + half * b2, tb + half * c2, target, model)
            a4, b4, c4, d4 = rates(v + hs * a3, w + hs * b3, tb + hs * c3, target, model)
            sixth = hs / 6.0
            v += sixth * (a1 + 2.0 * (a2 + a3) + a4)
            w += sixth * (b1 + 2.0 * (b2 + b3) + b4)
            tb += sixth * (c1 + 2.0 * (c2 + c3) + c4)
            s += sixth * (d1 + 2.0 * (d2 + d3) + d4)
        return (v, w, tb, s)

    def _integrate(
        self, x: Vector, t: float, t_end: float, target: float, stop_speed: float | None
    ) -> tuple[Vector, float, bool]:
        """Integrate to ``t_end`` as one step, splitting it only at events.

        Returns the new state vector, the time reached and whether the stop speed was reached.
        """
        road = self.road
        by_time = road.basis == "time"
        for _ in range(16):  # at most a handful of events per step
            remaining = t_end - t
            if remaining <= 0.0:
                break
            model = road.friction(t, x[3])
            boundary = road.next_change(t, x[3])
            h = remaining
            lands_on_boundary = False
            if by_time and boundary is not None and boundary < t_end:
                h = boundary - t
                lands_on_boundary = True
            trial = self._rk4(x, h, target, model)
            # Each event: (component index, threshold, sign making g > 0 before the crossing).
            events: list[tuple[int, float, float, bool]] = []
            if x[1] > 0.0 and trial[1] < 0.0:
                events.append((1, 0.0, 1.0, False))
            if x[0] > 0.0 and trial[0] < 0.0:
                events.append((0, 0.0, 1.0, False))
            if stop_speed is not None and x[0] > stop_speed >= trial[0]:
                events.append((0, stop_speed, 1.0, True))
            if not by_time and boundary is not None and x[3] < boundary <= trial[3]:
                events.append((3, boundary, -1.0, False))
            if not events:
                x = self._clamped(trial)
                t = boundary if lands_on_boundary and boundary is not None else t_end
                continue
            best: tuple[float, int, float, bool] | None = None
            for index, threshold, sign, is_stop in events:
                h_event = self._crossing(x, h, target, model, index, threshold, sign)
                if best is None or h_event < best[0]:
                    best = (h_event, index, threshold, is_stop)
            assert best is not None
            h_event, index, threshold, is_stop = best
            landed = list(self._rk4(x, h_event, target, model))
            landed[index] = threshold
            x = self._clamped((landed[0], landed[1], landed[2], landed[3]))
            t = t + h_event if h_event < remaining else t_end
            if is_stop:
                return x, t, True
        return x, t_end, False

    @staticmethod
    def _clamped(x: Vector) -> Vector:
        # Removes round-off below zero only; real crossings were located by _crossing.
        v, w, tb, s = x
        return (v if v > 0.0 else 0.0, w if w > 0.0 else 0.0, tb if tb > 0.0 else 0.0, s)

    def _crossing(
        self,
        x: Vector,
        h: float,
        target: float,
        model: FrictionModel,
        index: int,
        threshold: float,
        sign: float,
    ) -> float:
        """Step length at which component ``index`` reaches ``threshold`` (Illinois method)."""
        a, fa = 0.0, sign * (x[index] - threshold)
        b = h
        fb = sign * (self._rk4(x, h, target, model)[index] - threshold)
        tol = 1e-12 * max(1.0, abs(threshold))
        c = b
        side = 0
        for _ in range(100):
            if fa == fb:
                break
            c = b - fb * (b - a) / (fb - fa)
            fc = sign * (self._rk4(x, c, target, model)[index] - threshold)
            if abs(fc) <= tol or b - a <= 1e-15 * h:
                break
            if fc > 0.0:
                a, fa = c, fc
                if side == -1:
                    fb *= 0.5
                side = -1
            else:
                b, fb = c, fc
                if side == 1:
                    fa *= 0.5
                side = 1
        return c
