"""The plant node: the quarter car on the wire.

Frames in, frames out, time passed in (``now_ns``); see docs/INTERFACES.md "Nodes".

- ``on_tick(now)`` integrates the physics to exactly ``now`` and publishes ``WHEEL_SPEED``,
  ``BRAKE_DEMAND`` and ``PLANT_STATE`` when due (schedules ``phase + k * period``; a late tick
  sends one frame of each due message and returns to the schedule).
- ``on_frame(BRAKE_PRESSURE_CMD, now)`` integrates to ``now``, then takes the command, held
  until the next one. The command is supervised: CRC, length and range (the codec), alive
  counter (a repeated counter or a jump above ``max_delta_counter`` is rejected, the reference
  resynchronised as in AUTOSAR E2E Profile 1; a repeated counter with other bytes than the
  command that set it is a ``conflict``, two senders of commands, and ends the held command's
  control: the hydraulics follow the driver for :data:`CONFLICT_HOLDOFF_PERIODS` command periods
  after the last one, as after more than :data:`SEQUENCE_ERRORS_MAX` counter errors and
  conflicts among the last :data:`SEQUENCE_WINDOW_COMMANDS` commands); a ``PressureCmd`` in the
  DBC's range but below 0 or not finite (a DBC of the user's own may allow it) is a ``range``
  rejection too. With SecOC on (``secoc``, :mod:`dbc.secoc`) the command is authenticated
  (freshness and MAC) after length and CRC and before its range and counter are looked at, and
  ``BRAKE_DEMAND`` is sent secured. A rejected command changes nothing but a hold-off's end of
  control and is counted (``rejected``: crc, length, range, repeated, conflict, counter, auth,
  resync: refused unsearched while unsynchronised, the resynchronisation budget short). Frames
  of other ids are ignored before anything else: they neither advance the integration nor drop a
  prepared tick, and a rejected command that holds nothing off does neither either: no junk,
  forged or stale frame, nor its timing, moves the plant's physics.
  A frame on an id the plant itself sends (:func:`published_ids`) is counted
  (``foreign_on_own_ids``): the node never receives its own frames (a wall runner drops its
  echoes, a simulated bus does not deliver them), so it came from another sender on our ids,
  a bus conflict or a spoofer, and the ECU saw its inputs besides ours.
- Hydraulics (:mod:`plant.hydraulics`): the ECU controls only with a command that has
  ``AbsActive`` 1 and ``PressureCmdInvalid`` 0 and has not timed out; the wheel pressure then
  builds towards min(command, driver) (``hydraulics_authority="conventional"``, the default:
  a modulator can hold or dump, never exceed the master cylinder) or towards the command
  (``"brake-by-wire"``). Otherwise (before the first command, ``AbsActive`` 0, or after a
  timeout) it follows the driver's pressure, as a hydraulic unit does with its valves
  de-energised, whatever ``PressureCmd`` says.
- Command timeout: no valid command for ``command_timeout_factor`` times the nominal
  ``BRAKE_PRESSURE_CMD`` period (threshold included); each time a held command times out
  before the next one (or the end of the stop) is counted (``command_timeouts``: an ECU that
  went silent or late after it had commanded).
- The physics is cut exactly at the timeout instant, at the driver profile's breakpoints and,
  with conventional hydraulics, where the driver's ramp crosses the held command; so on every
  piece the wheel pressure is either the command (one constant) or the driver's, and on a
  driver ramp the pressure is held per integration step at its mid-step value (the step's
  mean pressure).
- With the valve hydraulics (``hydraulics="valves"``) the modulator and its torque coupling
  step on a fixed grid of the plant's time (multiples of ``max_step_s``) and its logic decides
  on its own (:mod:`plant.valves`): where frames cut the integration changes neither, only the
  car's own integration ends a step there.
- ``finished`` once the vehicle is at 4 km/h (the crossing located inside the integration
  step) or the run time is up; nothing is published after.
- ``prepare(deadline)`` (optional, for a wall-clock runner with time to spare) integrates ahead
  to the next deadline and makes that tick's frames, and keeps both aside; ``on_tick`` at that
  deadline returns the frames as they are, a later one integrates on from the deadline and
  encodes at its own instant. A frame coming in between drops the preparation (``on_frame``).

Per event the common case (after the driver's last breakpoint, no timeout inside the interval,
command held, no trace) is one call of :meth:`QuarterCar.advance_target` with the target torque
of the pressure applied once the driver's pedal has settled: the same steps as ``advance``,
without its checks and the segment lists, once per frame and tick.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from mypy_extensions import mypyc_attr

from dbc.codec import Codec
from dbc.database import signal_range
from dbc.e2e import CounterStatus, counter_status
from dbc.errors import CrcError, FrameError, LengthError, RangeError
from dbc.frame import Frame
from dbc.schedule import cycle_time_ns, next_due_ns
from dbc.secoc import FreshnessReceiver, FreshnessTransmitter, SecOcContext
from plant.config import PlantConfig
from plant.errors import ParameterError
from plant.hydraulics import Authority, applied_pressure_bar, follows_command
from plant.instruments import (
    Instruments,
)
from plant.sensors import SensorEncoder
from plant.valves import HydraulicsState, ValveModulator
from plant.vehicle import STOP_SPEED_M_S, QuarterCar, State

# In arbitration (id) order; LONG_ACCEL only with vehicle_speed "estimated" (then first).
_PUBLISHED = ("WHEEL_SPEED", "BRAKE_DEMAND", "PLANT_STATE")

# What _advance changes: state, time, finished, stop time, stopping distance.
_Advanced = tuple[State, int, bool, float | None, float | None]

# The tick at a prepared deadline: its frames, the schedules, counters and BRAKE_DEMAND's
# last freshness value (None without SecOC) after it.
_Ticked = tuple[list[Frame], list[int], list[int], int | None]

# advance() lands v on 4 km/h within 1e-12 m/s: at or below this, the stop speed is reached.
_STOP_REACHED_M_S = STOP_SPEED_M_S + 1e-9

#: After a conflict, or a sequence window that trips (below), no command sets the brake for
#: this many ``BRAKE_PRESSURE_CMD`` periods after the last such frame: valid commands are taken
#: (held, timed) without controlling, the hydraulics follow the driver. As many periods as the
#: ECU's receive supervision asks of a failed message (``ecu.config.EcuConfig.recovery_frames``).
#: Time, not a count of commands: a spoofer cannot burn it with a burst of its own.
CONFLICT_HOLDOFF_PERIODS = 5
#: The plant's window over the commands' alive counters, as the ECU's error window
#: (``ecu.config.EcuConfig``: 10 frames, more than 2 errors): more than
#: :data:`SEQUENCE_ERRORS_MAX` counter errors and conflicts among the last
#: :data:`SEQUENCE_WINDOW_COMMANDS` commands judged holds the brake off too. A spoofer that
#: steps the counter by 2 ahead of the ECU makes every ECU command a counter error, never a
#: conflict; one burst of lost commands makes one.
SEQUENCE_WINDOW_COMMANDS = 10
SEQUENCE_ERRORS_MAX = 2


@dataclass(frozen=True, slots=True)
class _CouplingStep:
    """A grid step of the valve hydraulics, integrated ahead: its end [s], the modulator's
    state there, the brake torque held over it [N·m] and the modulator's command [bar]."""

    end_s: float
    hydraulics: HydraulicsState
    torque_nm: float
    command_bar: float


