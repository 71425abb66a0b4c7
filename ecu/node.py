"""The ECU node: receive supervision, state machine, control step, pressure command, status.

Frames in, frames out, time passed in (``now_ns``); see docs/INTERFACES.md "Nodes".

Consumed messages: ``WHEEL_SPEED`` and ``BRAKE_DEMAND``, and ``LONG_ACCEL`` when the ECU
estimates the vehicle speed (``vehicle_speed="estimated"``, below). Every other frame (the plant's
logging frame, the ECU's own status, unknown ids, background traffic, extended ids) is ignored:
not an error, not counted, it changes nothing. The ECU never decodes the plant's ground truth.

Triggering:

- ``"event"``: one control step per valid ``WHEEL_SPEED``; ``dt`` is the time since the previous
  valid one (receive times), clamped to [``min_dt_factor``, ``timeout_factor``] x the expected
  period: a burst of two frames must not make a derivative explode, and a gap longer than the
  timeout is a fault anyway. The first step uses the expected period. With
  ``step_dt="counter"`` the step is instead the alive-counter delta to the previous valid
  ``WHEEL_SPEED`` times the expected period (see :class:`EcuConfig`): the sender's sample
  spacing, which receive jitter does not move.
- ``"time"``: a control step at ``phase_ns + k * period_ns`` (k >= 0) with the latest valid
  sample (zero-order hold) and ``dt = period_ns``.

States (:class:`~ecu.status.EcuState`): INIT until every consumed message has arrived valid
(no ``BRAKE_PRESSURE_CMD`` is sent: the hydraulic unit stays released, the driver brakes);
STANDBY or ACTIVE after each control step as the controller sets ``abs_active`` (the controller
hands back to the driver below about 4 km/h); FAULT while a consumed message is *failed*
(:mod:`ecu.supervision`: a receive timeout, or more than ``max_errors_in_window`` errors among
its last ``error_window_frames`` frames) until it has had ``recovery_frames`` consecutive valid
frames. A single rejected frame (a lost pair, a duplicate, a bad CRC) is counted and changes
nothing, and control goes on with the last valid data. In FAULT the controller is not stepped
and the command hands back to the driver (``AbsActive = 0``, on which the hydraulic unit follows
the driver's own pressure); its ``PressureCmd`` is the latest driver pressure while
``BRAKE_DEMAND`` is not failed (``PressureCmdInvalid = 0``: only ``WHEEL_SPEED`` failed, the
demand is current), else 0 with ``PressureCmdInvalid = 1``: an ECU whose ``BRAKE_DEMAND`` has
failed does not know the driver's pressure and does not claim it. It is sent after any control step
(a valid ``WHEEL_SPEED`` in event mode, a task step in time mode) and, from ``on_tick``, at
``BRAKE_PRESSURE_CMD``'s DBC cycle time (``GenMsgCycleTime``): one at the instant FAULT begins,
then every cycle after the last command sent. So the hand-back to the driver never depends on
the hydraulic unit's own command timeout, also when ``WHEEL_SPEED`` (the event trigger) stops.

Vehicle speed: ``"measured"`` (default) takes ``VehicleSpeed`` of ``WHEEL_SPEED`` (both validity
bits must be 1). ``"estimated"`` never reads ``VehicleSpeed`` (only ``WheelSpeedValid`` is
checked): every valid ``WHEEL_SPEED`` steps the reference-speed filter of
:mod:`ecu.speed_estimator` with the wheel speed, the latest valid ``LONG_ACCEL`` sample and the
time since the previous valid ``WHEEL_SPEED`` (clamped as the event trigger's dt), and the
controller gets the estimate as its vehicle speed. ``LONG_ACCEL`` is supervised as the other
consumed messages (CRC, counter, ``LongAccelValid``, timeout at its own DBC period): its failure
is a FAULT. The filter runs on through a FAULT (on the held sample; it is a function of the
measurements, and restarting it from a slipping wheel would start it low). After each step the
ECU sends ``ECU_SPEED_ESTIMATE`` (the estimate, whether the wheel was used, the learnt offset,
the time since the wheel was last used), behind the command. The filter is told when the brake
is released: the slip controller has commanded at most ``release_max_bar`` (``AbsActive`` 1)
for ``release_hold_s``, long enough for the actuator to have dumped; a wheel rolling with the
body then resynchronises the estimate (the release phases of :mod:`ecu.speed_estimator`). Not
a torque threshold on the nominal model: with the ECU's dry μ0 on ice it would call a locking
brake released.

Restart on recovery: the controller's state was built on data that has since proven
unreliable and has not tracked the wheel through the fault (integrators, filters, the
friction estimate, the hand-back latch), so it restarts from ``initial_state()``. The one
exception, with ``recovery_keeps_reference`` (default), is the slip reference λd of eq. (24)
(FBL, FBL+PID, PI): it is a function of the time since ABS engaged, not of any measurement,
so it is not stale; it is advanced by the time spent in FAULT (exact ZOH step) instead of
restarting from λd = 0. Restarting it would make the controller first drive the slip back
towards 0, releasing the brake it has just got back, and re-ramp with a = 10 s⁻¹ (a few
tenths of a second of under-braking per fault). A reference that never started (λd = 0: ABS
had not engaged) stays at 0.

Controller faults: a control step (``step``, or ``begin_step`` and ``end_step``) that raises an
arithmetic error (``ArithmeticError``: overflow, division by zero; ``ValueError``: a math
domain error), or whose ``pressure_bar`` is not a finite number, does not end the ECU. It is
counted (:attr:`EcuNode.controller_faults`, the error in :attr:`EcuNode.last_controller_error`)
and is a FAULT as above: the step's command is the FAULT command (the driver's pressure,
``AbsActive`` 0), sent at once and then every cycle, and the controller is not stepped for the
next ``recovery_frames`` control steps; then it restarts as on recovery. ``ECU_STATUS`` shows
``EcuState`` FAULT and ``FaultSinceLastStatus``, no fault bit (none of them is this). The
configuration's checks (:data:`ecu.model.PLAUSIBLE_RANGES`) keep the shipped controllers'
formulas finite; this is the defence behind them, at no cost to a step that succeeds.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from mypy_extensions import mypyc_attr

from dbc.codec import Codec
from dbc.database import signal_range
from dbc.errors import CrcError, FrameError, RangeError
from dbc.frame import Frame
from dbc.message_codec import MessageDecoder
from dbc.schedule import cycle_time_ns, next_due_ns
from dbc.secoc import FreshnessReceiver, FreshnessTransmitter, SecOcContext
from ecu.config import EcuConfig
from ecu.control import Command, Measurement, make_controller
from ecu.errors import require
from ecu.model import NominalModel
from ecu.reference import ReferenceModel
from ecu.speed_estimator import SpeedEstimate, SpeedEstimator, SpeedEstimatorParams
from ecu.status import EcuState, StatusEncoder
from ecu.supervision import FAULT_BIT, Reason, RxSupervisor, SupervisionConfig

_VALIDITY = {
    "WHEEL_SPEED": ("WheelSpeedValid", "VehicleSpeedValid"),
    "BRAKE_DEMAND": (),
    "LONG_ACCEL": ("LongAccelValid",),
}
# Estimated vehicle speed: VehicleSpeed is never read, so its validity bit is not either.
_ESTIMATED_WHEEL_VALIDITY = ("WheelSpeedValid",)

# A consumed message: its supervisor, is it WHEEL_SPEED, its SecOC receiver (None: not secured,
# or SecOC off), is it LONG_ACCEL, its decoder.
_Consumed = tuple[RxSupervisor, bool, FreshnessReceiver | None, bool, MessageDecoder]


def _pressure_max(codec: Codec) -> float:
    """The DBC maximum of ``PressureCmd``: commands are clamped to it, so it must exist."""
    signal = codec.database.get_message_by_name("BRAKE_PRESSURE_CMD").get_signal_by_name(
        "PressureCmd"
    )
    maximum = signal.maximum
    require(
        maximum is not None and maximum > 0,
        f"BRAKE_PRESSURE_CMD.PressureCmd needs a positive DBC maximum, got {maximum!r}",
    )
    assert maximum is not None
    return float(maximum)


# Compiled by tools/native: subclassed by interpreted code (tests), which needs this.
@mypyc_attr(allow_interpreted_subclasses=True)
class EcuNode:
    """The ABS ECU as a node (see the module docstring).

    Parameters
    ----------
    config
        Node configuration.
    codec
        Shared codec (a new one by default).
    controller
        A ready controller object instead of ``make_controller(config.controller, ...)``
        (tests, custom laws); the status still reports ``config.controller``.
    secoc
        SecOC on (:mod:`dbc.secoc`): the key and freshness counters. The ECU then verifies
        every secured consumed message (``BRAKE_DEMAND``) after its length and CRC and before
        anything else, discarding an unauthentic frame as ``Reason.AUTH`` (counted, and in
        ``ECU_STATUS.AuthFailures``), secures every ``BRAKE_PRESSURE_CMD``, and supervises
        the secured messages as on a hostile bus: their CRC, length and auth rejections fail
        them only through the timeout (:mod:`ecu.supervision`; ``WHEEL_SPEED``, not secured,
        keeps its error window). None (default): no SecOC, the fields are sent 0.
    """

    def __init__(
        self,
        config: EcuConfig | None = None,
        *,
        codec: Codec | None = None,
        controller: Any = None,
        secoc: SecOcContext | None = None,
    ) -> None:
        self.config = cfg = config if config is not None else EcuConfig()
        self._codec = codec if codec is not None else Codec()
        self._controller = (
            controller
            if controller is not None
            else make_controller(cfg.controller, **dict(cfg.controller_options))
        )
        model = getattr(self._controller, "model", None)
        self._kb = (model if isinstance(model, NominalModel) else NominalModel()).gain_nm_per_bar
        self._status = StatusEncoder(self._codec, cfg.controller)
        overrides = {
            "WHEEL_SPEED": cfg.wheel_speed_period_ns,
            "BRAKE_DEMAND": cfg.brake_demand_period_ns,
        }
        estimated = cfg.vehicle_speed == "estimated"
        validity = dict(_VALIDITY)
        if estimated:
            overrides["LONG_ACCEL"] = cfg.long_accel_period_ns
            validity["WHEEL_SPEED"] = _ESTIMATED_WHEEL_VALIDITY
        self._rx: dict[str, RxSupervisor] = {}
        self._ids: dict[tuple[int, bool], str] = {}
        for name, override in overrides.items():
            spec = self._codec.e2e_spec(name)
            require(spec is not None, f"{name} must be E2E protected in the DBC")
            assert spec is not None
            sup = SupervisionConfig(
                cycle_time_ns(self._codec, name, override),
                timeout_factor=cfg.timeout_factor,
                max_delta_counter=cfg.max_delta_counter,
                recovery_frames=cfg.recovery_frames,
                validity_signals=validity[name],
                counter_modulus=spec.counter_modulus,
                error_window_frames=cfg.error_window_frames,
                max_errors_in_window=cfg.max_errors_in_window,
                # A secured message on a hostile bus: garbage fails it only by its timeout.
                integrity_errors_qualify=secoc is None or self._codec.secoc_spec(name) is None,
            )
            self._rx[name] = RxSupervisor(sup)
            message = self._codec.database.get_message_by_name(name)
            self._ids[(self._codec.frame_id(name), bool(message.is_extended_frame))] = name
        # Per consumed id, looked up as _consumed[is_extended_id][arbitration_id]: its
        # supervisor, whether it is WHEEL_SPEED (else BRAKE_DEMAND) and its SecOC receiver.
        require(len(self._rx) == 2 + estimated, "the ECU consumes two messages (three estimated)")
        self._secoc = secoc
        self._cmd_tx: FreshnessTransmitter | None = None
        verifiers: dict[str, FreshnessReceiver] = {}
        if secoc is not None:
            cmd_spec = self._codec.secoc_spec("BRAKE_PRESSURE_CMD")
            require(cmd_spec is not None, "SecOC on, but BRAKE_PRESSURE_CMD is not secured")
            assert cmd_spec is not None
            self._cmd_tx = secoc.transmitter(cmd_spec)
            for name in self._rx:
                rx_spec = self._codec.secoc_spec(name)
                if rx_spec is not None:
                    verifiers[name] = secoc.receiver(rx_spec)
            require("BRAKE_DEMAND" in verifiers, "SecOC on, but BRAKE_DEMAND is not secured")
        by_ext: tuple[dict[int, _Consumed], dict[int, _Consumed]] = ({}, {})
        for (ident, extended), name in self._ids.items():
            by_ext[extended][ident] = (
                self._rx[name],
                name == "WHEEL_SPEED",
                verifiers.get(name),
                name == "LONG_ACCEL",
                self._codec.decoder(name),
            )
        self._consumed = by_ext
        self._ws_sup = self._rx["WHEEL_SPEED"]
        self._demand_sup = self._rx["BRAKE_DEMAND"]
        self._ws_period_ns = self._rx["WHEEL_SPEED"].config.period_ns
        self._ws_timeout_ns = self._rx["WHEEL_SPEED"].config.timeout_ns
        self._min_dt_ns = cfg.min_dt_factor * self._ws_period_ns
        self._counter_dt = cfg.step_dt == "counter"
        self._ws_counter_modulus = self._rx["WHEEL_SPEED"].config.counter_modulus
        self._ws_counter: int | None = None  # alive counter of the last valid WHEEL_SPEED
        self._event_triggered = cfg.trigger == "event"
        self._control_period_ns = cfg.period_ns if cfg.period_ns else self._ws_period_ns
        self._status_period_ns = cycle_time_ns(self._codec, "ECU_STATUS", cfg.status_period_ns)
        self._pressure_max = _pressure_max(self._codec)
        self._command_encoder = self._codec.encoder("BRAKE_PRESSURE_CMD")
        self._estimate_encoder = self._codec.encoder("ECU_SPEED_ESTIMATE") if estimated else None
        self._fault_cmd_period_ns = cycle_time_ns(self._codec, "BRAKE_PRESSURE_CMD", None)
        self._fault_cmd_due_ns: int | None = None  # next FAULT command from on_tick
        self._next_status_ns = cfg.status_phase_ns
        self._next_control_ns: int | None = cfg.phase_ns if cfg.trigger == "time" else None
        self._state = EcuState.INIT
        self._ctrl_state: Any = self._controller.initial_state()
        # A controller that splits its step (begin_step: the command, end_step: the next
        # state) lets the command go out before the work only the next sample needs.
        begin, end = (getattr(self._controller, n, None) for n in ("begin_step", "end_step"))
        split = callable(begin) and callable(end)
        self._begin_step: Any = begin if split else None
        self._end_step: Any = end if split else None
        self._pending: Any = None  # begin_step's hand-over, while _has_pending
        self._pending_ns = 0  # the time of the step that left it
        self._has_pending = False
        self._fault_since_ns: int | None = None  # when the current FAULT began
        # In FAULT at some instant since the last ECU_STATUS: a FAULT shorter than the status
        # period would otherwise never be reported (FaultSinceLastStatus).
        self._faulted_since_status = False
        self._wheel: tuple[float, float] | None = None  # (ω rad/s, v m/s)
        self._driver_bar: float | None = None
        self._cmd_counter = 0
        self._last_command: Command | None = None
        self._last_pressure_valid = False  # not PressureCmdInvalid of the last command sent
        self._slip = 0.0
        self._deadline_ns: int | None = None  # next_deadline_ns(), None: to be computed
        # Per consumed message (by its supervisor's id): the timeout instant its SecOC
        # receiver was last resynchronised for.
        self._resynced_for: dict[int, int] = {}
        self._estimator: SpeedEstimator | None = None
        self._estimate: SpeedEstimate | None = None
        self._accel_m_s2: float | None = None  # the latest valid LONG_ACCEL sample
        self._estimate_counter = 0
        self._release_hold_ns = round(cfg.release_hold_s * 1e9)
        self._released_since_ns: int | None = None  # the ABS command released since then
        self._release_max_bar = cfg.release_max_bar
        self._recovery_steps = cfg.recovery_frames
        self._controller_hold = 0  # control steps left in FAULT after a controller fault
        self._controller_faults = 0
        self._controller_error: str | None = None
        if estimated:
            params = cfg.speed_estimator
            if params is None:
                model_radius = (
                    model if isinstance(model, NominalModel) else NominalModel()
                ).wheel_radius_m
                params = SpeedEstimatorParams(wheel_radius_m=model_radius)
            self._estimator = SpeedEstimator(params)
            self._estimate = self._estimator.initial_state()
            self._estimate_limits = {
                name: signal_range(self._codec.database, "ECU_SPEED_ESTIMATE", name)
                for name in ("ReferenceSpeed", "AccelOffset", "ExtrapolationTime")
            }

    # ------------------------------------------------------------------ introspection
    @property
    def state(self) -> EcuState:
        """State as of the last call."""
        return self._state

    @property
    def last_command(self) -> Command | None:
        """The command of the last ``BRAKE_PRESSURE_CMD`` sent, None before the first."""
        return self._last_command

    @property
    def last_pressure_valid(self) -> bool:
        """True if the last ``BRAKE_PRESSURE_CMD`` sent claimed a valid pressure
        (``PressureCmdInvalid`` 0); False before the first."""
        return self._last_pressure_valid

    @property
    def controller_faults(self) -> int:
        """Control steps that raised an arithmetic error or commanded a pressure that is not
        a finite number, since start (module docstring, "Controller faults")."""
        return self._controller_faults

    @property
    def last_controller_error(self) -> str | None:
        """The last controller fault, ``"<exception type>: <message>"``; None before one."""
        return self._controller_error

    @property
    def speed_estimate(self) -> SpeedEstimate | None:
        """The reference-speed filter's state (None with the measured vehicle speed)."""
        return self._estimate

    @property
    def rejected(self) -> dict[Reason, int]:
        """Rejected frames by reason, summed over the consumed messages."""
        return {r: sum(s.rejected[r] for s in self._rx.values()) for r in Reason}

    @property
    def rejected_by_message(self) -> dict[str, dict[Reason, int]]:
        """Rejected frames by consumed message and reason (copies)."""
        return {name: dict(s.rejected) for name, s in self._rx.items()}

    @property
    def auth_failures(self) -> int:
        """Consumed frames that failed SecOC authentication since start (0 without SecOC):
        ``AUTH`` and ``RESYNC`` rejections (refused unsearched, the resynchronisation budget
        short: no more authentic than the others, and as much an intrusion's sign)."""
        return sum(s.rejected[Reason.AUTH] + s.rejected[Reason.RESYNC] for s in self._rx.values())

    @property
    def secoc(self) -> SecOcContext | None:
        """The SecOC context (its freshness values are the edge's to keep), None if off."""
        return self._secoc

    @property
    def rejected_total(self) -> int:
        """All rejected frames since start (not saturated)."""
        # Summed per supervisor, not through ``rejected``: its dict by Reason hashes an Enum
        # (Python code) 14 times, and this is read for every ECU_STATUS.
        return sum(sum(s.rejected.values()) for s in self._rx.values())

    def faults(self, now_ns: int) -> frozenset[str]:
        """The ``ECU_STATUS`` fault bits set at ``now_ns``."""
        self._deadline_ns = None  # update() may register a timeout: no longer a deadline
        bits: set[str] = set()
        for sup in self._rx.values():
            sup.update(now_ns)
            bits.update(FAULT_BIT[r] for r in sup.faults)
        return frozenset(bits)

    # ------------------------------------------------------------------ node protocol
    def next_deadline_ns(self) -> int:
        """Next status, control or FAULT-command instant, or a pending receive-timeout instant."""
        # The runner asks after every delivery and tick; a third of the deliveries are frames
        # this node ignores (the test bench's), which change none of the inputs below. So the value
        # is kept until on_frame (a consumed id), on_tick or faults() may have changed one.
        best = self._deadline_ns
        if best is not None:
            return best
        best = self._next_status_ns
        control = self._next_control_ns
        if control is not None and control < best:
            best = control
        fault_cmd = self._fault_cmd_due_ns
        if fault_cmd is not None and fault_cmd < best:
            best = fault_cmd
        for sup in self._rx.values():
            timeout_at = sup.timeout_at_ns()
            if timeout_at is not None and timeout_at < best and Reason.TIMEOUT not in sup.faults:
                best = timeout_at  # a timeout still to register
        self._deadline_ns = best
        return best

    def expected_frame_ns(self) -> int | None:
        """When the next triggering ``WHEEL_SPEED`` is expected (node time, ns), or None.

        Event mode: the last valid ``WHEEL_SPEED``'s receive time + its expected period; None
        before the first one, while that message is failed (timed out or errors, until it has
        recovered) and in time mode (the control step is a tick). A hint for a wall-clock
        runner's poll window (docs/INTERFACES.md, "Nodes"); it changes nothing in the node.
        """
        if not self._event_triggered:
            return None
        sup = self._ws_sup
        last = sup.last_valid_ns
        if last is None or sup.faults:
            return None
        return last + self._ws_period_ns

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Supervise a received frame; in event mode a valid ``WHEEL_SPEED`` runs a step."""
        self.settle()  # no runner did (vbus.sim): the previous sample's state first
        consumed = self._consumed[frame.is_extended_id].get(frame.arbitration_id)
        if consumed is None:
            return []
        self._deadline_ns = None  # supervision changes: next_deadline_ns() recomputes
        sup, wheel_speed, verifier, long_accel, decoder = consumed
        deadline = sup.timeout_at_ns()
        if deadline is not None and now_ns >= deadline:
            # Time first: a timeout reached is registered before the frame is judged (as
            # accept() does), so a frame rejected after it is not reported as its context.
            # Else the fault bits would depend on whether a tick happened in between (none
            # does once the message is already failed by a timeout: no deadline then).
            sup.update(now_ns)
            if verifier is not None and self._resynced_for.get(id(sup)) != deadline:
                # Timed out: the sender may have run on further than 8 bits bridge (dbc.secoc).
                # Once per timeout: a frame that fails (forged, garbage) must not reopen it.
                verifier.resynchronise()
                self._resynced_for[id(sup)] = deadline
        try:
            decoded = decoder.decode(frame)
        except FrameError as exc:
            # A secured frame that passed length and CRC is authenticated before its values
            # are judged: a forged out-of-range value is an AUTH rejection, not a RANGE one.
            if (
                verifier is not None
                and isinstance(exc, RangeError)
                and not verifier.accept(frame.data, now_ns)
            ):
                sup.reject(Reason.RESYNC if verifier.search_refused else Reason.AUTH)
            else:
                self._reject(sup, exc)
            self._refresh(now_ns)
            return []
        if verifier is not None and not verifier.accept(frame.data, now_ns):
            # Discarded before the counter, validity or any signal is looked at.
            sup.reject(Reason.RESYNC if verifier.search_refused else Reason.AUTH)
            self._refresh(now_ns)
            return []
        previous_ns = sup.last_valid_ns
        # A secured frame is compared by its authentic PDU: a repeat with a new freshness value
        # and MAC but the same values is the sender's (it authenticated), no second sender.
        data = frame.data if verifier is None else frame.data[: verifier.spec.authentic_length]
        rejected = sup.accept(decoded, now_ns, data)
        self._refresh(now_ns)
        if rejected is not None:
            return []
        signals = decoded.signals
        if not wheel_speed:
            if long_accel:
                self._accel_m_s2 = float(signals["LongAccel"])
            else:  # BRAKE_DEMAND
                self._driver_bar = float(signals["DriverPressure"])
            return []
        previous_counter, self._ws_counter = self._ws_counter, decoded.counter
        dt_s = self._step_dt_s(now_ns, previous_ns, decoded.counter, previous_counter)
        if self._estimator is not None:
            return self._estimated_step(float(signals["WheelSpeed"]), dt_s, now_ns)
        self._wheel = (float(signals["WheelSpeed"]), float(signals["VehicleSpeed"]))
        if not self._event_triggered:
            return []
        return self._control(dt_s, now_ns)

    def _step_dt_s(
        self,
        now_ns: int,
        previous_ns: int | None,
        counter: int | None,
        previous_counter: int | None,
    ) -> float:
        """The step of a valid ``WHEEL_SPEED`` [s]: the time since the last valid one (or n·T
        of its alive counter, ``step_dt="counter"``), clamped to [min_dt, timeout]."""
        dt_ns = self._ws_period_ns if previous_ns is None else now_ns - previous_ns
        if self._counter_dt and previous_ns is not None and previous_counter is not None:
            dt_ns = self._counter_dt_ns(counter, previous_counter, dt_ns)
        return min(max(dt_ns, self._min_dt_ns), self._ws_timeout_ns) * 1e-9

    def _estimated_step(self, wheel_rad_s: float, dt_s: float, now_ns: int) -> list[Frame]:
        """A valid ``WHEEL_SPEED`` with the estimated vehicle speed: the filter's step over
        ``dt_s``, then the control step (event trigger), then ``ECU_SPEED_ESTIMATE``."""
        estimator, estimate = self._estimator, self._estimate
        assert estimator is not None and estimate is not None
        try:
            estimate = estimator.step(
                estimate, wheel_rad_s, self._accel_m_s2, dt_s, True, self._brake_released(now_ns)
            )
        except (ArithmeticError, ValueError) as exc:  # a fault of the control law, as its own
            return self._control_failed(exc, now_ns)  # the last estimate kept
        self._estimate = estimate
        self._wheel = (wheel_rad_s, estimate.speed_m_s)
        out = self._control(dt_s, now_ns) if self._event_triggered else []
        out.append(self._estimate_frame(estimate))
        return out

    def _brake_released(self, now_ns: int) -> bool:
        """The ECU has commanded at most ``release_max_bar`` with ``AbsActive`` 1 for at least
        ``release_hold_s``."""
        since = self._released_since_ns
        return since is not None and now_ns - since >= self._release_hold_ns

    def _estimate_frame(self, estimate: SpeedEstimate) -> Frame:
        """``ECU_SPEED_ESTIMATE`` of ``estimate``, each value clipped to its DBC range, with
        the alive counter of the ``WHEEL_SPEED`` it was computed from."""
        lim = self._estimate_limits

        def clip(name: str, value: float) -> float:
            low, high = lim[name]
            return min(max(value, low), high)

        assert self._estimate_encoder is not None  # made with the estimator
        sample_counter = self._ws_counter
        assert sample_counter is not None  # sent after a valid, E2E-protected WHEEL_SPEED
        frame = self._estimate_encoder.encode(
            {
                "ReferenceSpeedValid": int(estimate.initialised),
                "WheelUsed": int(estimate.wheel_used),
                "ReferenceSpeed": clip("ReferenceSpeed", estimate.speed_m_s),
                "AccelOffset": clip("AccelOffset", estimate.bias_m_s2),
                "ExtrapolationTime": clip("ExtrapolationTime", estimate.extrapolated_s),
                # The sample it was computed from, so a log pairs them whatever the delays.
                "SampleCounter": sample_counter,
            },
            self._estimate_counter,
        )
        self._estimate_counter += 1
        return frame

    def _counter_dt_ns(self, counter: int | None, previous: int, receive_dt_ns: int) -> int:
        """``step_dt="counter"``: n·T for the counter delta n (see :class:`EcuConfig`)."""
        if counter is None:
            return receive_dt_ns
        modulus, period = self._ws_counter_modulus, self._ws_period_ns
        delta = (counter - previous) % modulus
        # The wrap: of delta + j·modulus (j >= 0) the one nearest the receive-time spacing.
        wraps = max(0, round((receive_dt_ns / period - delta) / modulus))
        return (delta + wraps * modulus) * period

    def settle(self) -> None:
        """Finish the work a command left for later: the controller state of the next sample.

        ``on_frame`` answers a ``WHEEL_SPEED`` with the command before computing the state
        only the next sample needs (``begin_step``/``end_step`` of the controller), so that it
        is not part of the reaction time. A runner calls this once the answer is on the bus
        (:class:`vbus.wall.WallRunner` does); otherwise the next ``on_frame``/``on_tick``
        does it first. Either way every step sees the same state: results do not depend on
        who calls it, or when.
        """
        if self._has_pending:
            self._has_pending = False
            try:
                self._ctrl_state = self._end_step(self._pending)
            except (ArithmeticError, ValueError) as exc:
                # The command went out; the state the next sample needs is lost: a FAULT
                # since that step, its command due at once (the next on_tick).
                self._controller_failed(exc, self._pending_ns)
            self._pending = None

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Time-triggered control step, FAULT command and ``ECU_STATUS`` when due.

        Tolerates lateness: one frame of each kind due, then back on schedule.
        """
        self.settle()
        self._deadline_ns = None  # schedules and supervision change: recomputed when asked
        self._refresh(now_ns)
        out: list[Frame] = []
        if self._next_control_ns is not None and now_ns >= self._next_control_ns:
            self._next_control_ns = next_due_ns(
                self._next_control_ns, self._control_period_ns, now_ns
            )
            out += self._control(self._control_period_ns * 1e-9, now_ns)
            self.settle()  # no reaction time to save: the next state at once
        due = self._fault_cmd_due_ns
        if due is not None and now_ns >= due:
            # A control step at this instant has re-armed it (due > now): no second command.
            self._fault_cmd_due_ns = next_due_ns(due, self._fault_cmd_period_ns, now_ns)
            out += self._fault_command()
        if now_ns >= self._next_status_ns:
            self._next_status_ns = next_due_ns(self._next_status_ns, self._status_period_ns, now_ns)
            out.append(
                self._status.encode(
                    self._state,
                    self.faults(now_ns),
                    self.rejected_total,
                    self._slip,
                    self.auth_failures,
                    self._faulted_since_status,
                )
            )
            self._faulted_since_status = False
        return out

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _reject(sup: RxSupervisor, exc: FrameError) -> None:
        """Count a consumed frame the codec refused, by why."""
        if isinstance(exc, CrcError):
            sup.reject(Reason.CRC)
        elif isinstance(exc, RangeError):
            sup.reject(Reason.RANGE)
        else:
            # Any other undecodable payload of a consumed id (LengthError, ...) is malformed.
            sup.reject(Reason.LENGTH)

    def _refresh(self, now_ns: int) -> None:
        # After update() a timed-out message is failed: healthy = received and not failed.
        missing = faulted = False
        for sup in self._rx.values():
            sup.update(now_ns)
            missing = missing or sup.missing
            faulted = faulted or bool(sup.faults)
        if faulted:
            self._enter_fault(now_ns)
            return
        if self._state is EcuState.FAULT:
            if self._controller_hold:
                self._faulted_since_status = True  # a controller fault holds the FAULT
                return
            self._ctrl_state = self._restart_state(now_ns)
            self._fault_cmd_due_ns = None
        if missing:
            self._state = EcuState.INIT  # a message has never arrived
        elif self._state in (EcuState.INIT, EcuState.FAULT):
            self._state = EcuState.STANDBY

    def _enter_fault(self, now_ns: int | None) -> None:
        """Be in FAULT; on entry the FAULT command is due at once (``now_ns``; None: at the
        next tick), then every cycle."""
        if self._state is not EcuState.FAULT:
            self._fault_since_ns = now_ns
            self._fault_cmd_due_ns = 0 if now_ns is None else now_ns
            self._deadline_ns = None
        self._state = EcuState.FAULT
        self._faulted_since_status = True

    def _controller_failed(self, exc: Exception, now_ns: int | None) -> None:
        """Count a controller fault and hold a FAULT for ``recovery_frames`` control steps
        (module docstring, "Controller faults")."""
        self._has_pending = False
        self._pending = None
        self._controller_faults += 1
        self._controller_error = f"{type(exc).__name__}: {exc}"
        self._controller_hold = self._recovery_steps
        self._released_since_ns = None
        self._enter_fault(now_ns)

    def _restart_state(self, now_ns: int) -> Any:
        """The controller state after a FAULT (module docstring, "Restart on recovery")."""
        fresh = self._controller.initial_state()
        previous = self._ctrl_state
        reference = getattr(self._controller, "reference", None)
        lambda_d = getattr(previous, "lambda_d", None)
        keep = (
            self.config.recovery_keeps_reference
            and isinstance(reference, ReferenceModel)
            and isinstance(lambda_d, float)
            and lambda_d > 0.0  # 0: the reference never started (ABS had not engaged)
            and dataclasses.is_dataclass(fresh)
            and hasattr(fresh, "lambda_d")
        )
        if not keep:
            return fresh
        assert isinstance(reference, ReferenceModel) and isinstance(lambda_d, float)
        since = self._fault_since_ns if self._fault_since_ns is not None else now_ns
        elapsed_s = (now_ns - since) * 1e-9
        if elapsed_s > 0.0:
            lambda_d = reference.step(lambda_d, elapsed_s)
        return dataclasses.replace(fresh, lambda_d=lambda_d)

    def _control(self, dt_s: float, now_ns: int) -> list[Frame]:
        if self._state is EcuState.INIT:
            return []
        if self._state is EcuState.FAULT:
            if self._controller_hold:
                self._controller_hold -= 1
            # The periodic FAULT command restarts its cycle from this one.
            self._fault_cmd_due_ns = now_ns + self._fault_cmd_period_ns
            return self._fault_command()
        assert self._wheel is not None and self._driver_bar is not None
        measurement = Measurement(self._wheel[0], self._wheel[1], self._driver_bar)
        try:
            if self._begin_step is not None:
                # The next controller state is left to settle(): after the command is sent.
                command, self._pending = self._begin_step(self._ctrl_state, measurement, dt_s)
                self._has_pending = True
                self._pending_ns = now_ns
            else:
                self._ctrl_state, command = self._controller.step(
                    self._ctrl_state, measurement, dt_s
                )
        except (ArithmeticError, ValueError) as exc:
            return self._control_failed(exc, now_ns)
        pressure = command.pressure_bar
        if not 0.0 <= pressure <= self._pressure_max:  # out of range, or not a number
            if not math.isfinite(pressure):
                return self._control_failed(
                    ArithmeticError(f"pressure_bar {pressure!r}, not a finite number"), now_ns
                )
            pressure = min(max(pressure, 0.0), self._pressure_max)
        self._state = EcuState.ACTIVE if command.abs_active else EcuState.STANDBY
        if self._estimator is not None:
            if not (command.abs_active and command.pressure_bar <= self._release_max_bar):
                self._released_since_ns = None
            elif self._released_since_ns is None:
                self._released_since_ns = now_ns
        return self._send(command, pressure)

    def _control_failed(self, exc: Exception, now_ns: int) -> list[Frame]:
        """A control step failed: the FAULT command at once, the cycle restarted from it."""
        self._controller_failed(exc, now_ns)
        self._fault_cmd_due_ns = now_ns + self._fault_cmd_period_ns
        return self._fault_command()

    def _fault_command(self) -> list[Frame]:
        """FAULT command, ``AbsActive = 0`` (none before any driver pressure was received).

        The driver's pressure while ``BRAKE_DEMAND`` is not failed; once it has failed
        (timed out, or too many errors) the last value is stale: ``PressureCmd`` 0 with
        ``PressureCmdInvalid`` 1, until it has recovered.
        """
        if self._driver_bar is None:
            return []
        if self._demand_sup.faults:
            return self._send(Command(0.0, 0.0, False, self._slip), 0.0, pressure_valid=False)
        pressure = self._driver_bar
        sent = min(max(pressure, 0.0), self._pressure_max)  # within the signal's range
        return self._send(Command(pressure, pressure * self._kb, False, self._slip), sent)

    def _send(
        self, command: Command, pressure: float, *, pressure_valid: bool = True
    ) -> list[Frame]:
        """``BRAKE_PRESSURE_CMD`` of ``command`` with ``PressureCmd`` ``pressure`` (its
        ``pressure_bar`` within the signal's range, the caller's to make so)."""
        self._slip = command.slip_estimate
        self._last_command = command
        self._last_pressure_valid = pressure_valid
        frame = self._command_encoder.encode(
            {
                "PressureCmd": pressure,
                "AbsActive": int(command.abs_active),
                "PressureCmdInvalid": int(not pressure_valid),
            },
            self._cmd_counter,
        )
        self._cmd_counter += 1
        tx = self._cmd_tx
        if tx is not None:
            secured = tx.secure(frame)
            if secured is None:
                # No freshness value left (the edge did not extend its reservation): sending
                # it would risk a reused value. Counted in tx.exhausted; the plant's command
                # timeout hands the brake to the driver if this lasts.
                return []
            frame = secured
        return [frame]
