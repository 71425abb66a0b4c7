"""Executing one run spec: build plant, road and controller, run it, compute the metrics.

``continuous`` runs the controller at the plant's step on exact measurements (the paper's
setting, :mod:`tools.direct_loop`). The ablation timings (``zoh-``/``zohq-``) run the same
direct loop with the controller sampled every period and held (:class:`SampleAndHold`), on exact
or DBC-quantised measurements. Every other timing runs :class:`ecu.node.EcuNode` and
:class:`plant.node.PlantNode` on the simulated CAN bus of :mod:`vbus.sim`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from dbc import load_database
from dbc.codec import Codec
from dbc.secoc import SecOcContext
from ecu.control import Measurement, make_controller
from ecu.control.pid import LeadLagPid
from ecu.node import EcuConfig, EcuNode
from ecu.reference import ReferenceModel
from plant.actuator import ActuatorParams
from plant.driver import PanicStop
from plant.limits import (
    road_actuator_limited_stopping_distance_m,
    road_min_stopping_distance_m,
    torque_impulse_residual,
)
from plant.node import PlantConfig, PlantNode, TraceSample
from plant.params import VehicleParams
from plant.road import Road, constant
from plant.road import step as road_step
from plant.tyre import PaperFriction
from plant.vehicle import STOP_SPEED_M_S, QuarterCar, State
from tools import metrics
from tools.direct_loop import SampleAndHold, run_direct_loop
from tools.matrix import DEFAULT_KAPPA, ICE_CHANGE_M, ROADS, V0_KMH, RunSpec
from vbus.log import write_log
from vbus.presets import profile_from_dict
from vbus.secoc_store import run_key
from vbus.sim import Simulation
from vbus.timing import TimingProfile

PLANT_STEP_S = 1e-3
MAX_RUN_S = 30.0
DRIVER_PRESSURE_BAR = 150.0
"""A panic stop from t = 0 (a step): 150 bar × 10 Nm/bar > 1200 Nm, the driver cap never binds."""


def _background_ids() -> list[int]:
    codec = Codec()
    cmd = codec.frame_id("BRAKE_PRESSURE_CMD")
    wheel = codec.frame_id("WHEEL_SPEED")
    demand = codec.frame_id("BRAKE_DEMAND")
    low = [0x300, 0x600, 0x700]
    assert min(low) > max(cmd, wheel, demand)
    return [min(cmd, wheel) // 2, (cmd + wheel) // 2, (wheel + demand) // 2, *low]


BACKGROUND_IDS = _background_ids()
"""Background frame ids, placed from the DBC's ids: the first wins arbitration over all of
ours, the second sits between BRAKE_PRESSURE_CMD and WHEEL_SPEED, the third between
WHEEL_SPEED and BRAKE_DEMAND, the rest lose to the control loop's frames. None is a DBC id
(`vbus.timing.BusProfile` rejects those)."""

TRACE_STEP_S = 2e-3
"""Figures get the trace decimated to this step."""

FIGURE_TIMINGS = ("continuous", "can-10ms", "can-20ms", "can-10ms-loss5")
"""Runs of these timings carry their trace back for the figures."""


def make_road(spec: RunSpec) -> Road:
    """The plant's road of ``spec`` (dry→ice changes at :data:`ICE_CHANGE_M`)."""
    return make_road_of(spec.road, spec.lambda0)


def make_road_of(road_name: str, lambda0: float) -> Road:
    """The plant's road ``road_name`` of :data:`tools.matrix.ROADS` with slip optimum λ0."""
    first, after = ROADS[road_name]
    model = PaperFriction(mu0=first, lambda0=lambda0)
    if after is None:
        return constant(model)
    return road_step(model, PaperFriction(mu0=after, lambda0=lambda0), ICE_CHANGE_M, "distance")


def make_car(spec: RunSpec) -> QuarterCar:
    """Quarter car of Table 2 with the spec's actuator and road."""
    return QuarterCar(VehicleParams(), ActuatorParams(time_constant_s=spec.tau_s), make_road(spec))


