"""A direct loop of the quarter-car plant and one ECU controller: no bus, no frames, no timing.

The reference closed loop the bus studies are compared against: every ``dt_s`` the controller
sees the plant's true ω, v and the driver's pressure, its command is applied at once and held
(zero-order hold) while the plant integrates to the next sample.

:class:`SampleAndHold` wraps a controller so that a loop run at a fine step (1 ms) evaluates it
only every ``every`` steps, optionally on quantised measurements, and holds its command between:
the same closed loop as ``run_direct_loop(..., dt_s=every * step)`` but with the plant recorded
at the fine step (what a chattering metric needs).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ecu.control import Command, Controller, Measurement
from plant.vehicle import STOP_SPEED_M_S, QuarterCar

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class HoldState:
    """The wrapped controller's state, steps since its last evaluation, the held command."""

    inner: object
    count: int = 0
    held: Command | None = None


def _identity(measurement: Measurement) -> Measurement:
    return measurement


@dataclass(frozen=True, slots=True)
class SampleAndHold:
    """Evaluate ``inner`` every ``every``-th step (with dt = every × step), hold it in between.

    Parameters
    ----------
    inner
        Any ECU controller.
    every
        Steps per sample (≥ 1); the first step samples.
    measure
        Applied to the measurement before ``inner`` sees it (e.g. DBC quantisation).
    """

    inner: Controller[object]
    every: int
    measure: Callable[[Measurement], Measurement] = field(default=_identity)

    def __post_init__(self) -> None:
        if self.every < 1:
            raise ValueError("every must be at least 1")

    def initial_state(self) -> HoldState:
        """The inner controller at rest, sampling on the next step."""
        return HoldState(self.inner.initial_state())

    def step(
        self, state: HoldState, measurement: Measurement, dt_s: float
    ) -> tuple[HoldState, Command]:
        """Sample (every ``every`` steps) or hold the last command."""
        if state.held is None or state.count >= self.every:
            inner, cmd = self.inner.step(state.inner, self.measure(measurement), self.every * dt_s)
            return HoldState(inner, 1, cmd), cmd
        return HoldState(state.inner, state.count + 1, state.held), state.held


@dataclass(frozen=True)
class LoopResult:
    """Samples of a direct-loop run, one row per control step (at the sample instant).

    ``pressure_bar``, ``command_torque_nm`` and ``abs_active`` are the command computed from the
    state of that row; ``torque_nm`` is the actuator's torque then. ``stopped`` tells whether the
    vehicle reached the stop speed before ``max_time_s``; ``stopping_distance_m`` is the distance
    at the end of the run (at the stop speed if it stopped).
    """

    t_s: FloatArray
    v_m_s: FloatArray
    omega_rad_s: FloatArray
    slip: FloatArray
    torque_nm: FloatArray
    distance_m: FloatArray
    pressure_bar: FloatArray
    command_torque_nm: FloatArray
    abs_active: npt.NDArray[np.bool_]
    stopped: bool
    stop_time_s: float
    stopping_distance_m: float


def run_direct_loop(
    controller: Controller[object],
    car: QuarterCar,
    *,
    v0_m_s: float = 80.0 / 3.6,
    driver_pressure_bar: float | Callable[[float], float] = 150.0,
    dt_s: float = 1e-3,
    max_time_s: float = 30.0,
    stop_speed_m_s: float = STOP_SPEED_M_S,
    max_step_s: float = 1e-3,
) -> LoopResult:
    """Brake from ``v0_m_s`` until the stop speed (or ``max_time_s``), controller at ``dt_s``.

    Parameters
    ----------
    controller
        Any ECU controller (``ecu.control.make_controller(...)``).
    car
        The plant (vehicle, actuator, road).
    v0_m_s
        Initial speed, free rolling (default 80 km/h, the paper's).
    driver_pressure_bar
        The driver's demand, constant or a function of time (default 150 bar: a panic stop,
        above 1200 Nm / kb, so a driver-capped ABS may command the paper's full 1200 Nm).
    dt_s
        Control period.
    max_time_s
        Give up after this simulated time.
    stop_speed_m_s
        End of the run (default 4 km/h, the paper's).
    max_step_s
        Largest plant integration step within a control period.
    """
    state = car.initial_state(v0_m_s)
    ctl_state = controller.initial_state()
    rows: list[tuple[float, ...]] = []
    stopped = False
    n_max = round(max_time_s / dt_s)
    for k in range(n_max):
        t = k * dt_s
        if callable(driver_pressure_bar):
            p_driver = float(driver_pressure_bar(t))
        else:
            p_driver = float(driver_pressure_bar)
        meas = Measurement(state.omega_rad_s, state.v_m_s, p_driver)
        ctl_state, cmd = controller.step(ctl_state, meas, dt_s)
        rows.append(
            (
                state.t_s,
                state.v_m_s,
                state.omega_rad_s,
                car.slip(state),
                state.torque_nm,
                state.distance_m,
                cmd.pressure_bar,
                cmd.torque_nm,
                float(cmd.abs_active),
            )
        )
        state = car.advance(
            state,
            cmd.pressure_bar,
            (k + 1) * dt_s,
            min(max_step_s, dt_s),
            stop_speed_m_s=stop_speed_m_s,
        )
        if state.v_m_s <= stop_speed_m_s:
            stopped = True
            break
    data = np.array(rows, dtype=np.float64)
    return LoopResult(
        t_s=data[:, 0],
        v_m_s=data[:, 1],
        omega_rad_s=data[:, 2],
        slip=data[:, 3],
        torque_nm=data[:, 4],
        distance_m=data[:, 5],
        pressure_bar=data[:, 6],
        command_torque_nm=data[:, 7],
        abs_active=data[:, 8] > 0.5,
        stopped=stopped,
        stop_time_s=state.t_s,
        stopping_distance_m=state.distance_m,
    )
