"""Building and running a stop: road, car, plant and ECU nodes, the simulated bus, the direct loop.

The one way every tool builds a run. A :class:`tools.common.stop.Stop` builds its own physics
(road, car, controller options); :func:`panic_stop_config` and :func:`stop_ecu_config` the
plant's and the ECU's configurations, :func:`stop_nodes` the plant and ECU nodes (with SecOC on
a key; a study run's configurations: :func:`spec_configs`), :func:`stop_simulation` the
simulated bus that hosts them and :func:`run_stop` runs it to the end of the stop.
:func:`run_continuous` and :func:`run_can` are a study run spec's two ways
(:class:`tools.common.stop.RunSpec`):

``continuous`` runs the controller at the plant's step on exact measurements (the paper's
setting, :mod:`tools.common.direct_loop`). The ablation timings (``zoh-``/``zohq-``) run the same
direct loop with the controller sampled every period and held (:class:`SampleAndHold`), on exact
or DBC-quantised measurements. Every other timing runs :class:`ecu.node.EcuNode` and
:class:`plant.node.PlantNode` on the simulated CAN bus of :mod:`vbus.sim`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from dbc import load_database
from dbc.codec import Codec
from dbc.errors import FrameError
from dbc.secoc import SecOcContext
from ecu.config import EcuConfig
from ecu.control import Measurement
from ecu.node import EcuNode
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.node import PlantNode, TraceSample
from plant.vehicle import STOP_SPEED_M_S, QuarterCar, State
from tools.common import metrics
from tools.common.direct_loop import SampleAndHold, run_direct_loop
from tools.common.presets import DRIVER_PRESSURE_BAR, MAX_RUN_S, PLANT_STEP_S
from tools.common.replica import NO_SHIFT, StartShift
from tools.common.stop import RunSpec, Stop
from vbus.log import write_log
from vbus.node import Node
from vbus.presets import profile_from_dict
from vbus.result import LoggedFrame, SimResult
from vbus.secoc_store import run_key
from vbus.sim import Simulation
from vbus.timing import TimingProfile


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


def run_continuous(spec: RunSpec) -> tuple[list[State], list[float], list[float]]:
    """The paper's setting via :func:`tools.common.direct_loop.run_direct_loop` (1 ms, exact).

    For an ablation timing the controller is sampled every period and held
    (:class:`tools.common.direct_loop.SampleAndHold`), on quantised measurements for ``zohq-``.
    Returns the plant states (the last one at the 4 km/h crossing), and the command times and
    torques (kb·Pb clipped to 1200 Nm, held until the next one).
    """
    car = spec.stop.car()
    ctrl = spec.stop.make_controller()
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
    """The vbus timing profile of the spec's timing (:class:`tools.common.presets.TimingSpec`)."""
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


def panic_stop_config(
    car: QuarterCar, wheel_speed_period_ns: int | None, *, max_s: float = MAX_RUN_S, **options: Any
) -> PlantConfig:
    """The plant of a panic stop of ``car`` (:data:`DRIVER_PRESSURE_BAR` from t = 0, the plant
    step :data:`PLANT_STEP_S`, ended after ``max_s``); ``options``: further
    :class:`plant.config.PlantConfig` fields (start speed, hydraulics, timeouts)."""
    return PlantConfig(
        vehicle=car.vehicle,
        actuator=car.actuator,
        road=car.road,
        driver=PanicStop(pressure_bar=DRIVER_PRESSURE_BAR, ramp_s=0.0),
        wheel_speed_period_ns=wheel_speed_period_ns,
        max_step_s=PLANT_STEP_S,
        max_duration_ns=round(max_s * 1e9),
        **options,
    )


def stop_nodes(
    plant_config: PlantConfig,
    ecu_config: EcuConfig,
    codec: Codec,
    *,
    secoc_key: bytes | None = None,
    trace: Callable[[TraceSample], None] | None = None,
) -> tuple[PlantNode, EcuNode]:
    """The plant and the ECU of one stop on ``codec``; with ``secoc_key`` both secured, each
    with its own freshness counters (a context each) on that key; ``trace``: the plant's."""
    plant = PlantNode(
        plant_config,
        codec=codec,
        trace=trace,
        secoc=None if secoc_key is None else SecOcContext(secoc_key),
    )
    ecu = EcuNode(
        ecu_config, codec=codec, secoc=None if secoc_key is None else SecOcContext(secoc_key)
    )
    return plant, ecu


def stop_ecu_config(stop: Stop, **options: Any) -> EcuConfig:
    """Our ECU in ``stop``: its controller with its options and the stop's vehicle-speed
    source; ``options``: further :class:`ecu.config.EcuConfig` fields (trigger, period,
    timeouts).

    Raises
    ------
    ValueError
        The stop's ECU is not ours (``controller`` None).
    """
    if stop.controller is None:
        raise ValueError("no controller of ours to configure (the ECU is not ours)")
    options.setdefault("vehicle_speed", stop.vehicle_speed)
    return EcuConfig(
        controller=stop.controller,
        controller_options=stop.controller_options(),
        step_dt=stop.step_dt,
        **options,
    )