@dataclass(frozen=True, slots=True)
class TraceSample:
    """The plant after one integration step (for metrics and figures)."""

    t_s: float
    v_m_s: float
    omega_rad_s: float
    torque_nm: float
    slip: float
    applied_pressure_bar: float
    commanded_pressure_bar: float | None


TraceSink = Callable[[TraceSample], None]


def command_timeout_ns(config: PlantConfig, codec: Codec) -> int:
    """How long a command holds: ``command_timeout_factor`` times ``BRAKE_PRESSURE_CMD``'s
    nominal period (the DBC's ``GenMsgCycleTime``); no valid command for that long (threshold
    included) and the hydraulics follow the driver."""
    return config.command_timeout_factor * cycle_time_ns(codec, "BRAKE_PRESSURE_CMD", None)


def published_messages(config: PlantConfig) -> tuple[str, ...]:
    """The messages a plant of ``config`` sends, in arbitration order (``LONG_ACCEL`` only with
    ``vehicle_speed`` "estimated")."""
    return ("LONG_ACCEL", *_PUBLISHED) if config.vehicle_speed == "estimated" else _PUBLISHED


def published_ids(config: PlantConfig, codec: Codec) -> frozenset[int]:
    """The (11-bit) frame ids of :func:`published_messages` in ``codec``'s DBC."""
    return frozenset(codec.frame_id(name) for name in published_messages(config))


def wire_range_problems(config: PlantConfig, codec: Codec) -> list[str]:
    """What the plant of ``config`` would send outside ``codec``'s DBC ranges in its run: the
    car's start speed (``VehicleSpeed``, when measured), the wheel's (``WheelSpeed``, free
    rolling: v0 / r) and the driver's peak pressure (``DriverPressure``, the profile's largest
    value at its breakpoints: it is piecewise linear). The car only slows, so these bound what
    the ideal sensors send; a value beyond a range anyway is sent at its end, invalid and
    counted (:mod:`plant.sensors`). Empty: the ranges carry the run."""
    v0 = config.initial_speed_m_s
    driver = config.driver
    sent = [
        ("WheelSpeed", v0 / config.vehicle.wheel_radius_m, "rad/s", "the wheel's start speed"),
        (
            "DriverPressure",
            max(driver.pressure_at(t) for t in (0.0, *driver.breakpoints_s)),
            "bar",
            "the driver's peak pressure",
        ),
    ]
    if config.vehicle_speed == "measured":
        sent.insert(0, ("VehicleSpeed", v0, "m/s", "the start speed"))
    problems = []
    for signal, value, unit, what in sent:
        message = "BRAKE_DEMAND" if signal == "DriverPressure" else "WHEEL_SPEED"
        low, high = signal_range(codec.database, message, signal)
        if not low <= value <= high:
            problems.append(
                f"the plant would send {value:.4g} {unit} ({what}) in {message}.{signal}, "
                f"outside its DBC range [{low:g}, {high:g}]"
            )
    return problems