def controller_options(spec: RunSpec) -> dict[str, Any]:
    """make_controller options: the ECU's nominal μ0/λ0 (start of the road), κ, the variant's."""
    opts: dict[str, Any] = {"mu0": spec.mu0, "lambda0": spec.lambda0}
    if spec.controller in ("fbl", "fblpid"):
        opts["kappa_per_s"] = spec.kappa
    opts.update(spec.options)
    return opts


@cache
def dbc_resolutions() -> dict[str, float]:
    """Scale (resolution) of the measured signals, read from the DBC: WheelSpeed [rad/s],
    VehicleSpeed [m/s] (WHEEL_SPEED), DriverPressure [bar] (BRAKE_DEMAND)."""
    db = load_database()
    out = {}
    for message, signal in (("WHEEL_SPEED", "WheelSpeed"), ("WHEEL_SPEED", "VehicleSpeed"),
                            ("BRAKE_DEMAND", "DriverPressure")):  # fmt: skip
        out[signal] = float(db.get_message_by_name(message).get_signal_by_name(signal).scale)
    return out


def quantise(measurement: Measurement) -> Measurement:
    """Round each measured value to its DBC resolution (as the codec's round(x / scale) does)."""
    q = dbc_resolutions()

    def r(x: float, step: float) -> float:
        return round(x / step) * step

    return Measurement(
        r(measurement.wheel_speed_rad_s, q["WheelSpeed"]),
        r(measurement.vehicle_speed_m_s, q["VehicleSpeed"]),
        r(measurement.driver_pressure_bar, q["DriverPressure"]),
    )


def _identity(measurement: Measurement) -> Measurement:
    return measurement


def mechanism(periods_s: list[float]) -> dict[str, object]:
    """The PID's gain to one wheel-speed quantum: why FBL+PID amplifies the DBC resolution.

    Eq. (23) at high frequency is Kp·(Td s)/(ψ Td s) = Kp/ψ [Nm per unit slip] (Table 1, the
    defaults of :class:`ecu.control.pid.LeadLagPid`); its backward-Euler form at step T gives a
    slip step the gain Kp·(Td/T + 1)/(ψ Td/T + 1) on its first sample (plus Kp·T/Ti from the
    integral, ignored). One WheelSpeed quantum Δω changes λ = 1 − rω/v by r·Δω/v.
    """
    pid = LeadLagPid()
    res = dbc_resolutions()
    r = VehicleParams().wheel_radius_m
    inertia = VehicleParams().wheel_inertia_kg_m2
    hf = pid.kp / pid.psi
    speeds = [V0_KMH / 3.6, 10.0, 5.0, STOP_SPEED_M_S]
    discrete = {
        f"{t * 1e3:g}": pid.kp * (pid.td_s / t + 1.0) / (pid.psi * pid.td_s / t + 1.0)
        for t in periods_s
    }
    return {
        "kp": pid.kp, "psi": pid.psi, "td_s": pid.td_s, "ti_s": pid.ti_s,
        "hf_gain_nm_per_slip": hf,
        "discrete_gain_nm_per_slip": discrete,
        "wheel_speed_resolution_rad_s": res["WheelSpeed"],
        "vehicle_speed_resolution_m_s": res["VehicleSpeed"],
        "wheel_radius_m": r,
        "kappa_per_s": DEFAULT_KAPPA,
        "wheel_inertia_kg_m2": inertia,
        "fbl_nm_per_quantum": DEFAULT_KAPPA * inertia * res["WheelSpeed"],
        "by_speed": [
            {"v_m_s": v, "slip_quantum": r * res["WheelSpeed"] / v,
             "nm_per_quantum": hf * r * res["WheelSpeed"] / v,
             "nm_per_quantum_discrete": {k: g * r * res["WheelSpeed"] / v
                                         for k, g in discrete.items()}}
            for v in speeds
        ],
    }  # fmt: skip