def spec_configs(
    spec: RunSpec, car: QuarterCar, shift: StartShift = NO_SHIFT
) -> tuple[PlantConfig, EcuConfig]:
    """The plant and ECU of a study run on the bus (for :func:`stop_nodes`): ``car``'s panic
    stop and the spec's controller, event-triggered, at the spec's ``WHEEL_SPEED`` period,
    with the spec's wheel sensor, vehicle-speed source (the same on both nodes) and
    hydraulics; ``shift``: the plant's start shifted
    (:class:`tools.common.replica.StartShift`)."""
    period_ns = round(spec.timing.period_s * 1e9)
    stop = spec.stop
    plant_config = panic_stop_config(
        car,
        period_ns,
        initial_speed_m_s=stop.speed_m_s,
        hydraulics_authority=stop.hydraulics_authority,
        **stop.real_car_options(),
    )
    ecu_config = stop_ecu_config(stop, trigger="event", wheel_speed_period_ns=period_ns)
    return shift.apply(plant_config), ecu_config


def stop_simulation(
    profile: TimingProfile,
    codec: Codec,
    plant: Node,
    ecu: Node,
    *,
    ecu_processing_ns: int = 0,
    unprofiled: Sequence[tuple[str, Node]] = (),
) -> Simulation:
    """The simulated bus of one stop, ready to run: ``plant`` and ``ecu`` (the nodes or what
    hosts them: a fault injector, a recorder) hosted as ``plant`` and ``ecu`` under
    ``profile``, the ECU's outputs ``ecu_processing_ns`` after their cause; ``unprofiled``:
    further nodes whose frames the profile leaves alone (an attacker)."""
    sim = Simulation(profile, message_name=codec.message_name)
    sim.add_node("plant", plant)
    sim.add_node("ecu", ecu, processing_ns=ecu_processing_ns)
    for name, node in unprofiled:
        sim.add_node(name, node, profiled=False)
    return sim


def run_stop(
    sim: Simulation,
    plant: PlantNode,
    *,
    max_s: float = MAX_RUN_S,
    log_path: str | Path | None = None,
) -> SimResult:
    """Run ``sim`` until ``plant`` has finished its stop or ``max_s`` has passed (the plant's
    own limit, so it always finishes first); ``log_path``: write every frame there."""
    result = sim.run(until_ns=round(max_s * 1e9) + 1, stop=lambda: plant.finished)
    if log_path is not None:
        write_log(result, log_path)
    return result


def frame_counts(result: SimResult, ecu: EcuNode, plant: PlantNode) -> dict[str, Any]:
    """Frames sent, received and dropped on the bus, and rejected by either node."""
    counters = result.counters
    return {
        "sent": sum(c.sent for c in counters.values()),
        "received": sum(c.delivered for c in counters.values()),
        "dropped": sum(c.dropped for c in counters.values()),
        "rejected": ecu.rejected_total + sum(plant.rejected.values()),
    }


def run_can(
    spec: RunSpec,
    car: QuarterCar,
    seed: int,
    log_path: Path | None,
    shift: StartShift = NO_SHIFT,
) -> tuple[list[State], list[float], list[float], dict[str, Any]]:
    """ECU and plant nodes on the simulated bus; returns states, commands and frame counts.
    ``shift``: the plant's start shifted (:class:`tools.common.replica.StartShift`)."""
    samples: list[TraceSample] = []
    codec = Codec()
    key = run_key(f"{seed}:{spec.key}") if spec.stop.secoc else None
    configs = spec_configs(spec, car, shift)
    plant, ecu = stop_nodes(*configs, codec, secoc_key=key, trace=samples.append)
    profile = timing_profile(spec, seed)
    sim = stop_simulation(profile, codec, plant, ecu, ecu_processing_ns=profile.ecu.processing_ns)
    result = run_stop(sim, plant, log_path=log_path)
    states, cmd_t, cmd_nm = states_from_trace(car, plant, samples)
    counters = result.counters
    frames = frame_counts(result, ecu, plant)
    frames.update({
        "rejected_ecu": ecu.rejected_total,
        "rejected_plant": sum(plant.rejected.values()),
        "bus_utilisation": result.utilisation,
        "by_message": {k: {"sent": c.sent, "delivered": c.delivered, "dropped": c.dropped}
                       for k, c in counters.items() if not k.startswith("0x")},
    })  # fmt: skip
    estimate = speed_estimate_errors(result.log, codec)
    if estimate is not None:
        frames["speed_estimate"] = dict(
            zip(("rms_m_s", "worst_m_s", "samples"), estimate, strict=True)
        )
    if spec.stop.secoc:
        frames["auth_rejected"] = ecu.auth_failures + plant.rejected["auth"]
    return states, cmd_t[: len(states)], cmd_nm[: len(states)], frames