def require_wire_ranges(config: PlantConfig, codec: Codec) -> None:
    """Raise :class:`ParameterError` (one line) if :func:`wire_range_problems` finds any."""
    problems = wire_range_problems(config, codec)
    if problems:
        raise ParameterError("; ".join(problems))


# Compiled by tools/native: subclassed by interpreted code (tests), which needs this.
@mypyc_attr(allow_interpreted_subclasses=True)
class PlantNode:
    """The quarter-car vehicle as a node (see the module docstring).

    Parameters
    ----------
    config
        Node configuration.
    codec
        Shared codec (a new one by default).
    trace
        Called with a :class:`TraceSample` after every integration step.
    secoc
        SecOC on: the key and freshness counters; ``BRAKE_PRESSURE_CMD`` is verified and
        ``BRAKE_DEMAND`` secured (module docstring). None (default): off, fields sent 0.
    """

    def __init__(
        self,
        config: PlantConfig | None = None,
        *,
        codec: Codec | None = None,
        trace: TraceSink | None = None,
        secoc: SecOcContext | None = None,
    ) -> None:
        self.config = cfg = config if config is not None else PlantConfig()
        self._codec = codec if codec is not None else Codec()
        require_wire_ranges(cfg, self._codec)
        self.car = QuarterCar(cfg.vehicle, cfg.actuator, cfg.road)
        self._sensors = SensorEncoder(self._codec, self.car)
        self._trace = trace
        self._state: State = self.car.initial_state(cfg.initial_speed_m_s)
        self._t_ns = 0
        self._periods = {
            "WHEEL_SPEED": cycle_time_ns(self._codec, "WHEEL_SPEED", cfg.wheel_speed_period_ns),
            "BRAKE_DEMAND": cycle_time_ns(self._codec, "BRAKE_DEMAND", cfg.brake_demand_period_ns),
            "PLANT_STATE": cycle_time_ns(self._codec, "PLANT_STATE", cfg.plant_state_period_ns),
        }
        self._instruments: Instruments | None = None
        self._makers: list[Callable[[State], Frame | None]] = [
            self._wheel_speed_frame,
            self._brake_demand_frame,
            self._plant_state_frame,
        ]
        self._due_at = [
            cfg.wheel_speed_phase_ns,
            cfg.brake_demand_phase_ns,
            cfg.plant_state_phase_ns,
        ]
        if cfg.wheel_sensor != "ideal" or cfg.vehicle_speed != "measured":
            self._instruments = Instruments(
                self._codec,
                self.car,
                self._state,
                wheel_sensor=cfg.wheel_sensor,
                vehicle_speed=cfg.vehicle_speed,
                tone_wheel=cfg.tone_wheel,
                accelerometer=cfg.accelerometer,
                wheel_speed_period_s=self._periods["WHEEL_SPEED"] / 1e9,
            )
        published = list(published_messages(cfg))
        if cfg.vehicle_speed == "estimated":
            self._periods["LONG_ACCEL"] = cycle_time_ns(
                self._codec, "LONG_ACCEL", cfg.long_accel_period_ns
            )
            self._makers.insert(0, self._long_accel_frame)
            self._due_at.insert(0, cfg.long_accel_phase_ns)
        # The schedules of the published messages, as lists in their order: read after every
        # event.
        self._period_at = [self._periods[name] for name in published]
        self._counters = [0, 0, 0]  # alive counters of WHEEL_SPEED, BRAKE_DEMAND, LONG_ACCEL
        self._modulator: ValveModulator | None = None
        # With the valves: their state at the coupling grid instant the car is at or past
        # (_valve_segment), the step from there integrated ahead, and that instant's index.
        self._hydraulics: HydraulicsState | None = None
        self._coupling: _CouplingStep | None = None
        self._coupling_index = 0
        if cfg.hydraulics == "valves":
            self._modulator = ValveModulator(cfg.valves)
            self._hydraulics = self._modulator.initial_state(0.0, self._state.t_s)
            self._coupling_index = math.floor(self._state.t_s / cfg.max_step_s)
        self.command_timeout_ns = command_timeout_ns(cfg, self._codec)
        self._cmd_id = self._codec.frame_id("BRAKE_PRESSURE_CMD")
        self._own_ids = published_ids(cfg, self._codec)
        #: Frames received on an id this plant sends (module docstring): another sender's.
        self.foreign_on_own_ids = 0
        # Held commands that timed out before the next one came (command_timeouts).
        self._timeouts_before = 0
        self._cmd_decoder = self._codec.decoder("BRAKE_PRESSURE_CMD")
        # The encoders of the published messages.
        self._wheel_speed_encoder = self._codec.encoder("WHEEL_SPEED")
        self._brake_demand_encoder = self._codec.encoder("BRAKE_DEMAND")
        self._plant_state_encoder = self._codec.encoder("PLANT_STATE")
        self._long_accel_encoder = (
            self._codec.encoder("LONG_ACCEL") if cfg.vehicle_speed == "estimated" else None
        )
        spec = self._codec.e2e_spec("BRAKE_PRESSURE_CMD")
        if spec is None:
            raise ParameterError("BRAKE_PRESSURE_CMD must be E2E protected in the DBC")
        self._modulus = spec.counter_modulus
        if cfg.max_delta_counter >= self._modulus:
            raise ParameterError(f"max_delta_counter must be below {self._modulus}")
        self._max_delta_counter = cfg.max_delta_counter
        signals = {
            s.name for s in self._codec.database.get_message_by_name("BRAKE_PRESSURE_CMD").signals
        }
        missing = {"PressureCmd", "AbsActive", "PressureCmdInvalid"} - signals
        if missing:
            raise ParameterError(
                f"BRAKE_PRESSURE_CMD lacks {', '.join(sorted(missing))} in the DBC"
            )
        self._cmd_bar: float | None = None
        # The pressure the ECU controls to (AbsActive 1 and PressureCmdInvalid 0), None when the
        # last command hands back to the driver.
        self._control_bar: float | None = None
        # Its target torque (the actuator's steady state), computed once per accepted command:
        # every integration segment under the command applies it.
        self._control_target_nm = 0.0
        self._cmd_valid_ns: int | None = None
        # The timeout instant of the last valid command, in ns and in s (computed once).
        self._timeout_at_ns: int | None = None
        self._timeout_at_s: float | None = None
        # prepare(): (deadline, state it started from, the result of _advance(deadline),
        # trace samples it produced, the tick at the deadline or None if finished), or None.
        self._prepared: tuple[int, State, _Advanced, list[TraceSample], _Ticked | None] | None = (
            None
        )
        self._target_of = self.car.actuator.target_torque_nm
        self._authority: Authority = cfg.hydraulics_authority
        # Conventional hydraulics cut the integration where the driver's ramp crosses the command.
        self._capped_by_driver = cfg.hydraulics_authority == "conventional"
        self._cmd_counter: int | None = None
        # The bytes of the command that set _cmd_counter (a repeat of other bytes conflicts).
        self._cmd_data = b""
        # No command controls before this instant (a conflict, or the sequence window tripped).
        self._holdoff_until_ns = -1
        self._holdoff_ns = CONFLICT_HOLDOFF_PERIODS * cycle_time_ns(
            self._codec, "BRAKE_PRESSURE_CMD", None
        )
        #: Hold-offs armed (:data:`CONFLICT_HOLDOFF_PERIODS`): a conflict, or the sequence
        #: window tripped; above 0 the driver braked for a while whatever the ECU commanded.
        self.holdoffs = 0
        # The last commands judged by their counter: True a counter error or a conflict.
        self._sequence: deque[bool] = deque(maxlen=SEQUENCE_WINDOW_COMMANDS)
        # The timeout instant the SecOC receiver was last resynchronised for.
        self._resynced_for: int | None = None
        self.rejected: dict[str, int] = dict.fromkeys(
            ("crc", "length", "range", "repeated", "conflict", "counter", "auth", "resync"), 0
        )
        self.secoc = secoc
        self._cmd_rx: FreshnessReceiver | None = None
        self._demand_tx: FreshnessTransmitter | None = None
        if secoc is not None:
            cmd_spec = self._codec.secoc_spec("BRAKE_PRESSURE_CMD")
            demand_spec = self._codec.secoc_spec("BRAKE_DEMAND")
            if cmd_spec is None or demand_spec is None:
                raise ParameterError(
                    "SecOC on, but BRAKE_PRESSURE_CMD and BRAKE_DEMAND are not both secured"
                )
            self._cmd_rx = secoc.receiver(cmd_spec)
            self._demand_tx = secoc.transmitter(demand_spec)
        self.commands_accepted = 0
        self._finished = False
        # Constant for the run (the config is frozen): read once, used on every event.
        self._max_duration_ns = cfg.max_duration_ns
        self._breakpoints_s = tuple(cfg.driver.breakpoints_s)
        self._last_breakpoint_s = max(self._breakpoints_s, default=-math.inf)
        self._driver = cfg.driver
        self._max_step_s = cfg.max_step_s
        self.stop_time_s: float | None = None
        self.stopping_distance_m: float | None = None
        self._preparable = self._modulator is None and (
            self._instruments is None or not self._instruments.stateful
        )

    # ------------------------------------------------------------------ introspection
    @property
    def finished(self) -> bool:
        """True once the car is at 4 km/h or the run time is up."""
        return self._finished

    @property
    def state(self) -> State:
        """Physical state at :attr:`time_ns` (or at the 4 km/h crossing)."""
        return self._state

    @property
    def time_ns(self) -> int:
        """The instant the physics has been advanced to."""
        return self._t_ns

    @property
    def commanded_pressure_bar(self) -> float | None:
        """The last valid command's ``PressureCmd``, None before the first."""
        return self._cmd_bar

    def ecu_controls(self, t_ns: int) -> bool:
        """True if the ECU controls the hydraulics at ``t_ns``: the last valid command has
        ``AbsActive`` 1 and ``PressureCmdInvalid`` 0 and has not timed out."""
        return self._control_bar is not None and self.command_active(t_ns)

    def command_active(self, t_ns: int) -> bool:
        """True if the last valid command still holds at ``t_ns`` (not timed out)."""
        return (
            self._cmd_valid_ns is not None and t_ns < self._cmd_valid_ns + self.command_timeout_ns
        )

    @property
    def command_timeouts(self) -> int:
        """Held commands that timed out (no valid command for :attr:`command_timeout_ns`,
        threshold included) before the next valid one or before the physics' present instant
        (:attr:`state`'s time: the stop's end once finished): 0 while the ECU commanded
        without a gap, or never commanded."""
        timeout_at = self._timeout_at_ns
        expired = timeout_at is not None and round(self._state.t_s * 1e9) >= timeout_at
        return self._timeouts_before + int(expired)

    @property
    def applied_pressure_bar(self) -> float:
        """Pressure the hydraulics build towards now (:mod:`plant.hydraulics`): the command
        (capped by the driver's in conventional hydraulics) while the ECU controls, else the
        driver's."""
        control = self._control_bar if self.command_active(self._t_ns) else None
        return applied_pressure_bar(
            self._authority, control, self._driver.pressure_at(self._t_ns / 1e9)
        )

    # ------------------------------------------------------------------ node protocol
    def next_deadline_ns(self) -> int | None:
        """Next publishing instant, command-timeout instant or end of the run."""
        if self._finished:
            return None
        # A loop, not min(): compiled, these are native compares, where min() of a list is
        # the generic builtin over boxed ints (asked after every event: docs/BENCHMARKS.md).
        due_at = self._due_at
        best = due_at[0]
        for due in due_at:
            if due < best:
                best = due
        timeout_at = self._timeout_at_ns
        if timeout_at is not None and self._t_ns < timeout_at < best:
            best = timeout_at  # command_active(now) and earlier
        limit = self._max_duration_ns
        if limit is not None and limit < best:
            best = limit
        return best

    @property
    def saturated(self) -> dict[str, int]:
        """Measurements sent at their DBC range's end (invalid where they have a validity
        bit), by ``MESSAGE.signal``: none while the DBC's ranges carry the run."""
        counts = dict(self._sensors.saturated)
        if self._instruments is not None:
            for name, count in self._instruments.saturated.items():
                counts[name] = counts.get(name, 0) + count
        return counts

    @property
    def instruments(self) -> Instruments | None:
        """The tone wheel and accelerometer when configured (None: ideal sensors)."""
        return self._instruments

    @property
    def hydraulics(self) -> HydraulicsState | None:
        """The valve modulator's state at the last instant of its coupling grid (multiples of
        ``max_step_s``) the car has reached, at or before :attr:`time_ns` (None with the lag
        hydraulics)."""
        return self._hydraulics

    @property
    def caliper_pressure_bar(self) -> float | None:
        """The valve modulator's caliper pressure at that instant (None with the lag
        hydraulics)."""
        return None if self._hydraulics is None else self._hydraulics.pressure_bar

    def prepare(self, deadline_ns: int) -> None:
        """Integrate ahead to ``deadline_ns`` and keep the result for the tick there (optional).

        Exactly what ``on_tick(deadline_ns)`` would integrate, from the same state, kept aside
        (trace samples included) and the node left as it was. The next ``on_tick(now)`` with
        ``now >= deadline_ns`` takes it if no frame was delivered since; a tick after the
        deadline then integrates on from it, i.e. with one more cut of the integration at the
        deadline (as a frame arriving there would make). ``on_frame`` drops it.

        The frames of a tick at exactly the deadline are made here too (signals, alive
        counters, CRC, the schedules after it): that tick only returns them. A late tick must
        send the state of its own instant, so it encodes as an unprepared one does (it does not
        reuse a prepared frame whose raw values have not changed: that is no cheaper than the
        codec's encode, docs/BENCHMARKS.md, "Measurements behind the code").

        With a stateful sensor (tone wheel, accelerometer) or the valve hydraulics it does
        nothing: their state is not set aside, so ``on_tick`` integrates as it would unprepared.
        """
        self._prepared = None
        if self._finished or deadline_ns <= self._t_ns or not self._preparable:
            return
        before = self._snapshot()
        trace = self._trace
        samples: list[TraceSample] = []
        if trace is not None:
            self._trace = samples.append
        try:
            self._advance(deadline_ns)
            after = self._snapshot()
        finally:
            self._trace = trace
            self._restore(before)
        ticked: _Ticked | None = None
        if not after[2]:
            due_at, counters = self._due_at, self._counters
            self._due_at, self._counters = due_at[:], counters[:]
            tx = self._demand_tx
            freshness = None if tx is None else tx.latest
            try:
                frames = self._publish(deadline_ns, after[0])
                ticked = (
                    frames,
                    self._due_at,
                    self._counters,
                    None if tx is None else tx.latest,
                )
            finally:
                self._due_at, self._counters = due_at, counters
                if tx is not None and freshness is not None:
                    # Values of a frame that is never sent are not used: given again later.
                    tx.latest = freshness
        self._prepared = (deadline_ns, before[0], after, samples, ticked)

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Advance to ``now_ns`` and publish every message that is due."""
        prepared = self._prepared
        if prepared is not None:
            self._prepared = None
            deadline, start, after, samples, ticked = prepared
            if start is self._state and deadline <= now_ns:
                self._restore(after)
                if self._trace is not None:
                    for sample in samples:
                        self._trace(sample)
                if ticked is not None and now_ns == deadline:
                    # The tick prepare() made, schedules, counters and freshness included.
                    self._due_at, self._counters = ticked[1], ticked[2]
                    tx = self._demand_tx
                    if tx is not None and ticked[3] is not None:
                        tx.latest = ticked[3]
                    return ticked[0]
        self._advance(now_ns)
        if self._finished:
            return []
        return self._publish(now_ns, self._state)

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Take a valid ``BRAKE_PRESSURE_CMD`` (advancing to ``now_ns`` first); ignore others.

        A frame of another id, or a command that is rejected, changes nothing but the rejection
        counts: not even where the integration is cut, nor the prepared tick. Only a command
        taken advances the integration to its arrival.
        """
        if frame.is_extended_id or frame.arbitration_id != self._cmd_id:
            if not frame.is_extended_id and frame.arbitration_id in self._own_ids:
                self.foreign_on_own_ids += 1
            return []
        if self._finished:
            return []
        timeout_at = self._timeout_at_ns
        if (
            self._cmd_rx is not None
            and timeout_at is not None
            and now_ns >= timeout_at
            and self._resynced_for != timeout_at
        ):
            # Timed out: the ECU may have run on further than 8 bits bridge (dbc.secoc). Once
            # per timeout: a frame that fails (forged, garbage) must not reopen the window.
            self._cmd_rx.resynchronise()
            self._resynced_for = timeout_at
        try:
            decoded = self._cmd_decoder.decode(frame)
        except CrcError:
            self.rejected["crc"] += 1
            return []
        except RangeError:
            # Authenticated first: a forged out-of-range command is an auth rejection.
            verifier = self._cmd_rx
            if verifier is not None and not verifier.accept(frame.data, now_ns):
                self.rejected["resync" if verifier.search_refused else "auth"] += 1
            else:
                self.rejected["range"] += 1
            return []
        except (LengthError, FrameError):
            self.rejected["length"] += 1
            return []
        verifier = self._cmd_rx
        if verifier is not None and not verifier.accept(frame.data, now_ns):
            # Discarded before its counter or pressure is looked at: it changes nothing.
            self.rejected["resync" if verifier.search_refused else "auth"] += 1
            return []
        signals = decoded.signals
        bar = float(signals["PressureCmd"])
        if not (bar >= 0.0 and math.isfinite(bar)):
            # In its DBC's range (a DBC of the user's own may reach below 0) but no pressure a
            # brake can apply: rejected as out of range, before its counter is looked at.
            self.rejected["range"] += 1
            return []
        counter = decoded.counter
        last, self._cmd_counter = self._cmd_counter, counter
        # (a secured command by its authentic PDU: the same values with a new freshness value
        # and MAC authenticated as the ECU's, no second sender)
        data = frame.data if verifier is None else frame.data[: verifier.spec.authentic_length]
        previous, self._cmd_data = self._cmd_data, data
        if counter is not None:
            status = counter_status(last, counter, self._modulus, self._max_delta_counter)
            if status is CounterStatus.REPEATED:
                if data == previous:
                    self.rejected["repeated"] += 1  # a duplicate
                    return []
                # The same counter with other bytes: two senders of commands, one of them a
                # spoofer that sent the next counter before the ECU. Which one is the ECU's
                # cannot be told, so neither holds: the hydraulics follow the driver until
                # the next valid command.
                self.rejected["conflict"] += 1
                self._sequence.append(True)
                self._hold_off(now_ns)
                return []
            if status is CounterStatus.WRONG_SEQUENCE:
                self.rejected["counter"] += 1
                self._sequence.append(True)
                if sum(self._sequence) > SEQUENCE_ERRORS_MAX:
                    self._hold_off(now_ns)
                return []
            self._sequence.append(False)
        # Valid: the plant integrates up to now, where the command takes over. A rejected frame
        # returned above without touching the integration or the prepared tick.
        self._prepared = None
        self._advance(now_ns)
        if self._finished:
            return []
        self._cmd_bar = bar
        controls = (
            signals["AbsActive"] == 1
            and signals["PressureCmdInvalid"] == 0
            and now_ns >= self._holdoff_until_ns  # (two senders lately: not trusted yet)
        )
        self._control_bar = bar if controls else None
        if controls:
            self._control_target_nm = self._target_of(bar)
        if timeout_at is not None and now_ns >= timeout_at:
            self._timeouts_before += 1
        self._cmd_valid_ns = now_ns
        self._timeout_at_ns = timeout_at = now_ns + self.command_timeout_ns
        self._timeout_at_s = timeout_at / 1e9
        self.commands_accepted += 1
        return []

    # ------------------------------------------------------------------ internals
    def _publish(self, now_ns: int, state: State) -> list[Frame]:
        """One frame of each message of _PUBLISHED due at ``now_ns``, in its order.

        Moves the schedules and counters on; ``on_tick``'s, and ``prepare``'s on copies of them.
        """
        out: list[Frame] = []
        for index, make_frame in enumerate(self._makers):
            due = self._due_at[index]
            if now_ns >= due:
                self._due_at[index] = next_due_ns(due, self._period_at[index], now_ns)
                frame = make_frame(state)
                if frame is not None:
                    out.append(frame)
        return out

    def _wheel_speed_frame(self, state: State) -> Frame:
        instruments = self._instruments
        signals = (
            self._sensors.wheel_speed(state)
            if instruments is None
            else instruments.wheel_speed(state)
        )
        frame = self._wheel_speed_encoder.encode(signals, self._counters[0])
        self._counters[0] += 1
        return frame

    def _long_accel_frame(self, state: State) -> Frame:
        assert self._instruments is not None and self._long_accel_encoder is not None
        frame = self._long_accel_encoder.encode(self._instruments.long_accel(), self._counters[2])
        self._counters[2] += 1
        return frame

    def _brake_demand_frame(self, state: State) -> Frame | None:
        """None: no SecOC freshness value left (counted in its transmitter); not sent."""
        signals = self._sensors.brake_demand(self._driver.pressure_at(state.t_s))
        frame = self._brake_demand_encoder.encode(signals, self._counters[1])
        self._counters[1] += 1
        tx = self._demand_tx
        return frame if tx is None else tx.secure(frame)

    def _plant_state_frame(self, state: State) -> Frame:
        return self._plant_state_encoder.encode(self._sensors.plant_state(state))

    def _snapshot(self) -> _Advanced:
        return (self._state, self._t_ns, self._finished, self.stop_time_s, self.stopping_distance_m)

    def _restore(self, saved: _Advanced) -> None:
        (self._state, self._t_ns, self._finished, self.stop_time_s, self.stopping_distance_m) = (
            saved
        )

    def _advance(self, now_ns: int) -> None:
        """Integrate to ``now_ns``; a time at or before the current one changes nothing."""
        if self._finished or now_ns <= self._t_ns:
            return
        limit = self._max_duration_ns
        until_ns = now_ns if limit is None or now_ns < limit else limit
        t1 = until_ns / 1e9
        state = self._state
        t0 = state.t_s
        timeout_s = self._timeout_at_s
        if t0 >= self._last_breakpoint_s and (timeout_s is None or not t0 < timeout_s < t1):
            reached = self._integrate(t1)  # nothing to cut at
        else:
            inside = [t for t in self._breakpoints_s if t0 < t < t1]
            if timeout_s is not None and t0 < timeout_s < t1:
                inside.append(timeout_s)
            control = self._control_bar
            if (
                control is not None
                and self._capped_by_driver
                and timeout_s is not None
                and self._modulator is None
            ):
                # Where min(command, driver) switches between the two while the command holds.
                inside.extend(self._driver.level_crossings_s(control, t0, min(t1, timeout_s)))
            points = sorted({*inside, t1}) if inside else [t1]
            reached = any(self._integrate(end) for end in points)
        if reached:
            self._finished = True
            self.stop_time_s = self._state.t_s
            self.stopping_distance_m = self._state.distance_m
            return
        self._t_ns = until_ns
        if limit is not None and until_ns >= limit:
            self._finished = True

    def _hold_off(self, now_ns: int) -> None:
        """Two senders of commands, or a sequence the ECU alone does not make: from
        ``now_ns`` the held command no longer controls, nor any for
        :data:`CONFLICT_HOLDOFF_PERIODS` periods."""
        self._holdoff_until_ns = now_ns + self._holdoff_ns
        self.holdoffs += 1
        self._release_control(now_ns)

    def _release_control(self, now_ns: int) -> None:
        """From ``now_ns`` the held command no longer controls the hydraulics (they follow
        the driver, as after ``AbsActive`` 0); it still counts as held for the timeout."""
        self._prepared = None
        self._advance(now_ns)
        if not self._finished:
            self._control_bar = None

    def _integrate(self, end_s: float) -> bool:
        """One piece of :meth:`_advance`: :meth:`_segment`, or :meth:`_valve_segment` with the
        valve modulator."""
        return self._segment(end_s) if self._modulator is None else self._valve_segment(end_s)

    def _segment(self, end_s: float) -> bool:
        """Integrate to ``end_s`` with one pressure source; True if 4 km/h was reached.

        The segment has no breakpoint, timeout or crossing of the command inside (``_advance``
        cuts there), so the source over all of it is decided at its midpoint: the held command,
        or the driver's pressure (a constant or one linear ramp).
        """
        start = self._state.t_s
        timeout_s = self._timeout_at_s
        control = self._control_bar
        h = self._max_step_s
        driver = self._driver
        if (
            control is not None
            and timeout_s is not None
            and start < timeout_s
            and follows_command(self._authority, control, driver.pressure_at(0.5 * (start + end_s)))
        ):
            # The command is the wheel pressure over the whole segment: one call.
            self._state = self.car.advance_target(
                self._state,
                self._control_target_nm,
                end_s,
                h,
                STOP_SPEED_M_S,
                self._sink(control),
            )
            # advance() stops early at the crossing, landing v on 4 km/h within 1e-12 m/s.
            return self._state.t_s < end_s or self._state.v_m_s <= _STOP_REACHED_M_S
        # The driver's pressure: no control, or a conventional modulator whose command is above it.
        if driver.is_constant(start, end_s):
            spans = [(start, end_s)]
        else:
            n = max(1, math.ceil((end_s - start) / h * (1.0 - 1e-12)))
            spans = [
                (start + (end_s - start) * k / n, start + (end_s - start) * (k + 1) / n)
                for k in range(n)
            ]
            spans[-1] = (spans[-1][0], end_s)
        for a, b in spans:
            pressure = driver.pressure_at(0.5 * (a + b))
            # advance() without its argument checks: target_torque_nm checks the pressure.
            self._state = self.car.advance_target(
                self._state,
                self._target_of(pressure),
                b,
                h,
                STOP_SPEED_M_S,
                self._sink(pressure),
            )
            if self._state.t_s < b or self._state.v_m_s <= _STOP_REACHED_M_S:
                return True
        return False

    def _valve_segment(self, end_s: float) -> bool:
        """:meth:`_segment` with the valve modulator: True if 4 km/h was reached.

        The hydraulics and their torque coupling step on a fixed grid, the multiples of
        ``max_step_s`` (plant time), so that where frames cut the integration changes neither
        (the modulator's logic has its own fixed instants, :mod:`plant.valves`). A grid step
        ``[g, g + max_step_s]`` is integrated whole when the car enters it: the modulator's
        command is the pressure the ECU controls to if its command holds at ``g``, else the
        driver's (valves at rest: the caliper follows the master cylinder); the
        master-cylinder pressure is the driver's at the grid step's midpoint. The brake
        torque over the grid step is kb times its mean caliper pressure (the trapezoid of its
        ends), held: the car's lag state is set to that torque with the same target, so eq.
        (3) does not act. A cut inside a grid step (``end_s``) only ends the car's piece there.
        """
        modulator = self._modulator
        assert modulator is not None
        h = self._max_step_s
        while True:
            step = self._coupling
            if step is None:
                step = self._coupling = self._coupling_step(modulator, h)
            s = self._state
            piece_end = min(end_s, step.end_s)
            held = State(s.t_s, s.v_m_s, s.omega_rad_s, step.torque_nm, s.distance_m)
            self._state = self.car.advance_target(
                held, step.torque_nm, piece_end, h, STOP_SPEED_M_S, self._sink(step.command_bar)
            )
            if self._state.t_s < piece_end or self._state.v_m_s <= _STOP_REACHED_M_S:
                return True
            if piece_end == step.end_s:
                self._hydraulics, self._coupling = step.hydraulics, None
                self._coupling_index += 1
            if piece_end == end_s:
                return False

    def _coupling_step(self, modulator: ValveModulator, h: float) -> _CouplingStep:
        """The hydraulics over the grid step from ``self._hydraulics`` (:meth:`_valve_segment`)."""
        hyd = self._hydraulics
        assert hyd is not None
        start = hyd.t_s
        grid_end = (self._coupling_index + 1) * h
        timeout_s = self._timeout_at_s
        control = self._control_bar
        master = self._driver.pressure_at(0.5 * (start + grid_end))
        controls = control is not None and timeout_s is not None and start < timeout_s
        command = control if controls and control is not None else master
        end = modulator.step(hyd, command, master, grid_end - start)
        torque = self._target_of(0.5 * (hyd.pressure_bar + end.pressure_bar))
        return _CouplingStep(grid_end, end, torque, command)

    def _sink(self, applied_bar: float) -> Callable[[State], None] | None:
        trace = self._trace
        instruments = self._instruments
        feed = instruments.feed if instruments is not None and instruments.stateful else None
        if trace is None:
            return feed
        commanded = self._cmd_bar
        slip = self.car.slip

        def record(state: State) -> None:
            if feed is not None:
                feed(state)
            trace(
                TraceSample(
                    state.t_s,
                    state.v_m_s,
                    state.omega_rad_s,
                    state.torque_nm,
                    slip(state),
                    applied_bar,
                    commanded,
                )
            )

        return record