def run_continuous(spec: RunSpec) -> tuple[list[State], list[float], list[float]]:
    """The paper's setting via :func:`tools.direct_loop.run_direct_loop` (1 ms, exact).

    For an ablation timing the controller is sampled every period and held
    (:class:`tools.direct_loop.SampleAndHold`), on quantised measurements for ``zohq-``.
    Returns the plant states (the last one at the 4 km/h crossing), and the command times and
    torques (kb·Pb clipped to 1200 Nm, held until the next one).
    """
    car = make_car(spec)
    ctrl = make_controller(spec.controller, **controller_options(spec))
    if not spec.timing.continuous:
        every = round(spec.timing.period_s / PLANT_STEP_S)
        measure: Callable[[Measurement], Measurement] = (
            quantise if spec.timing.quantize else _identity
        )
        ctrl = SampleAndHold(ctrl, every, measure)
    res = run_direct_loop(
        ctrl, car, driver_pressure_bar=DRIVER_PRESSURE_BAR, dt_s=PLANT_STEP_S, max_time_s=MAX_RUN_S
    )
    states = [
        State(float(t), float(v), float(w), float(tb), float(s))
        for t, v, w, tb, s in zip(
            res.t_s, res.v_m_s, res.omega_rad_s, res.torque_nm, res.distance_m, strict=True
        )
    ]
    last = states[-1]
    states.append(State(res.stop_time_s, STOP_SPEED_M_S if res.stopped else last.v_m_s,
                        last.omega_rad_s, last.torque_nm, res.stopping_distance_m))  # fmt: skip
    kb, t_max = car.actuator.gain_nm_per_bar, car.actuator.max_torque_nm
    cmd = np.minimum(res.pressure_bar * kb, t_max)
    return states, [float(t) for t in res.t_s], [float(c) for c in cmd]


def timing_profile(spec: RunSpec, seed: int) -> TimingProfile:
    """The vbus timing profile of the spec's timing (see :class:`tools.matrix.TimingSpec`)."""
    t = spec.timing
    period_ns = round(t.period_s * 1e9)
    default: dict[str, Any] = {"latency_ns": round(t.latency_s * 1e9), "drop": t.drop_rate}
    if t.jitter_s > 0:
        default["jitter"] = {"kind": "uniform", "bound_ns": round(t.jitter_s * 1e9)}
    data: dict[str, Any] = {
        "name": t.name,
        "seed": seed,
        "default": default,
        "ecu": {"mode": "event"},
        "messages": {"WHEEL_SPEED": {"period_ns": period_ns}},
    }
    if t.bus_load > 0:
        data["bus"] = {"background_load": t.bus_load, "background_ids": BACKGROUND_IDS}
    return profile_from_dict(data, name=t.name)


def run_can(
    spec: RunSpec, car: QuarterCar, seed: int, log_path: Path | None
) -> tuple[list[State], list[float], list[float], dict[str, Any]]:
    """ECU and plant nodes on the simulated bus; returns states, commands and frame counts."""
    period_ns = round(spec.timing.period_s * 1e9)
    samples: list[TraceSample] = []
    codec = Codec()
    # Each node its own freshness counters, both with the run's key.
    key = run_key(f"{seed}:{spec.key}") if spec.secoc else None
    plant = PlantNode(
        PlantConfig(
            vehicle=car.vehicle, actuator=car.actuator, road=car.road,
            driver=PanicStop(pressure_bar=DRIVER_PRESSURE_BAR, ramp_s=0.0),
            wheel_speed_period_ns=period_ns, max_step_s=PLANT_STEP_S,
            max_duration_ns=round(MAX_RUN_S * 1e9),
            hydraulics_authority=spec.hydraulics_authority,
        ),
        codec=codec, trace=samples.append, secoc=None if key is None else SecOcContext(key),
    )  # fmt: skip
    ecu = EcuNode(
        EcuConfig(
            controller=spec.controller, controller_options=controller_options(spec),
            trigger="event", wheel_speed_period_ns=period_ns,
        ),
        codec=codec, secoc=None if key is None else SecOcContext(key),
    )  # fmt: skip
    profile = timing_profile(spec, seed)
    sim = Simulation(profile, message_name=codec.message_name)
    sim.add_node("plant", plant)
    sim.add_node("ecu", ecu, processing_ns=profile.ecu.processing_ns)
    result = sim.run(until_ns=round(MAX_RUN_S * 1e9) + 1, stop=lambda: plant.finished)
    if log_path is not None:
        write_log(result, log_path)
    states, cmd_t, cmd_nm = states_from_trace(car, plant, samples)
    counters = result.counters
    frames: dict[str, Any] = {
        "sent": sum(c.sent for c in counters.values()),
        "received": sum(c.delivered for c in counters.values()),
        "dropped": sum(c.dropped for c in counters.values()),
        "rejected": ecu.rejected_total + sum(plant.rejected.values()),
        "rejected_ecu": ecu.rejected_total,
        "rejected_plant": sum(plant.rejected.values()),
        "bus_utilisation": result.utilisation,
        "by_message": {k: {"sent": c.sent, "delivered": c.delivered, "dropped": c.dropped}
                       for k, c in counters.items() if not k.startswith("0x")},
    }  # fmt: skip
    if spec.secoc:
        frames["auth_rejected"] = ecu.auth_failures + plant.rejected["auth"]
    return states, cmd_t[: len(states)], cmd_nm[: len(states)], frames


