"""The plant node's real-car options: tone-wheel sensor, accelerometer, valve hydraulics.

Three choices of :class:`plant.config.PlantConfig`, each defaulting to the paper's idealisation:

- ``wheel_sensor``: ``"ideal"`` sends the true ω (quantised by the codec); ``"tone-wheel"``
  sends what an ABS wheel-speed interface measures (:mod:`plant.wheel_sensor`: 48-tooth ring,
  pitch error, edge timing, low-speed starvation), sampled at every ``WHEEL_SPEED`` instant
  and quantised to the DBC's ``WheelSpeed`` scale.
- ``vehicle_speed``: ``"measured"`` sends the true v as ``VehicleSpeed`` (an oracle sensor, the
  paper's); ``"estimated"`` has no such sensor: ``VehicleSpeed`` 0 with ``VehicleSpeedValid`` 0,
  and a longitudinal accelerometer (:mod:`plant.accelerometer`) on its own message,
  ``LONG_ACCEL``, from which the ECU estimates the speed.
- ``hydraulics``: ``"lag"`` is eq. (3), τ Ṫb = kb Pb − Tb; ``"valves"`` realises the pressure
  command with the inlet/outlet valve modulator of :mod:`plant.valves`, Tb = kb·p_caliper.

What the sensor interface reports with no edges (starvation, a locked wheel): the last
measured speed capped by one pitch over the time since the last edge, falling to 0 rad/s
after the standstill timeout, and *valid* throughout: a wheel that stands still is a
measurement ABS must see (it is how a lock is detected), not a sensor failure. An active
sensor interface flags a fault for a broken circuit or a missing air gap, not for a slow
wheel; the only invalid reading is one that does not exist yet (fewer than two edges ever seen).
Before the stop the car has been rolling at its start speed, so the sensor has run
``standstill_timeout_s`` + one ``WHEEL_SPEED`` period before t = 0 and its first reading, at
t = 0, is an ordinary one.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from dbc.codec import Codec
from dbc.database import signal_range, signal_scale
from plant.accelerometer import Accelerometer, AccelerometerParams
from plant.errors import ParameterError
from plant.sensors import VEHICLE_SPEED, WHEEL_SPEED, measured
from plant.vehicle import QuarterCar, State
from plant.wheel_sensor import ToneWheelParams, ToneWheelSensor

WheelSensor = Literal["ideal", "tone-wheel"]
VehicleSpeedSource = Literal["measured", "estimated"]
Hydraulics = Literal["lag", "valves"]

WHEEL_SENSORS: tuple[WheelSensor, ...] = ("ideal", "tone-wheel")
VEHICLE_SPEED_SOURCES: tuple[VehicleSpeedSource, ...] = ("measured", "estimated")
HYDRAULICS: tuple[Hydraulics, ...] = ("lag", "valves")

Signals = dict[str, float | int | str]


def option_problem(
    wheel_sensor: str, vehicle_speed: str, hydraulics: str, hydraulics_authority: str
) -> str | None:
    """What is wrong with a combination of the three options, or None if it is valid.

    Valve hydraulics build through the inlet valve from the master cylinder (no pressure
    source above the driver's), so they need the conventional authority.
    """
    for name, value, allowed in (
        ("wheel_sensor", wheel_sensor, WHEEL_SENSORS),
        ("vehicle_speed", vehicle_speed, VEHICLE_SPEED_SOURCES),
        ("hydraulics", hydraulics, HYDRAULICS),
    ):
        if value not in allowed:
            return f"{name} must be one of {', '.join(allowed)}, got {value!r}"
    if hydraulics == "valves" and hydraulics_authority != "conventional":
        return (
            "hydraulics 'valves' builds through the inlet valve from the master cylinder: "
            "it needs hydraulics_authority 'conventional'"
        )
    return None


def wire_accelerometer(codec: Codec, accelerometer: AccelerometerParams) -> AccelerometerParams:
    """``accelerometer`` as it reads on the wire: the output quantum is ``LONG_ACCEL.LongAccel``'s
    scale, and its range is kept inside the signal's.

    Raises
    ------
    ParameterError
        If the DBC's ``LongAccel`` range does not include 0.
    """
    db = codec.database
    low, high = signal_range(db, "LONG_ACCEL", "LongAccel")
    span = min(accelerometer.range_m_s2, -low, high)
    if span <= 0.0:
        raise ParameterError("LONG_ACCEL.LongAccel needs a range around 0 in the DBC")
    return dataclasses.replace(
        accelerometer,
        resolution_m_s2=signal_scale(db, "LONG_ACCEL", "LongAccel"),
        range_m_s2=span,
    )


class Instruments:
    """The plant's stateful sensors, fed after every integration step.

    Parameters
    ----------
    codec
        The codec: resolutions and ranges of ``WheelSpeed`` and ``LongAccel``.
    car
        The quarter car (its true acceleration for the accelerometer).
    initial
        The plant's state at t = 0 (free rolling).
    wheel_sensor, vehicle_speed
        The options (module docstring).
    tone_wheel, accelerometer
        The sensors' parameters; their output resolutions are replaced by the DBC's scales
        (the wire's), and the accelerometer's range is kept inside the DBC's.
    wheel_speed_period_s
        The ``WHEEL_SPEED`` period (the sensor's warm-up before t = 0).
    """

    def __init__(
        self,
        codec: Codec,
        car: QuarterCar,
        initial: State,
        *,
        wheel_sensor: WheelSensor,
        vehicle_speed: VehicleSpeedSource,
        tone_wheel: ToneWheelParams,
        accelerometer: AccelerometerParams,
        wheel_speed_period_s: float,
    ) -> None:
        self._car = car
        #: Values sent at their DBC range's end, as :attr:`plant.sensors.SensorEncoder.saturated`.
        self.saturated: dict[str, int] = {}
        db = codec.database
        self._ws_limits = signal_range(db, "WHEEL_SPEED", "WheelSpeed")
        self._v_limits = signal_range(db, "WHEEL_SPEED", "VehicleSpeed")
        self._measured_v = vehicle_speed == "measured"
        self.tone_wheel: ToneWheelSensor | None = None
        if wheel_sensor == "tone-wheel":
            params = dataclasses.replace(
                tone_wheel, resolution_rad_s=signal_scale(db, "WHEEL_SPEED", "WheelSpeed")
            )
            omega0 = initial.omega_rad_s
            # Rolling at the start speed before the stop: a window ending at -period, then
            # the first ordinary window up to t = 0.
            sensor = ToneWheelSensor(
                params, -(params.standstill_timeout_s + wheel_speed_period_s), omega0
            )
            sensor.update(-wheel_speed_period_s, omega0)
            sensor.sample()
            sensor.update(0.0, omega0)
            self.tone_wheel = sensor
        self.accelerometer: Accelerometer | None = None
        if vehicle_speed == "estimated":
            self.accelerometer = Accelerometer(
                wire_accelerometer(codec, accelerometer), 0.0, self.true_accel_m_s2(initial)
            )

    @property
    def stateful(self) -> bool:
        """True if any sensor keeps state between steps (then they must see every step)."""
        return self.tone_wheel is not None or self.accelerometer is not None

    def true_accel_m_s2(self, state: State) -> float:
        """dv/dt of the car at ``state`` (eq. 2; the brake torque does not enter it)."""
        x = (state.v_m_s, state.omega_rad_s, state.torque_nm, state.distance_m)
        return self._car.derivatives(state.t_s, x, 0.0)[0]

    def feed(self, state: State) -> None:
        """The state after an integration step: the tone wheel turns, the accelerometer
        samples what falls inside the step."""
        if self.tone_wheel is not None:
            self.tone_wheel.update(state.t_s, state.omega_rad_s)
        if self.accelerometer is not None:
            self.accelerometer.update(state.t_s, self.true_accel_m_s2(state))

    def wheel_speed(self, state: State) -> Signals:
        """``WHEEL_SPEED`` at ``state`` (the instruments fed up to its time)."""
        sensor = self.tone_wheel
        if sensor is None:
            omega, valid = state.omega_rad_s, 1
        else:
            reading = sensor.sample()
            omega, valid = reading.speed_rad_s, int(reading.valid)
        if self._measured_v:
            speed, speed_valid = measured(
                self.saturated, VEHICLE_SPEED, state.v_m_s, 1, self._v_limits
            )
        else:
            speed, speed_valid = 0.0, 0  # no vehicle-speed sensor on a real car
        omega, valid = measured(self.saturated, WHEEL_SPEED, omega, valid, self._ws_limits)
        return {
            "WheelSpeed": omega,
            "VehicleSpeed": speed,
            "WheelSpeedValid": valid,
            "VehicleSpeedValid": speed_valid,
        }

    def long_accel(self) -> Signals:
        """``LONG_ACCEL``: the accelerometer's latest sample (invalid before the first)."""
        sensor = self.accelerometer
        reading = None if sensor is None else sensor.reading()
        if reading is None:
            return {"LongAccel": 0.0, "LongAccelValid": 0}
        return {"LongAccel": reading.accel_m_s2, "LongAccelValid": 1}
