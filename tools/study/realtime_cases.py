"""The cases of the real-bus study (``brake-study --realtime``) and the rows they share.

A case is a :class:`tools.common.stop.Stop`: a controller on a road behind an actuator from a
start speed (:func:`parse_cases` for ``--cases``), on the ideal or a real car (:func:`on_car`
for ``--wheel-sensor``, ``--vehicle-speed``, ``--hydraulics``), named by :func:`case_key`; the
real stops (:mod:`tools.study.realtime`) and their simulated twin
(:mod:`tools.study.realtime_twin`) run it with the same timeouts and pauses and make their rows
with :func:`case_head` and :func:`stop_metrics`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

from plant.instruments import Hydraulics, VehicleSpeedSource, WheelSensor
from plant.limits import (
    actuator_limited_stopping_distance_m,
    min_stopping_distance_m,
    torque_impulse_residual,
)
from plant.vehicle import STOP_SPEED_M_S, QuarterCar, State
from tools.common import metrics
from tools.common.presets import ACTUATOR_TAU
from tools.common.records import ABSENT, Absent
from tools.common.stop import Stop
from tools.study.realtime_timing import RealtimeError
from tools.study.records import RealCar, RealtimeHead, StopMetrics
from tools.study.rows import slip_reference, stop_fields

TIMEOUT_FACTOR = 10
"""Receive timeout (ECU) and command timeout (plant) in periods, in the real and the simulated
runs alike: at the defaults (``EcuConfig.timeout_factor``, ``PlantConfig.command_timeout_factor``
periods) every host stall longer than that is a FAULT with the driver's pressure passed through
(README; the report states the numbers, `report_realtime.default_timeout_note`), which measures
the host rather than the control law."""


MAX_STOP_S = 60.0


WAIT_ECU_S = 10.0


PAUSE_S = 1.0


DEFAULT_STOPS = 2


DEFAULT_SPEED_KMH = {"dry": 80.0, "icy": 40.0}
"""Icy stops start lower than the study's 80 km/h so a stop lasts seconds, not a quarter minute."""


def case_key(case: Stop) -> str:
    """A file-name-safe name of a case: controller, road, τ, speed, then the real-car options
    that differ from the ideal car's (:attr:`tools.common.stop.Stop.real_car_suffix`; none on
    the ideal car, whose keys stay what they were)."""
    return case.key_part("controller", "road", "tau", "speed") + case.real_car_suffix


def _case(controller: str, road: str, actuator: str, speed_kmh: float) -> Stop:
    return Stop(controller=controller, road=road, tau_s=ACTUATOR_TAU[actuator], speed_kmh=speed_kmh)


DEFAULT_CASES = tuple(
    _case(c, r, "fast", DEFAULT_SPEED_KMH[r]) for r in ("dry", "icy") for c in ("fbl", "fblpid")
)


def parse_cases(text: str | None, *, valves: bool = False) -> list[Stop]:
    """Cases from ``controller:road[:actuator[:speed_kmh]]``, comma-separated.

    ``actuator`` is ``fast`` (τ = 0.03 s, the default, also when the field is empty) or
    ``table2`` (τ = 0.3 s); the speed defaults to 80 km/h on dry and 40 km/h on icy. ``None``
    gives :data:`DEFAULT_CASES`. ``valves``: the cases run behind ``--hydraulics valves``,
    which has no first-order lag, so an item may not name an actuator.

    Raises
    ------
    RealtimeError
        An unknown controller, road or actuator, an actuator named with ``valves``, a bad
        speed, or a case given twice (two items of one :func:`case_key`: its rows would share
        a key and its logs one name).
    """
    if text is None:
        return list(DEFAULT_CASES)
    cases: list[Stop] = []
    items: dict[str, str] = {}  # case key -> the item that gave it
    for item in (part.strip() for part in text.split(",")):
        bits = item.split(":")
        if not 2 <= len(bits) <= 4:
            raise RealtimeError(f"--cases: {item!r} is not controller:road[:actuator[:kmh]]")
        controller, road = bits[0], bits[1]
        actuator = bits[2] if len(bits) > 2 and bits[2] else "fast"
        if controller not in ("fbl", "fblpid"):
            raise RealtimeError(f"--cases: controller {controller!r} is not fbl or fblpid")
        if road not in ("dry", "icy"):
            raise RealtimeError(f"--cases: road {road!r} is not dry or icy")
        if valves and len(bits) > 2 and bits[2]:
            raise RealtimeError(
                f"--cases: {item!r} names an actuator, the first-order lag of --hydraulics "
                f"lag; --hydraulics valves has none (write {controller}:{road} or, with a "
                f"speed, {controller}:{road}::kmh)"
            )
        if actuator not in ACTUATOR_TAU:
            raise RealtimeError(f"--cases: actuator {actuator!r} is not fast or table2")
        try:
            speed = float(bits[3]) if len(bits) > 3 else DEFAULT_SPEED_KMH[road]
        except ValueError:
            raise RealtimeError(f"--cases: speed {bits[3]!r} is not a number") from None
        if not (math.isfinite(speed) and STOP_SPEED_M_S * 3.6 < speed <= 120.0):
            raise RealtimeError(f"--cases: speed {speed:g} km/h is not in (4, 120]")
        case = _case(controller, road, actuator, speed)
        key = case_key(case)
        if key in items:
            raise RealtimeError(
                f"--cases: {item!r} is the case {key} again (as {items[key]!r}); give each once"
            )
        items[key] = item
        cases.append(case)
    return cases