def states_from_trace(
    car: QuarterCar, plant: PlantNode, samples: Sequence[TraceSample]
) -> tuple[list[State], list[float], list[float]]:
    """Plant states and the applied torque command from a finished plant node's trace.

    The trace carries no distance: it is integrated from speed by the trapezoid rule, and the
    last state takes the plant's exact stopping distance. The command is kb·P (clipped to the
    actuator's maximum) held from the previous sample on.
    """
    states = [car.initial_state(car_speed(plant))]
    cmd_t, cmd_nm = [0.0], [0.0]
    kb, t_max = car.actuator.gain_nm_per_bar, car.actuator.max_torque_nm
    dist = 0.0
    for s in samples:
        prev = states[-1]
        dist += 0.5 * (prev.v_m_s + s.v_m_s) * (s.t_s - prev.t_s)
        cmd_t.append(prev.t_s)
        cmd_nm.append(min(s.applied_pressure_bar * kb, t_max))
        states.append(State(s.t_s, s.v_m_s, s.omega_rad_s, s.torque_nm, dist))
    if plant.stopping_distance_m is not None:
        last = states[-1]
        states[-1] = State(last.t_s, last.v_m_s, last.omega_rad_s, last.torque_nm,
                           plant.stopping_distance_m)  # fmt: skip
    return states, cmd_t, cmd_nm


def car_speed(plant: PlantNode) -> float:
    """The plant's configured start speed."""
    return plant.config.initial_speed_m_s


def lock_free_torque_nm(mu0: float, lambda0: float, vehicle: VehicleParams, v_m_s: float) -> float:
    """Largest torque the wheel carries at steady slip λ0 (peak friction) at speed v [Nm].

    From eq. (1) with ω = (1 − λ0) v / r and the car decelerating at (μ0 Fz + C v²)/m (eq. 2):
    Tb = r μ0 Fz + J (1 − λ0)(μ0 Fz + C v²)/(m r) − B ω. Any larger held torque drives the slip
    past the friction peak into lock.
    """
    m, j, r = vehicle.mass_kg, vehicle.wheel_inertia_kg_m2, vehicle.wheel_radius_m
    fz = vehicle.normal_force_n
    omega = (1.0 - lambda0) * v_m_s / r
    decel_force = mu0 * fz + vehicle.drag_coeff_kg_m * v_m_s**2
    return (
        r * mu0 * fz
        + j * (1.0 - lambda0) * decel_force / (m * r)
        - vehicle.bearing_friction_nm_s * omega
    )


def bounds(spec: RunSpec) -> dict[str, float]:
    """Closed-form distance limits and the lock-free torque limit for the spec's road.

    Both distance limits are taken on the road the plant drives (:func:`make_road`), surface by
    surface: on dry→ice the change is by travelled distance (:data:`ICE_CHANGE_M`), so the
    limit is the dry closed form up to the change and the icy one from the speed reached there
    (:func:`plant.limits.road_min_stopping_distance_m`; a change by time would first need the
    distance covered by then under peak braking, which that function also handles), and the
    actuator bound switches its friction cap at the same point
    (:func:`plant.limits.road_actuator_limited_stopping_distance_m`). The lock-free torque uses
    the start road's μ0 (the largest on dry→ice, reached at the highest speeds).
    """
    # The bounds depend on the road, λ0 and τ only, and the actuator bound integrates a
    # 0.1 ms RK4 over the whole stop (~0.1 s of CPU): computed once per combination.
    return dict(_bounds(spec.road, spec.lambda0, spec.tau_s))


