"""What the plant's sensors put on the wire: signal values of its three messages.

Values are physical and unquantised; the codec quantises them with the DBC scaling. A value
outside its DBC range is sent at the range end, as a real sensor's output stage saturates, and
counted (:attr:`SensorEncoder.saturated`); a measurement with a validity bit is then sent
invalid, because the range end is not what the car is doing (the ECU would believe it). A run
whose start values the DBC's ranges cannot carry is refused before it starts
(:func:`plant.node.wire_range_problems`), so this is only what is left over. (The
accelerometer, :mod:`plant.instruments`, saturates at its own range and stays valid.)
"""

from __future__ import annotations

from dbc.codec import Codec
from plant.vehicle import QuarterCar, State

Signals = dict[str, float | int | str]

#: The measurements' names in :attr:`SensorEncoder.saturated`.
WHEEL_SPEED = "WHEEL_SPEED.WheelSpeed"
VEHICLE_SPEED = "WHEEL_SPEED.VehicleSpeed"
DRIVER_PRESSURE = "BRAKE_DEMAND.DriverPressure"


def measured(
    saturated: dict[str, int], name: str, value: float, valid: int, limits: tuple[float, float]
) -> tuple[float, int]:
    """``value`` as sent in the signal ``name`` whose DBC range is ``limits``, and its validity
    bit: within the range as they are; beyond it the range end, with the bit 0 and the value
    counted in ``saturated`` (by ``name``)."""
    low, high = limits
    if low <= value <= high:
        return value, valid
    saturated[name] = saturated.get(name, 0) + 1
    return min(max(value, low), high), 0


class SensorEncoder:
    """Builds the signal dictionaries of ``WHEEL_SPEED``, ``BRAKE_DEMAND`` and ``PLANT_STATE``.

    Parameters
    ----------
    codec
        The codec; the saturation limits are read from its DBC.
    car
        The quarter car (for slip and the road's μ0 of the ground-truth frame).
    """

    def __init__(self, codec: Codec, car: QuarterCar) -> None:
        self._car = car
        #: Values sent at their DBC range's end, by ``MESSAGE.signal`` (module docstring).
        self.saturated: dict[str, int] = {}
        self._limits: dict[tuple[str, str], tuple[float, float]] = {}
        for message in ("WHEEL_SPEED", "BRAKE_DEMAND", "PLANT_STATE"):
            for signal in codec.database.get_message_by_name(message).signals:
                low = -float("inf") if signal.minimum is None else float(signal.minimum)
                high = float("inf") if signal.maximum is None else float(signal.maximum)
                self._limits[(message, signal.name)] = (low, high)
        # The limits of the per-frame path, unpacked once.
        lim = self._limits
        self._ws_w = lim[("WHEEL_SPEED", "WheelSpeed")]
        self._ws_v = lim[("WHEEL_SPEED", "VehicleSpeed")]
        self._bd_p = lim[("BRAKE_DEMAND", "DriverPressure")]
        self._ps = tuple(
            lim[("PLANT_STATE", name)]
            for name in ("TrueSlip", "BrakeTorque", "RoadMu", "Distance", "TrueVehicleSpeed")
        )
        # One surface everywhere: RoadMu is a constant of the run (the models are frozen).
        segments = car.road.segments
        self._road_mu: float | None = None
        if len(segments) == 1:
            low, high = self._ps[2]
            self._road_mu = min(max(segments[0][1].peak_mu, low), high)

    def _clip(self, message: str, signal: str, value: float) -> float:
        low, high = self._limits[(message, signal)]
        return min(max(value, low), high)

    def wheel_speed(self, state: State) -> Signals:
        """``WHEEL_SPEED``: ω and v, both valid (an ideal sensor) within their DBC ranges."""
        omega, speed = state.omega_rad_s, state.v_m_s
        (w_low, w_high), (v_low, v_high) = self._ws_w, self._ws_v
        if w_low <= omega <= w_high and v_low <= speed <= v_high:
            return {
                "WheelSpeed": omega,
                "VehicleSpeed": speed,
                "WheelSpeedValid": 1,
                "VehicleSpeedValid": 1,
            }
        omega, omega_valid = measured(self.saturated, WHEEL_SPEED, omega, 1, self._ws_w)
        speed, speed_valid = measured(self.saturated, VEHICLE_SPEED, speed, 1, self._ws_v)
        return {
            "WheelSpeed": omega,
            "VehicleSpeed": speed,
            "WheelSpeedValid": omega_valid,
            "VehicleSpeedValid": speed_valid,
        }

    def brake_demand(self, pressure_bar: float) -> Signals:
        """``BRAKE_DEMAND``: the driver's pressure; the pedal is pressed when it is above 0."""
        pressure, _ = measured(self.saturated, DRIVER_PRESSURE, pressure_bar, 1, self._bd_p)
        return {"DriverPressure": pressure, "PedalPressed": int(pressure_bar > 0.0)}

    def plant_state(self, state: State) -> Signals:
        """``PLANT_STATE``: ground truth for logging (true slip, caliper torque, μ0...)."""
        car = self._car
        slip, torque, mu, distance, speed = self._ps
        road_mu = self._road_mu
        if road_mu is None:
            road_mu = min(max(car.friction_model(state).peak_mu, mu[0]), mu[1])
        return {
            "TrueSlip": min(max(car.slip(state), slip[0]), slip[1]),
            "BrakeTorque": min(max(state.torque_nm, torque[0]), torque[1]),
            "RoadMu": road_mu,
            "Distance": min(max(state.distance_m, distance[0]), distance[1]),
            "TrueVehicleSpeed": min(max(state.v_m_s, speed[0]), speed[1]),
        }
