"""Baseline: classic rule-based ABS, the build/hold/dump/reapply cycle of production logic.

The logic follows the control cycle of Bosch's ABS as described in the Bosch Automotive
Handbook and in Burckhardt's *Fahrwerktechnik: Radschlupf-Regelsysteme* (1993): a phase machine
driven by the wheel's angular deceleration (difference of wheel-speed samples, low-pass
filtered) and by the slip λ = (v − rω)/v, acting on the pressure command. It uses only what the
ECU receives (ω, v, the driver's pressure) and the sample period.

==========  =================================  ==============================================
phase       pressure command                   leaves when
==========  =================================  ==============================================
BUILD       first cycle: the driver's          ω̇ < −α_dec: HOLD (first cycle) or DUMP
            pressure; later: a quick step to   (later cycles, as Bosch's phase 8);
            a fraction of the last lock        λ > λ_dump(v): DUMP
            pressure, then a slow ramp
            (the pulse train of phase 7)
HOLD        the estimated wheel pressure,      λ > λ_dump(v): DUMP; ω̇ > −α_dec (the wheel
            frozen (Bosch phase 2)             caught itself): BUILD
DUMP        ramps down (outlet valve open)     ω̇ > 0 or λ < λ_release: REAPPLY (the wheel
                                               spins up again, so Tb < r·μ·Fz whatever the
                                               road; Bosch 3 → 4)
REAPPLY     the estimated wheel pressure,      ω̇ ≤ 0 (spin-up over), ω̇ > +α_acc seen and
            frozen while the wheel spins up    then ω̇ < +α_acc, or λ < λ_release: BUILD
            (Bosch phases 4–6)                 (phases 5–7); ω̇ < −α_dec or λ > λ_lock: DUMP
==========  =================================  ==============================================

Every BUILD of a later cycle ramps until the wheel decelerates past −α_dec (or its slip passes
λ_dump) again, so the command is the saw-tooth of production ABS: dump, hold, stepped reapply,
dump. The REAPPLY hold ends as soon as the wheel stops spinning up (ω̇ ≤ 0): a wheel at a
constant slip decelerates with the vehicle, ω̇ = (1 − λ)·v̇/r < 0, so from then on holding only
parks the wheel at a stable slip below the peak (on ice the spin-up never reaches +α_acc, and
without this exit the hold lasted seconds).

Thresholds, and why
-------------------
Accelerations are stated at the tyre's circumference in multiples of g and turned into wheel
angular accelerations through the nominal radius, α = k·g/r (1 g ≙ 32.7 rad/s² at r = 0.3 m):

- α_dec = 1.6 g/r: no road lets a car decelerate much above 1.2 g (peak μ of a good tyre on dry
  asphalt), so a wheel whose circumference decelerates faster than that is no longer following
  the vehicle, it is running down the unstable side of the μ–λ curve; the 0.4 g margin keeps
  measurement noise (a 0.01 rad/s wheel-speed quantum over 10 ms is 1 rad/s², 0.03 g at the
  circumference) from triggering it.
- α_acc = 1 g/r: a wheel spinning up faster than 1 g has its tyre torque well above the brake
  torque, it is back on the stable branch; when its acceleration falls below that it has nearly
  caught up with the vehicle and pressure may be reapplied.
- λ_dump = 0.25 (at and above v_c, below): past the optimum slip of dry and wet asphalt
  (0.1–0.2; 0.2 in the nominal model), so it acts only as a backstop when the deceleration rule
  was too late (low friction, where the deceleration at the peak is small); λ_lock = 0.4 ends a
  REAPPLY that is not recovering; λ_release = 0.1: a wheel back below it is safely on the
  stable branch.

Speed dependence
----------------
Past the peak of the μ–λ curve the slip runs away on its own: linearising J·ω̇ = r·μ·Fz − Tb
with λ = 1 − rω/v gives a growth rate σ = r²·Fz·|μ'|/(J·v), and for eq. (6) the steepest
unstable slope is |μ'| = μ0/(4λ0) (at λ = √3·λ0). The brake can only take its torque back with
its time constant τ, so below the critical speed where σ·τ = 1,

    v_c = r²·Fz·μ0·τ / (4·λ0·J) = r·kb·P_lock·τ / (4·λ0·J),

a wheel that has slid past the peak locks before a dump can act (the runaway is faster than the
brake), and the faster the lower the speed (σ ∝ 1/v). The logic estimates the road's friction
from the last lock pressure (r·μ0·Fz ≈ kb·P_lock; before the first lock the nominal μ0) and τ by
``pressure_model_time_constant_s``, and below v_c

- lowers λ_dump linearly in v from its high-speed value to the nominal optimum slip λ0: the slip
  margin past the peak that the wheel may use before the dump must shrink like 1/σ ∝ v;
- slows the reapply ramp in proportion to v/v_c: the overshoot of the wheel pressure above the
  peak at the moment the wheel is detected (ramp rate × detection delay) must shrink the same
  way, or the next dump is too late. This is the low-speed lock of the slow (0.3 s) brake.

With the Table 2 values and τ = 0.3 s, v_c is about 70 m/s on dry asphalt (above any initial
speed: the margins are always speed-scaled there) and about 20 m/s on ice. The ECU only knows
its modelled τ; against a faster brake the scaling is conservative (a slower ramp, an earlier
dump), the safe direction, like the pressure model's.

Pressure model
--------------
There is no pressure sensor at the wheel, so — as production ECUs do with their valve timing —
the logic keeps an estimate P̂ of the wheel pressure from its own commands, a first-order lag
with ``pressure_model_time_constant_s`` (exact zero-order-hold update). "Hold" means commanding
P̂: with a lagging brake, holding the *command* would let the wheel pressure keep rising to it.
The default 0.3 s is the nominal (Table 2) brake. Against a faster brake (0.03 s) the estimate
lags: a hold then lowers the wheel pressure to P̂ (the safe direction), and after a dump the
REAPPLY hold raises it again, which the re-dump rule of REAPPLY catches. The other mismatch (an
estimate faster than the brake) is the dangerous one: a hold would not stop the rise.
Regulation (``abs_active``, the stepped reapply) starts at the first DUMP: a first-cycle HOLD
can be a false alarm while the torque rises steeply and the wheel's own inertia decelerates it.

Rates: the dump ramp is 2000 bar/s (an outlet valve empties a caliper in tens of milliseconds);
the reapply first steps to ``reapply_fraction`` (0.7) of the estimated pressure at the last
lock, then ramps at that lock pressure per ``reapply_time_s`` (0.3 s) times min(1, v/v_c) (the
mean of a pulse train of inlet-valve openings), so the cycle period scales with the road's
friction level and the speed rather than being tuned to one road.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from ecu.control.gate import Gate, Inputs, passive_command, require_dt, sanitise
from ecu.control.types import Command, Measurement
from ecu.errors import require, require_positive
from ecu.model import NominalModel

Phase = Literal["build", "hold", "dump", "reapply"]


@dataclass(frozen=True, slots=True)
class RuleState:
    """The phase machine's memory.

    Attributes
    ----------
    phase
        Current phase.
    command_bar
        Pressure commanded at the last step.
    estimate_bar
        P̂, the modelled wheel pressure after the last command.
    lock_pressure_bar
        P̂ when the wheel last became unstable (0 before the first cycle).
    cycling
        True once the first instability was detected (ABS is regulating).
    spun_up
        In REAPPLY: the wheel's acceleration has exceeded +α_acc.
    handed_back
        The gate's hand-back latch.
    previous_wheel_speed_rad_s
        ω of the previous sample (None before the first).
    wheel_accel_rad_s2
        Filtered ω̇.
    """

    phase: Phase = "build"
    command_bar: float = 0.0
    estimate_bar: float = 0.0
    lock_pressure_bar: float = 0.0
    cycling: bool = False
    spun_up: bool = False
    handed_back: bool = False
    previous_wheel_speed_rad_s: float | None = None
    wheel_accel_rad_s2: float = 0.0


@dataclass(frozen=True, slots=True)
class RuleController:
    """Rule-based ABS (see the module docstring for the phase table and the thresholds).

    Parameters
    ----------
    model
        The ECU's nominal model (r, g, kb, the pressure limit).
    gate
        Activation rules (pedal, hand-back below 4 km/h, cap to the driver's demand).
    decel_threshold_g, accel_threshold_g
        −α_dec and +α_acc at the tyre's circumference, in multiples of g.
    dump_slip, lock_slip, release_slip
        λ_dump (at or above v_c), λ_lock and λ_release.
    dump_rate_bar_s
        Ramp of the command while dumping.
    reapply_fraction
        Quick step of the reapply, as a fraction of the last lock pressure.
    reapply_time_s
        The slow reapply ramp climbs one lock pressure in this time (at or above v_c; slower
        below, see the module docstring).
    pressure_model_time_constant_s
        Time constant of the wheel-pressure estimate; also the brake's τ in v_c.
    accel_filter_time_constant_s
        Low-pass filter of the differenced wheel speed.
    """

    model: NominalModel = field(default_factory=NominalModel)
    gate: Gate = field(default_factory=Gate)
    decel_threshold_g: float = 1.6
    accel_threshold_g: float = 1.0
    dump_slip: float = 0.25
    lock_slip: float = 0.4
    release_slip: float = 0.1
    dump_rate_bar_s: float = 2000.0
    reapply_fraction: float = 0.7
    reapply_time_s: float = 0.3
    pressure_model_time_constant_s: float = 0.3
    accel_filter_time_constant_s: float = 0.005

    def __post_init__(self) -> None:
        require_positive(
            self,
            ("decel_threshold_g", "accel_threshold_g", "dump_rate_bar_s", "reapply_time_s",
             "pressure_model_time_constant_s", "accel_filter_time_constant_s"),
        )  # fmt: skip
        require(
            0.0 < self.release_slip < self.dump_slip <= self.lock_slip < 1.0,
            "0 < release_slip < dump_slip <= lock_slip < 1",
        )
        require(0.0 <= self.reapply_fraction <= 1.0, "reapply_fraction must lie in [0, 1]")

    def initial_state(self) -> RuleState:
        """Rolling, not braking."""
        return RuleState()

    def _alpha(self, threshold_g: float) -> float:
        # k·g at the circumference is k·g/r at the hub (rad/s²).
        return threshold_g * self.model.gravity_m_s2 / self.model.wheel_radius_m

    def _wheel_accel(self, state: RuleState, inputs: Inputs, dt_s: float) -> float:
        previous = state.previous_wheel_speed_rad_s
        if previous is None:
            return 0.0
        raw = (inputs.wheel_speed_rad_s - previous) / dt_s
        alpha = 1.0 - math.exp(-dt_s / self.accel_filter_time_constant_s)
        return state.wheel_accel_rad_s2 + alpha * (raw - state.wheel_accel_rad_s2)

    def _critical_speed(self, lock_pressure_bar: float) -> float:
        """v_c (m/s), where the slip runaway past the peak matches the brake's time constant."""
        m = self.model
        if lock_pressure_bar > 0.0:
            peak_torque_nm = m.gain_nm_per_bar * lock_pressure_bar
        else:
            peak_torque_nm = m.wheel_radius_m * m.mu0 * m.normal_force_n
        return (
            m.wheel_radius_m
            * peak_torque_nm
            * self.pressure_model_time_constant_s
            / (4.0 * m.lambda0 * m.wheel_inertia_kg_m2)
        )

    def _speed_factor(self, state: RuleState, speed_m_s: float) -> float:
        """min(1, v/v_c): how much of the high-speed slip margin and ramp rate is safe."""
        v_c = self._critical_speed(state.lock_pressure_bar)
        return min(1.0, speed_m_s / v_c) if v_c > 0.0 else 1.0

    def _dump_slip(self, factor: float) -> float:
        """λ_dump(v): from the nominal optimum slip at standstill to λ_dump at v_c."""
        low = min(self.model.lambda0, self.dump_slip)
        return low + (self.dump_slip - low) * factor

    def _next_phase(
        self, state: RuleState, accel: float, slip: float, factor: float
    ) -> tuple[Phase, bool]:
        """The transition table of the module docstring; also returns the spun-up flag."""
        dump_slip = self._dump_slip(factor)
        decelerating = accel < -self._alpha(self.decel_threshold_g)
        fast_spin_up = accel > self._alpha(self.accel_threshold_g)
        phase = state.phase
        if phase == "build":
            if slip > dump_slip or (decelerating and state.cycling):
                return "dump", False
            return ("hold" if decelerating else "build"), False
        if phase == "hold":
            if slip > dump_slip:
                return "dump", False
            return ("hold" if decelerating else "build"), False
        if phase == "dump":
            # Until the wheel spins up again: only then is the brake torque below the tyre's
            # (J·ω̇ = r·μ·Fz − Tb − B·ω > 0), whatever the road; a decay of the deceleration
            # alone is not enough on ice, where the lock-up deceleration is barely above α_dec.
            # A wheel back below λ_release has recovered even if it still decelerates with the
            # vehicle (at low speed the spin-up can be over within one sample).
            recovered = accel > 0.0 or slip < self.release_slip
            return ("reapply" if recovered else "dump"), False
        # REAPPLY: a wheel falling again, or not recovering at all, needs more dumping.
        if decelerating or slip > self.lock_slip:
            return "dump", False
        spun_up = state.spun_up or fast_spin_up
        # The spin-up is over (ω̇ ≤ 0: the wheel no longer gains on the vehicle) or it peaked
        # above +α_acc: holding longer would only park the wheel at a stable slip.
        if slip < self.release_slip or accel <= 0.0 or (spun_up and not fast_spin_up):
            return "build", False
        return "reapply", spun_up

    def step(
        self, state: RuleState, measurement: Measurement, dt_s: float
    ) -> tuple[RuleState, Command]:
        """One sample of the phase machine."""
        require_dt(dt_s)
        inputs = sanitise(measurement)
        slip = self.model.slip(inputs.vehicle_speed_m_s, inputs.wheel_speed_rad_s)
        accel = self._wheel_accel(state, inputs, dt_s)
        mode, latched = self.gate.mode(inputs, state.handed_back)
        decay = math.exp(-dt_s / self.pressure_model_time_constant_s)
        if mode != "abs":
            command = passive_command(mode, inputs, self.model, slip)
            rest = RuleState(
                command_bar=command.pressure_bar,
                estimate_bar=command.pressure_bar
                + (state.estimate_bar - command.pressure_bar) * decay,
                handed_back=latched,
                previous_wheel_speed_rad_s=inputs.wheel_speed_rad_s,
                wheel_accel_rad_s2=accel,
            )
            return rest, command
        factor = self._speed_factor(state, inputs.vehicle_speed_m_s)
        phase, spun_up = self._next_phase(state, accel, slip, factor)
        # A first-cycle HOLD may be a false alarm (the wheel's inertia alone decelerates it
        # while the torque rises fast): regulation starts with the first DUMP.
        cycling = state.cycling or phase == "dump"
        lock = state.lock_pressure_bar
        estimate = state.estimate_bar
        if phase == "dump" and state.phase != "dump":
            lock = estimate  # the wheel pressure at which this wheel became unstable
        if phase == "dump":
            # Start the ramp from below the wheel pressure, or the first steps do nothing.
            pressure = min(state.command_bar, estimate) - self.dump_rate_bar_s * dt_s
        elif phase in ("hold", "reapply"):
            pressure = state.command_bar if phase == state.phase else estimate
        elif not cycling:
            pressure = self.model.max_pressure_bar  # first build: the driver's pressure (cap)
        elif state.phase != "build":
            pressure = max(estimate, self.reapply_fraction * lock)  # quick reapply step
        else:
            pressure = state.command_bar + factor * lock / self.reapply_time_s * dt_s
        driver = self.model.max_pressure_bar
        if self.gate.cap_to_driver:
            driver = min(inputs.driver_pressure_bar, driver)
        pressure = min(max(pressure, 0.0), driver)
        new_state = RuleState(
            phase=phase,
            command_bar=pressure,
            estimate_bar=pressure + (estimate - pressure) * decay,
            lock_pressure_bar=lock,
            cycling=cycling,
            spun_up=spun_up,
            handed_back=latched,
            previous_wheel_speed_rad_s=inputs.wheel_speed_rad_s,
            wheel_accel_rad_s2=accel,
        )
        torque = pressure * self.model.gain_nm_per_bar
        return new_state, Command(pressure, torque, cycling or phase == "hold", slip)