def on_car(
    cases: Sequence[Stop],
    wheel_sensor: WheelSensor | None,
    vehicle_speed: VehicleSpeedSource | None,
    hydraulics: Hydraulics | None,
) -> list[Stop]:
    """``cases`` with the real-car options given (None: the case's own, the ideal car's):
    ``--wheel-sensor``, ``--vehicle-speed``, ``--hydraulics`` of ``brake-study --realtime``.

    Raises
    ------
    RealtimeError
        A combination the nodes refuse (:func:`plant.instruments.option_problem`).
    """
    out = []
    for case in cases:
        try:
            out.append(replace(
                case,
                wheel_sensor=case.wheel_sensor if wheel_sensor is None else wheel_sensor,
                vehicle_speed=case.vehicle_speed if vehicle_speed is None else vehicle_speed,
                hydraulics=case.hydraulics if hydraulics is None else hydraulics,
            ))  # fmt: skip
        except ValueError as exc:
            raise RealtimeError(f"{case_key(case)}: {exc}") from None
    return out


def real_car_of(case: Stop) -> RealCar | Absent:
    """The real-car options of a case for its rows; :data:`ABSENT` on the ideal car."""
    if not case.real_car:
        return ABSENT
    return RealCar(case.wheel_sensor, case.vehicle_speed, case.hydraulics)


def stop_metrics(
    case: Stop, trace: metrics.Trace, states: Sequence[State], car: QuarterCar
) -> StopMetrics:
    """The study's metrics of one stop (tools.common.metrics) and its closed-form limits from
    the stop's start speed."""
    run = metrics.run_metrics(trace, slip_reference(trace.t_s))
    v0 = case.speed_m_s
    limit_m = min_stopping_distance_m(case.mu0, car.vehicle, v0, STOP_SPEED_M_S)
    return StopMetrics(
        metrics=run,
        impulse_residual=torque_impulse_residual(car, list(states)),
        limit_distance_m=limit_m,
        # the first-order lag's bound: behind the valves (another build law) it is none
        actuator_limit_distance_m=None
        if case.hydraulics == "valves"
        else actuator_limited_stopping_distance_m(
            case.mu0, car.vehicle, car.actuator, v0, STOP_SPEED_M_S
        ),
        limit_ratio=run.stopping_distance_m / limit_m,
    )


def own_controller(case: Stop) -> str:
    """The case's controller: the real-bus study runs our own ECU.

    Raises
    ------
    RealtimeError
        The case has no controller of ours.
    """
    if case.controller is None:
        raise RealtimeError(f"{case_key(case)}: the real-bus study runs our own ECU")
    return case.controller


def case_head(case: Stop, group: str, key_suffix: str) -> RealtimeHead:
    """The case part of a real-bus row of ``group``, keyed ``<case>_<key_suffix>``
    (:func:`own_controller` raises for a case without our controller)."""
    return RealtimeHead(
        key=f"{case_key(case)}_{key_suffix}",
        case=case_key(case),
        group=group,
        variant=f"default-{own_controller(case)}",
        **stop_fields(case),
        speed_kmh=case.speed_kmh,
        real_car=real_car_of(case),
    )