def speed_estimate_errors(
    log: Sequence[LoggedFrame], codec: Codec
) -> tuple[float, float, int] | None:
    """RMS and worst |error| [m/s] of the ECU's logged speed estimate, and the sample count.

    Each valid ``ECU_SPEED_ESTIMATE.ReferenceSpeed`` is compared with the ground truth of the
    sample it was computed from: the ``WHEEL_SPEED`` whose alive counter its ``SampleCounter``
    names, the latest such logged before it, no more counter steps back than the latest
    logged sample is ahead (:func:`_source_index`: an ECU lagging up to half a counter cycle),
    and that sample's tick's
    ``PLANT_STATE.TrueVehicleSpeed``: the first ``PLANT_STATE`` logged after the sample and
    before the next (brake-plant sends a tick's ``PLANT_STATE`` after its ``WHEEL_SPEED``).
    Pairing by the log's order and the counters, not by time, holds on a bus that delays
    either node: an ECU that lags a sample or more behind, a plant preempted between its two
    frames. An estimate with no ground truth is left out: one computed from a sample without a
    ``PLANT_STATE`` of its own (the car parked between stops, a ``WHEEL_SPEED`` period
    shorter than ``PLANT_STATE``'s), or from a sample not in the log (a frame that fails its
    CRC or range counts as not logged). None when no estimate
    could be compared (the ECU measured the vehicle speed). Both signals are in their DBC
    resolutions (0.01 m/s), so an exact estimate shows errors up to one quantum.
    """
    estimate_id = codec.frame_id("ECU_SPEED_ESTIMATE")
    truth_id = codec.frame_id("PLANT_STATE")
    sample_id = codec.frame_id("WHEEL_SPEED")
    counters = codec.e2e_spec("WHEEL_SPEED")
    if counters is None:  # no alive counter to pair by (a DBC off the nodes' contract)
        return None
    cycle = counters.counter_modulus
    sample_counters: list[int | None] = []
    truth_of_sample: list[float | None] = []  # per logged sample, its tick's true speed
    # (the index of its sample, its speed) per judged estimate: the sample's truth may be
    # logged after the estimate (the ECU's frames outrank PLANT_STATE on the bus)
    estimates: list[tuple[int, float]] = []
    for entry in log:
        ident = entry.frame.arbitration_id
        if ident not in (sample_id, truth_id, estimate_id):
            continue
        try:
            decoded = codec.decode(entry.frame)
        except FrameError:  # a frame of a real bus's log that fails its CRC or range: none
            continue
        if ident == sample_id:
            sample_counters.append(decoded.counter)
            truth_of_sample.append(None)
        elif ident == truth_id:
            if truth_of_sample and truth_of_sample[-1] is None:
                truth_of_sample[-1] = float(decoded.signals["TrueVehicleSpeed"])
        else:
            signals = decoded.signals
            if signals["ReferenceSpeedValid"] != 1:
                continue
            source = _source_index(sample_counters, int(signals["SampleCounter"]), cycle)
            if source is not None:
                estimates.append((source, float(signals["ReferenceSpeed"])))
    errors = [
        speed - truth
        for source, speed in estimates
        if (truth := truth_of_sample[source]) is not None
    ]
    if not errors:
        return None
    values = np.array(errors)
    return float(np.sqrt(np.mean(values**2))), float(np.max(np.abs(values))), len(values)


def _source_index(sample_counters: Sequence[int | None], counter: int, cycle: int) -> int | None:
    """The index of the logged sample an estimate of ``counter`` came from, or None.

    The estimate is logged after its sample, so its sample is the latest logged one whose
    counter is ``counter`` no further back than the counter steps from it to the latest logged
    sample, ``(latest - counter) mod cycle``: further back is a sample of an earlier counter
    cycle, the estimate's own missing from the log. Those steps are the ECU's lag in samples;
    more than half a cycle is no lag but a sample missing at the end of the log (the latest
    logged is then before the estimate's own): left out too.
    """
    if not sample_counters or sample_counters[-1] is None:
        return None
    steps = (sample_counters[-1] - counter) % cycle
    if steps > cycle // 2:
        return None
    last = len(sample_counters) - 1
    for index in range(last, max(last - steps, 0) - 1, -1):
        if sample_counters[index] == counter:
            return index
    return None


def trace_of(
    car: QuarterCar, states: Sequence[State], cmd_t: Sequence[float], cmd_nm: Sequence[float]
) -> metrics.Trace:
    """The metrics' view of a run: its states, their slip on ``car``, the held command."""
    arr = np.array([(s.t_s, s.v_m_s, s.omega_rad_s, s.torque_nm, s.distance_m) for s in states])
    return metrics.Trace(
        t_s=arr[:, 0], v_m_s=arr[:, 1], omega_rad_s=arr[:, 2], torque_nm=arr[:, 3],
        distance_m=arr[:, 4], slip=np.array([car.slip(s) for s in states]),
        command_t_s=np.asarray(cmd_t, dtype=np.float64),
        command_nm=np.asarray(cmd_nm, dtype=np.float64),
    )  # fmt: skip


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
