"""The simulated twin of a real-bus case: a timing profile from what was measured, run in vbus.sim.

:func:`pool_timing` pools a case's measured stop windows; :func:`measured_profile` turns them
into a :mod:`vbus.timing` profile (medians as latencies, the excess above them as empirical
release-jitter tables, :func:`excess_quantiles_ns`); :func:`simulate_case` runs the case on the
simulated bus with that profile and :func:`twin_run` makes its results.json row, with the metrics
taken both from the plant's 1 ms trace and from its log's ``PLANT_STATE`` frames.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dbc.codec import Codec
from ecu.config import EcuConfig
from plant.config import PlantConfig
from plant.node import TraceSample
from plant.vehicle import State
from tools.common import metrics
from tools.common.records import ABSENT, Absent
from tools.common.runs import (
    frame_counts,
    panic_stop_config,
    run_stop,
    states_from_trace,
    stop_ecu_config,
    stop_nodes,
    stop_simulation,
    trace_of,
)
from tools.common.stop import Stop
from tools.study.realtime_cases import (
    MAX_STOP_S,
    TIMEOUT_FACTOR,
    case_head,
    case_key,
    stop_metrics,
)
from tools.study.realtime_timing import (
    Record,
    StopEnd,
    WindowTiming,
    percentiles,
    select,
    stop_windows,
    trace_from_log,
)
from tools.study.records import (
    FrameCounts,
    NotReproduced,
    RealtimeSimRun,
    SkippedSlots,
    StopMetrics,
    TwinTiming,
)
from vbus.log import read_log
from vbus.presets import profile_from_dict
from vbus.timing import TimingProfile

TWIN_QUANTILE_STEPS = 1000
"""Steps N of the twin's empirical release-jitter tables (N + 1 quantiles at 0, 1/N, ..., 1).

