"""The plant node's configuration (:class:`PlantConfig`), the options of :mod:`plant.node`.

Kept apart from the node, and not compiled with it (``tools.native``): a configuration is user
input, so a wrongly typed value must meet the checks below (a
:class:`~plant.errors.ParameterError` naming the option), as it does interpreted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from plant.accelerometer import AccelerometerParams
from plant.actuator import ActuatorParams
from plant.driver import DriverProfile, PanicStop
from plant.errors import ParameterError
from plant.hydraulics import AUTHORITIES, Authority
from plant.instruments import (
    Hydraulics,
    VehicleSpeedSource,
    WheelSensor,
    option_problem,
)
from plant.params import VehicleParams
from plant.road import Road, constant
from plant.tyre import DRY
from plant.valve_params import HydraulicsParams
from plant.vehicle import DEFAULT_STEP_S
from plant.wheel_sensor import ToneWheelParams


@dataclass(frozen=True)
class PlantConfig:
    """Plant node configuration.

    Parameters
    ----------
    vehicle, actuator, road
        Physical parameters (Table 2, τ = 0.3 s, dry road by default).
    initial_speed_m_s
        Start speed (80 km/h), free rolling.
    driver
        The brake pedal profile (150 bar reached within 0.1 s from t = 0).
    hydraulics_authority
        ``"conventional"`` (default): the wheel pressure never exceeds the driver's;
        ``"brake-by-wire"``: the ECU's command is applied as it is (:mod:`plant.hydraulics`).
    wheel_speed_period_ns, brake_demand_period_ns, plant_state_period_ns
        Publishing periods; default the DBC's ``GenMsgCycleTime`` (10, 20, 10 ms).
    wheel_speed_phase_ns, brake_demand_phase_ns, plant_state_phase_ns
        First publishing instants.
    max_step_s
        Largest integration step (the plant's default, 1 ms); with the valves also the
        period of the fixed grid their hydraulics and torque coupling step on.
    command_timeout_factor
        Command timeout = this multiple of the DBC's nominal ``BRAKE_PRESSURE_CMD`` period
        (4: two lost commands ride through, as in the ECU's supervision).
    max_delta_counter
        Largest accepted alive-counter step of the command (3: two lost frames, as the
        ECU's supervision).
    max_duration_ns
        Run time after which the node is finished even if the car still moves (None: never).
    wheel_sensor
        ``"ideal"`` (default): ``WheelSpeed`` is the true ω; ``"tone-wheel"``: what the tone
        wheel's edge-timing interface measures (:mod:`plant.instruments`).
    tone_wheel
        The tone wheel's parameters (its resolution is replaced by the DBC's).
    vehicle_speed
        ``"measured"`` (default): ``VehicleSpeed`` is the true v; ``"estimated"``: no speed
        sensor (``VehicleSpeedValid`` 0) and ``LONG_ACCEL`` is sent from the accelerometer.
    accelerometer
        The accelerometer's parameters (resolution and range from the DBC).
    long_accel_period_ns, long_accel_phase_ns
        ``LONG_ACCEL`` schedule; the period defaults to the DBC's ``GenMsgCycleTime``.
    hydraulics
        ``"lag"`` (default): eq. (3); ``"valves"``: the valve modulator of :mod:`plant.valves`
        (conventional authority only: its build is limited by the master cylinder).
    valves
        The modulator's parameters.
    """

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    actuator: ActuatorParams = field(default_factory=ActuatorParams)
    road: Road = field(default_factory=lambda: constant(DRY))
    initial_speed_m_s: float = 80.0 / 3.6
    driver: DriverProfile = field(default_factory=PanicStop)
    hydraulics_authority: Authority = "conventional"
    wheel_speed_period_ns: int | None = None
    wheel_speed_phase_ns: int = 0
    brake_demand_period_ns: int | None = None
    brake_demand_phase_ns: int = 0
    plant_state_period_ns: int | None = None
    plant_state_phase_ns: int = 0
    max_step_s: float = DEFAULT_STEP_S
    command_timeout_factor: int = 4
    max_delta_counter: int = 3
    max_duration_ns: int | None = 60_000_000_000
    wheel_sensor: WheelSensor = "ideal"
    tone_wheel: ToneWheelParams = field(default_factory=ToneWheelParams)
    vehicle_speed: VehicleSpeedSource = "measured"
    accelerometer: AccelerometerParams = field(default_factory=AccelerometerParams)
    long_accel_period_ns: int | None = None
    long_accel_phase_ns: int = 0
    hydraulics: Hydraulics = "lag"
    valves: HydraulicsParams = field(default_factory=HydraulicsParams)

    def __post_init__(self) -> None:
        for name in ("wheel_speed", "brake_demand", "plant_state", "long_accel"):
            period = getattr(self, f"{name}_period_ns")
            if period is not None and period <= 0:
                raise ParameterError(f"{name}_period_ns must be positive")
            if getattr(self, f"{name}_phase_ns") < 0:
                raise ParameterError(f"{name}_phase_ns must be >= 0")
        if not (math.isfinite(self.max_step_s) and self.max_step_s > 0.0):
            raise ParameterError("max_step_s must be positive")
        if self.command_timeout_factor < 1:
            raise ParameterError("command_timeout_factor must be at least 1")
        if self.max_delta_counter < 1:
            raise ParameterError("max_delta_counter must be at least 1")
        if self.hydraulics_authority not in AUTHORITIES:
            raise ParameterError(
                f"hydraulics_authority must be one of {', '.join(AUTHORITIES)}, "
                f"got {self.hydraulics_authority!r}"
            )
        problem = option_problem(
            self.wheel_sensor, self.vehicle_speed, self.hydraulics, self.hydraulics_authority
        )
        if problem is not None:
            raise ParameterError(problem)
