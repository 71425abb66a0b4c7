"""The ECU node's configuration (:class:`EcuConfig`), the options of :mod:`ecu.node`.

Kept apart from the node, and not compiled with it (``tools.native``): a configuration is user
input, so a wrongly typed value must meet the checks below (a :class:`~ecu.errors.ParameterError`
naming the option), and ``brake-ecu --set`` reads each option's type from the field annotations,
which a compiled dataclass does not keep. The node copies what it needs when it is built.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from ecu.errors import require, require_choice, require_non_negative
from ecu.speed_estimator import SpeedEstimatorParams

Trigger = Literal["event", "time"]
VehicleSpeedSource = Literal["measured", "estimated"]
StepDt = Literal["receive", "counter"]


@dataclass(frozen=True)
class EcuConfig:
    """ECU node configuration.

    Parameters
    ----------
    controller, controller_options
        Passed to :func:`ecu.control.make_controller`.
    trigger
        ``"event"`` or ``"time"`` (:mod:`ecu.node`).
    period_ns, phase_ns
        Control period and phase of the time trigger; the period defaults to the expected
        ``WHEEL_SPEED`` period.
    wheel_speed_period_ns, brake_demand_period_ns
        Expected receive periods; default the DBC's ``GenMsgCycleTime`` (override when the
        plant runs ``WHEEL_SPEED`` at another rate, 1-20 ms).
    timeout_factor
        Receive timeout = this multiple of the expected period (default 4: see
        :mod:`ecu.supervision`, two lost frames ride through, three are a timeout).
    max_delta_counter
        Largest accepted alive-counter step (default 3, two lost frames).
    recovery_frames
        Consecutive valid frames of every failed message that end a FAULT (default 5); also
        the control steps a controller fault holds the FAULT for (:mod:`ecu.node`).
    error_window_frames
        Error window of each consumed message, in received frames (default 10).
    max_errors_in_window
        Errors (CRC, length, range, invalid, counter jump) tolerated in the window
        (default 2); one more fails the message. 0 restores failing on the first error.
    recovery_keeps_reference
        On recovery keep the slip reference λd, advanced by the time in FAULT, and reset the
        rest of the controller state (default True); False restarts it all from
        ``initial_state()`` (:mod:`ecu.node`).
    status_period_ns, status_phase_ns
        ``ECU_STATUS`` schedule; the period defaults to the DBC's (100 ms).
    min_dt_factor
        Lower clamp of the event-triggered ``dt`` as a fraction of the expected period.
    vehicle_speed
        ``"measured"`` (default): ``VehicleSpeed`` of ``WHEEL_SPEED``; ``"estimated"``: the
        reference-speed filter on ``WheelSpeed`` and ``LONG_ACCEL`` (:mod:`ecu.node`).
    speed_estimator
        The filter's tuning; None (default): :class:`SpeedEstimatorParams` with the wheel
        radius of the controller's nominal model.
    long_accel_period_ns
        Expected ``LONG_ACCEL`` period; default the DBC's ``GenMsgCycleTime``.
    release_hold_s
        Estimated speed: how long the slip controller's command must have been at most
        ``release_max_bar`` (with ``AbsActive`` 1) before the brake counts as released for the
        estimator's release phases (default 0.3 s: the paper's actuator time constant, by which
        its lag has dumped to 1/e and the fast actuator and the valves completely).
    release_max_bar
        The command at or below which the brake counts as released (default 2 bar: a wheel
        torque of a few tens of Nm, a tenth of what locks the wheel on the icy road's μ 0.2;
        0 bar alone missed the rule-based ECU's residual command, and its estimate, whose
        wheel was never taken again, ran away upward while the car rolled free).
    step_dt
        Where the event-triggered step's ``dt`` comes from. ``"receive"`` (default): the
        difference of the receive times, so a 2 ms receive jitter on a 10 ms period moves the
        lead term Td/dt of eq. (23) by -17 %..+25 % from one step to the next. ``"counter"``:
        n·T, n the alive-counter delta (mod the DBC's counter modulus) from the previous valid
        ``WHEEL_SPEED`` and T the expected period: the sender samples every T, so the controller
        steps by the sampling instants, not by when the bus delivered them. Lost frames give
        n > 1 (n·T is the real spacing); the counter wraps every modulus frames, so n is the
        member of n + j·modulus (j >= 0) nearest the receive-time difference; the first frame
        (no previous one) uses T. The result is clamped as the receive-time ``dt`` is.
    """

    controller: str = "fblpid"
    controller_options: Mapping[str, Any] = field(default_factory=dict)
    trigger: Trigger = "event"
    period_ns: int | None = None
    phase_ns: int = 0
    wheel_speed_period_ns: int | None = None
    brake_demand_period_ns: int | None = None
    timeout_factor: int = 4
    max_delta_counter: int = 3
    recovery_frames: int = 5
    status_period_ns: int | None = None
    status_phase_ns: int = 0
    min_dt_factor: float = 0.25
    error_window_frames: int = 10
    max_errors_in_window: int = 2
    recovery_keeps_reference: bool = True
    vehicle_speed: VehicleSpeedSource = "measured"
    speed_estimator: SpeedEstimatorParams | None = None
    long_accel_period_ns: int | None = None
    release_hold_s: float = 0.3
    release_max_bar: float = 2.0
    step_dt: StepDt = "receive"

    def __post_init__(self) -> None:
        require_choice(self, "trigger", get_args(Trigger))
        require_choice(self, "vehicle_speed", get_args(VehicleSpeedSource))
        require_choice(self, "step_dt", get_args(StepDt))
        require(self.phase_ns >= 0 and self.status_phase_ns >= 0, "phases must be >= 0")
        for name in (
            "period_ns",
            "wheel_speed_period_ns",
            "brake_demand_period_ns",
            "long_accel_period_ns",
        ):
            value = getattr(self, name)
            require(value is None or value > 0, f"{name} must be positive")
        require(self.status_period_ns is None or self.status_period_ns > 0, "bad status period")
        require(0.0 < self.min_dt_factor <= 1.0, "min_dt_factor must be in (0, 1]")
        require_non_negative(self, ("release_hold_s", "release_max_bar"))