@cache
def _bounds(road_name: str, lambda0: float, tau_s: float) -> tuple[tuple[str, float], ...]:
    vehicle = VehicleParams()
    v1, v2 = V0_KMH / 3.6, STOP_SPEED_M_S
    first, after = ROADS[road_name]
    road = make_road_of(road_name, lambda0)
    mu_low = min(m for m in (first, after) if m is not None)
    speeds = np.linspace(v2, v1, 50)
    lock_free = max(lock_free_torque_nm(first, lambda0, vehicle, float(v)) for v in speeds)
    actuator = ActuatorParams(time_constant_s=tau_s)
    return (
        ("limit_distance_m", road_min_stopping_distance_m(road, vehicle, v1, v2)),
        (
            "actuator_limit_distance_m",
            road_actuator_limited_stopping_distance_m(road, vehicle, actuator, v1, v2),
        ),
        ("lock_free_torque_nm", lock_free),
        ("mu_low", mu_low),
    )


def _trace(
    states: list[State], car: QuarterCar, cmd_t: list[float], cmd_nm: list[float]
) -> metrics.Trace:
    arr = np.array([(s.t_s, s.v_m_s, s.omega_rad_s, s.torque_nm, s.distance_m) for s in states])
    slip = np.array([car.slip(s) for s in states])
    return metrics.Trace(
        t_s=arr[:, 0], v_m_s=arr[:, 1], omega_rad_s=arr[:, 2], torque_nm=arr[:, 3],
        distance_m=arr[:, 4], slip=slip,
        command_t_s=np.asarray(cmd_t, dtype=np.float64),
        command_nm=np.asarray(cmd_nm, dtype=np.float64),
    )  # fmt: skip


def _decimate(trace: metrics.Trace, lambda_d: np.ndarray) -> dict[str, list[float]]:
    t = trace.t_s
    grid = np.arange(0.0, t[-1], TRACE_STEP_S)
    out = {"t_s": grid}
    for name in ("v_m_s", "omega_rad_s", "torque_nm", "slip"):
        out[name] = np.interp(grid, t, getattr(trace, name))
    out["lambda_d"] = np.interp(grid, t, lambda_d)
    idx = np.clip(np.searchsorted(trace.command_t_s, grid, side="right") - 1, 0, None)
    out["command_nm"] = trace.command_nm[idx] if trace.command_nm.size else grid * 0.0
    return {k: [round(float(x), 5) for x in v] for k, v in out.items()}


def execute(spec: RunSpec, seed: int, out: Path) -> dict[str, Any]:
    """Run ``spec`` and return its results.json row (plus a ``trace`` for the figures)."""
    car = make_car(spec)
    frames: dict[str, Any] = {}
    if not spec.timing.on_bus:
        states, cmd_t, cmd_nm = run_continuous(spec)
    else:
        log_path = out / "logs" / f"{spec.key}.log" if spec.log else None
        states, cmd_t, cmd_nm, frames = run_can(spec, car, seed, log_path)
    trace = _trace(states, car, cmd_t, cmd_nm)
    ref = ReferenceModel()
    lambda_d = np.array([ref.closed_form(t) for t in trace.t_s])
    row: dict[str, Any] = {
        "key": spec.key,
        "group": spec.group,
        "controller": spec.controller,
        "variant": spec.variant,
        "options": dict(spec.options),
        "road": spec.road,
        "mu0": spec.mu0,
        "lambda0": spec.lambda0,
        "kappa": spec.kappa,
        "tau_s": spec.tau_s,
        "timing": spec.timing.as_dict(),
        "hydraulics_authority": spec.hydraulics_authority,
        "stopped": bool(states[-1].v_m_s <= STOP_SPEED_M_S + 1e-9),
    }
    row.update(metrics.run_metrics(trace, lambda_d))
    row["impulse_residual"] = torque_impulse_residual(car, states)
    row.update(bounds(spec))
    row["limit_ratio"] = row["stopping_distance_m"] / row["limit_distance_m"]
    row["frames"] = frames
    if not all(math.isfinite(v) for v in (row["ise"], row["stopping_distance_m"])):
        row["stopped"] = False
    if spec.group == "core" and spec.timing.name in FIGURE_TIMINGS:
        row["trace"] = _decimate(trace, lambda_d)
    return row