At most one step per measured frame, so that the table follows the measured law (linear between
order statistics) into the last percent, where the host stalls the control loop feels are; a
finer step only repeats values (why 1000, measured: docs/BENCHMARKS.md)."""


def _ns(x: float | None) -> int:
    """Seconds (None: 0) as whole ns, negative (clock mapping) as 0."""
    return max(0, round((x or 0.0) * 1e9))


def _median_ns(values: Sequence[int]) -> int:
    """The p50 of a sample as the profile uses it (:func:`_ns` of its ``percentiles``)."""
    return _ns(percentiles(values).p50_s)


def excess_quantiles_ns(
    first: Sequence[int], second: Sequence[int] = (), steps: int = TWIN_QUANTILE_STEPS
) -> list[int]:
    """Quantiles of J = max(0, (X − m_X) + (Y − m_Y)) at probabilities 0, 1/steps, ..., 1 [ns].

    X and Y are two measured per-frame delay components (samples in ns; an empty one counts as
    0), m their p50 as :func:`measured_profile` puts it in the latency (:func:`_median_ns`), so
    latency + J is the modelled total. X and Y are taken as independent: the law of the sum is
    that of every pair (x_i, y_j) with weight 1 / (n_X n_Y), the exact convolution of the two
    empirical laws (the pooled samples are not paired frame by frame: a lost frame has a
    lateness but no delay). The quantile at p is the smallest sum whose empirical CDF reaches
    p (numpy's ``inverted_cdf``), found by bisection on integer ns with the CDF counted through
    ``searchsorted``: exact, in O(n log n) memory-light steps, never the n_X n_Y pairs. The
    clip at 0 delays a frame faster than the medians to them (J >= 0 in a vbus profile).
    Returns [] when both samples are empty.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    parts = []
    for values in (first, second):
        if len(values) == 0:
            parts.append(np.zeros(1, dtype=np.int64))
        else:
            arr = np.asarray(values, dtype=np.int64) - _median_ns(values)
            parts.append(np.sort(arr))
    if len(first) == 0 and len(second) == 0:
        return []
    a, b = parts
    total = a.size * b.size

    def count(s: int) -> int:
        """How many pairs sum to at most s."""
        return int(np.searchsorted(b, s - a, side="right").sum())

    out: list[int] = []
    lo = int(a[0] + b[0])
    top = int(a[-1] + b[-1])
    for k in range(steps + 1):
        need = -(-k * total // steps)  # ceil(k / steps * total), in integers
        hi = top
        while lo < hi:  # the smallest s in [lo, hi] with count(s) >= need (quantiles rise)
            mid = (lo + hi) // 2
            if count(mid) >= need:
                hi = mid
            else:
                lo = mid + 1
        out.append(max(0, lo))
    return out


def pool_timing(windows: Sequence[WindowTiming], period_ns: int) -> dict[str, Any]:
    """A case's timing pooled over its stops (:func:`timing_of_window` results, with their
    samples): counts summed, percentiles over every stop's samples, the median sent period,
    and the twin's release-jitter quantile tables (:func:`excess_quantiles_ns`):
    ``WHEEL_SPEED`` of send lateness and one-way delay, ``BRAKE_PRESSURE_CMD`` of ECU latency
    and its one-way delay."""
    raw: dict[str, list[int]] = {k: [] for k in ("ws_lateness", "ws_delay", "ecu_latency",
                                                 "cmd_delay", "loop")}  # fmt: skip
    for window in windows:
        for k, values in window.samples_ns.items():
            raw[k] += values
    stops = [w.timing for w in windows]
    return {
        "period_ns": period_ns,
        "ws_sent_period_s": float(np.median([t.ws_sent.period_s for t in stops])),
        "ws_sent_gaps": sum(t.ws_sent.gaps for t in stops),
        "ws_sent_n": sum(t.ws_sent_n for t in stops),
        "ws_lost": sum(t.ws_lost for t in stops),
        "ws_skipped": sum(t.ws_skipped for t in stops),
        "cmd_sent_n": sum(t.cmd_sent_n for t in stops),
        "cmd_lost": sum(t.cmd_lost for t in stops),
        **{k: percentiles(v).to_json() for k, v in raw.items()},
        "twin_jitter_quantiles_ns": {
            "WHEEL_SPEED": excess_quantiles_ns(raw["ws_lateness"], raw["ws_delay"]),
            "BRAKE_PRESSURE_CMD": excess_quantiles_ns(raw["ecu_latency"], raw["cmd_delay"]),
        },
    }


# ----------------------------------------------------------------------------- the simulated twin
def measured_profile(pooled: Mapping[str, Any], name: str, seed: int) -> dict[str, Any]:
    """The vbus timing profile (``profile_from_dict`` data) of what a case measured.

    ``WHEEL_SPEED``: the sender's median period; latency the p50 of the send lateness (against
    the sender's grid) plus the p50 of the one-way delay; empirical release jitter J: the
    quantile table ``pooled["twin_jitter_quantiles_ns"]["WHEEL_SPEED"]`` of the measured
    lateness and delay above those medians (:func:`excess_quantiles_ns`, made by
    :func:`pool_timing`); loss the fraction of sent frames never received (lost on the bus).
    (The simulated plant samples on time and the frame is released late; the real one samples
    when it runs, late, and sends at once: the same delay from the grid, a fresher value.) The
    ECU: processing time the p50 of its latency. ``BRAKE_PRESSURE_CMD``: latency the p50 of its
    one-way delay, empirical jitter of the ECU latency and that delay above their medians (the
    ECU's own spread lands on the command), loss the lost fraction. Negative medians (clock
    mapping) count as 0.

    The real send lateness is 0 for most frames with a heavy tail of host stalls: a uniform
    jitter of width p99 − p50 would delay every frame by half that on average, far more than
    the real bus does; the table keeps the measured shape.

    Slots the plant skipped (``ws_skipped``: a late tick after a host stall sends one frame in
    place of all the slots due meanwhile, :func:`tools.study.realtime_timing.send_lateness`) are not
    in the profile. They are not frames lost on the bus but a longer gap before the next frame,
    which carries the next alive counter and a sample taken when sent; a vbus profile has no
    sender-side gap (its jitter delays every frame of the message and keeps their order), and
    as a drop they would become independent losses with an alive-counter gap at the ECU, which
    the real bus did not have. The twin sends every slot; the report states how many it leaves
    out (:func:`skipped_share`).
    """

    def message(latency: int, table: Sequence[int], drop: float) -> dict[str, Any]:
        out: dict[str, Any] = {"latency_ns": latency, "drop": drop}
        if table and table[-1] > 0:
            out["jitter"] = {"kind": "empirical", "quantiles_ns": [int(q) for q in table]}
        return out

    tables = pooled["twin_jitter_quantiles_ns"]
    ws_n, cmd_n = pooled["ws_sent_n"], pooled["cmd_sent_n"]
    ws = message(
        _ns(pooled["ws_lateness"]["p50_s"]) + _ns(pooled["ws_delay"]["p50_s"]),
        tables["WHEEL_SPEED"],
        pooled["ws_lost"] / ws_n if ws_n else 0.0,
    )
    ws["period_ns"] = round(pooled["ws_sent_period_s"] * 1e9 / 1000) * 1000
    cmd = message(_ns(pooled["cmd_delay"]["p50_s"]), tables["BRAKE_PRESSURE_CMD"],
                  pooled["cmd_lost"] / cmd_n if cmd_n else 0.0)  # fmt: skip
    return {
        "name": name,
        "seed": seed,
        "ecu": {"mode": "event", "processing_ns": _ns(pooled["ecu_latency"]["p50_s"])},
        "messages": {"WHEEL_SPEED": ws, "BRAKE_PRESSURE_CMD": cmd},
    }


def skipped_share(pooled: Mapping[str, Any]) -> SkippedSlots:
    """The sender's skipped ``WHEEL_SPEED`` slots of a case, which the twin does not reproduce
    (:func:`measured_profile`): ``skipped``, ``slots`` (sent + skipped) and their ratio."""
    skipped = int(pooled["ws_skipped"])
    slots = int(pooled["ws_sent_n"]) + skipped
    return SkippedSlots(skipped=skipped, slots=slots, fraction=skipped / slots if slots else 0.0)


def twin_configs(case: Stop, wheel_speed_period_ns: int | None) -> tuple[PlantConfig, EcuConfig]:
    """The simulated plant and ECU of ``case``, as its processes run on the real bus
    (:func:`tools.study.realtime.case_commands`): the plant's panic stop at the case's start
    speed with its hydraulics authority, wheel sensor, vehicle-speed source and hydraulics,
    the ECU event-triggered with the same vehicle-speed source; both with the study's
    timeouts."""
    plant_config = panic_stop_config(
        case.car(),
        wheel_speed_period_ns,
        max_s=MAX_STOP_S,
        initial_speed_m_s=case.speed_m_s,
        hydraulics_authority=case.hydraulics_authority,
        command_timeout_factor=TIMEOUT_FACTOR,
        **case.real_car_options(),
    )
    ecu_config = stop_ecu_config(case, trigger="event", timeout_factor=TIMEOUT_FACTOR)
    return plant_config, ecu_config


def simulate_case(
    case: Stop, profile: TimingProfile, log_path: Path, codec: Codec
) -> tuple[metrics.Trace, list[State], StopEnd, dict[str, Any]]:
    """One stop of ``case`` on the simulated bus under ``profile`` (:func:`twin_configs`); the
    log goes to ``log_path``. Returns the plant's 1 ms trace, its states, the stop's end and
    frame counts."""
    car = case.car()
    samples: list[TraceSample] = []
    plant_config, ecu_config = twin_configs(case, profile.message("WHEEL_SPEED").period_ns)
    plant, ecu = stop_nodes(plant_config, ecu_config, codec, trace=samples.append)
    sim = stop_simulation(profile, codec, plant, ecu, ecu_processing_ns=profile.ecu.processing_ns)
    result = run_stop(sim, plant, max_s=MAX_STOP_S, log_path=log_path)
    states, cmd_t, cmd_nm = states_from_trace(car, plant, samples)
    end = StopEnd(plant.stopping_distance_m, plant.stop_time_s)
    trace = trace_of(car, states, cmd_t[: len(states)], cmd_nm[: len(states)])
    frames = frame_counts(result, ecu, plant)
    return trace, states, end, frames


def twin_run(
    case: Stop, pooled: Mapping[str, Any], interface: str, seed: int, logs: Path, codec: Codec
) -> RealtimeSimRun:
    """The simulated twin of a case (:func:`measured_profile`) as a results.json row, with the
    same metrics from its log's ``PLANT_STATE`` under ``plant_state_metrics``."""
    name = f"sim-measured-{interface}"
    data = measured_profile(pooled, name, seed)
    profile = profile_from_dict(data, name=name)
    log_path = logs / f"{case_key(case)}_sim.log"
    trace, states, end, frames = simulate_case(case, profile, log_path, codec)
    car = case.car()
    ws = data["messages"]["WHEEL_SPEED"]
    timing = TwinTiming(
        name=name,
        period_s=ws["period_ns"] / 1e9,
        latency_s=ws["latency_ns"] / 1e9,
        jitter_s=profile.message("WHEEL_SPEED").jitter.bound_ns / 1e9,  # J's largest value
        jitter_kind=profile.message("WHEEL_SPEED").jitter.kind,
        drop_rate=ws["drop"],
        bus_load=0.0, bus=True, quantize=True, quantized=True,
        profile=data,
        not_reproduced=NotReproduced(ws_skipped_slots=skipped_share(pooled)),
    )  # fmt: skip
    # The simulated bus's log holds the frames of its two nodes alone: each one sent by the
    # node it belongs to, as a real plant's log marks its own (stop_windows takes those).
    logged = [Record(t, codec.message_name(f.arbitration_id) or "", False, f.data)
              for t, f in read_log(log_path)]  # fmt: skip
    windows = stop_windows(logged, codec)
    plant_state_metrics: StopMetrics | Absent = ABSENT
    if windows:
        ps_trace, ps_states = trace_from_log(
            windows[0], select(logged, "BRAKE_PRESSURE_CMD"), end, car, codec
        )
        plant_state_metrics = stop_metrics(case, ps_trace, ps_states, car)
    return RealtimeSimRun(
        head=case_head(case, "realtime-sim", name),
        timing=timing,
        trace_source="plant",
        stopped=end.distance_m is not None,
        metrics=stop_metrics(case, trace, states, car),
        frames=FrameCounts(**frames),
        plant_state_metrics=plant_state_metrics,
    )
