"""``brake-study --realtime``: the key cases with the ECU as a separate process on a real bus.

For each case (controller, road, actuator, start speed) this process starts ``python -m ecu``
and then ``python -m plant --stops N`` on the given python-can bus, each with ``--log``. The
plant's log holds its own frames stamped as sent and the ECU's stamped as received (kernel
time), the ECU's log the reverse, all on this host's ``CLOCK_REALTIME``. From the two logs:

- **sample period and jitter** of ``WHEEL_SPEED``: gaps between consecutive frames as the plant
  sent them and as the ECU received them; jitter is |gap − T| (T the nominal period), p50/p99;
  a *late* sample is a gap at the ECU above 1.5 T;
- **send lateness and skipped slots** of ``WHEEL_SPEED`` on the plant's grid t0 + kT (t0 its
  usual send phase): a late tick sends one frame in place of all the slots due meanwhile,
  so a slot without a send of its own is *skipped* by the sender (a longer gap, not a lost
  frame);
- **one-way delays**: a frame's receive stamp minus the same frame's send stamp (frames matched
  by their bytes, which carry the alive counter and CRC, latest send not after the receive);
  a frame sent and never received is *lost*;
- **ECU latency** (``WHEEL_SPEED`` in → ``BRAKE_PRESSURE_CMD`` out, both in the ECU's log): for
  each received ``WHEEL_SPEED`` the first command sent before the next one;
- **loop latency** (plant sends ``WHEEL_SPEED`` → plant receives the answering command); a
  *late* command arrived more than one period T after the sample it answers.

Only frames inside a stop count (a stop spans the plant's ``PLANT_STATE`` frames, which it
publishes during stops only). The control metrics of each stop come from ``PLANT_STATE``
(TrueSlip, BrakeTorque, Distance, TrueVehicleSpeed; every 10 ms) and the commands the plant
received, through :func:`tools.metrics.run_metrics`; the exact stopping distance and time come
from the plant's ``--results`` JSON.

Each case is then simulated in this process (:mod:`vbus.sim`) with a timing profile built from
what was measured (:func:`measured_profile`), and the simulated run's metrics are computed twice:
from the plant's 1 ms trace (as every study run) and from its log's ``PLANT_STATE`` frames, the
same extraction as the real stops, so that real and simulated rows compare like with like.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dbc.codec import Codec
from ecu.node import EcuConfig, EcuNode
from ecu.reference import ReferenceModel
from plant.actuator import ActuatorParams
from plant.driver import PanicStop
from plant.limits import (
    actuator_limited_stopping_distance_m,
    min_stopping_distance_m,
    torque_impulse_residual,
)
from plant.node import PlantConfig, PlantNode, TraceSample
from plant.params import VehicleParams
from plant.road import constant
from plant.tyre import PaperFriction
from plant.vehicle import STOP_SPEED_M_S, QuarterCar, State
from tools import metrics, report_realtime
from tools.matrix import DEFAULT_KAPPA, DEFAULT_LAMBDA0, ROADS
from tools.realtime_timing import (
    RealtimeError,
    Record,
    StopEnd,
    _within,
    decode,
    percentiles,
    read_records,
    select,
    stop_windows,
    timing_of_window,
    trace_from_log,
)
from tools.scenario import states_from_trace
from tools.study import make_output_dir
from vbus.busconfig import open_bus
from vbus.cli_common import IN_PROCESS_INTERFACES
from vbus.log import read_log, write_log
from vbus.presets import profile_from_dict
from vbus.secoc_store import read_key
from vbus.sim import Simulation
from vbus.timing import TimingProfile

LOG = logging.getLogger(__name__)

_S = 1_000_000_000
TIMEOUT_FACTOR = 10
"""Receive timeout (ECU) and command timeout (plant) in periods, in the real and the simulated
runs alike: at the defaults (``EcuConfig.timeout_factor``, ``PlantConfig.command_timeout_factor``
periods) every host stall longer than that is a FAULT with the driver's pressure passed through
(README; the report states the numbers, `report_realtime.default_timeout_note`), which measures
the host rather than the control law."""
DRIVER_PRESSURE_BAR = 150.0
PLANT_STEP_S = 1e-3
MAX_STOP_S = 60.0
WAIT_ECU_S = 10.0
PAUSE_S = 1.0
DEFAULT_STOPS = 2
ACTUATOR_TAU = {"fast": ActuatorParams.fast().time_constant_s,
                "table2": ActuatorParams.table2().time_constant_s}  # fmt: skip
TWIN_QUANTILE_STEPS = 1000
"""Steps N of the twin's empirical release-jitter tables (N + 1 quantiles at 0, 1/N, ..., 1).

Not coarser than one frame: a case pools some 500 (dry) to 1 300 (icy) frames per message, and
what the control loop feels is a handful of host-stall frames in the last percent. The sampler
is linear between quantiles, so a step spreads its mass evenly between its two ends; with 50
steps the last 2 % ran from p98 (~5 ms) to the worst single value (up to 40-80 ms, and for the
sum of two parts the sum of both maxima), which on one measured run put 0.8-1.8 % of the twin's
frames above 10 ms where 0.0-0.45 % of the measured ones were, and up to quadrupled J's mean.
With one step per frame or less the table follows the measured law (linear between order
statistics): on that run N = 1000 gave J's mean within 15 % and P(J > 5 ms), P(J > 10 ms)
within 0.1 points of the measurement's. A step finer than the sample repeats values and costs
only table length (results.json holds the tables)."""
DEFAULT_SPEED_KMH = {"dry": 80.0, "icy": 40.0}
"""Icy stops start lower than the study's 80 km/h so a stop lasts seconds, not a quarter minute."""


@dataclass(frozen=True, slots=True)
class Case:
    """One key case: a controller on a road behind an actuator, from a start speed."""

    controller: str
    road: str
    actuator: str
    speed_kmh: float

    @property
    def tau_s(self) -> float:
        """Actuator time constant [s]."""
        return ACTUATOR_TAU[self.actuator]

    @property
    def mu0(self) -> float:
        """Peak friction of the road (also the ECU's nominal μ0)."""
        return ROADS[self.road][0]

    @property
    def key(self) -> str:
        """A file-name-safe name."""
        return f"{self.controller}_{self.road}_tau{self.tau_s:g}_{self.speed_kmh:g}kmh"


DEFAULT_CASES = tuple(
    Case(c, r, "fast", DEFAULT_SPEED_KMH[r]) for r in ("dry", "icy") for c in ("fbl", "fblpid")
)


def parse_cases(text: str | None) -> list[Case]:
    """Cases from ``controller:road[:actuator[:speed_kmh]]``, comma-separated.

    ``actuator`` is ``fast`` (τ = 0.03 s, default) or ``table2`` (τ = 0.3 s); the speed
    defaults to 80 km/h on dry and 40 km/h on icy. ``None`` gives :data:`DEFAULT_CASES`.

    Raises
    ------
    RealtimeError
        An unknown controller, road or actuator, or a bad speed.
    """
    if text is None:
        return list(DEFAULT_CASES)
    cases = []
    for item in (part.strip() for part in text.split(",")):
        bits = item.split(":")
        if not 2 <= len(bits) <= 4:
            raise RealtimeError(f"--cases: {item!r} is not controller:road[:actuator[:kmh]]")
        controller, road = bits[0], bits[1]
        actuator = bits[2] if len(bits) > 2 else "fast"
        if controller not in ("fbl", "fblpid"):
            raise RealtimeError(f"--cases: controller {controller!r} is not fbl or fblpid")
        if road not in ("dry", "icy"):
            raise RealtimeError(f"--cases: road {road!r} is not dry or icy")
        if actuator not in ACTUATOR_TAU:
            raise RealtimeError(f"--cases: actuator {actuator!r} is not fast or table2")
        try:
            speed = float(bits[3]) if len(bits) > 3 else DEFAULT_SPEED_KMH[road]
        except ValueError:
            raise RealtimeError(f"--cases: speed {bits[3]!r} is not a number") from None
        if not (math.isfinite(speed) and STOP_SPEED_M_S * 3.6 < speed <= 120.0):
            raise RealtimeError(f"--cases: speed {speed:g} km/h is not in (4, 120]")
        cases.append(Case(controller, road, actuator, speed))
    return cases


def make_car(case: Case) -> QuarterCar:
    """Quarter car of Table 2 with the case's actuator and road (λ0 = 0.2)."""
    road = constant(PaperFriction(mu0=case.mu0, lambda0=DEFAULT_LAMBDA0))
    return QuarterCar(VehicleParams(), ActuatorParams(time_constant_s=case.tau_s), road)


def metrics_row(
    case: Case, trace: metrics.Trace, states: Sequence[State], car: QuarterCar
) -> dict[str, Any]:
    """The study's result fields of one stop (tools.metrics; limits from the case's speed)."""
    ref = ReferenceModel()
    lambda_d = np.array([ref.closed_form(t) for t in trace.t_s])
    row: dict[str, Any] = dict(metrics.run_metrics(trace, lambda_d))
    v0 = case.speed_kmh / 3.6
    row["impulse_residual"] = torque_impulse_residual(car, list(states))
    row["limit_distance_m"] = min_stopping_distance_m(case.mu0, car.vehicle, v0, STOP_SPEED_M_S)
    row["actuator_limit_distance_m"] = actuator_limited_stopping_distance_m(
        case.mu0, car.vehicle, car.actuator, v0, STOP_SPEED_M_S
    )
    row["limit_ratio"] = row["stopping_distance_m"] / row["limit_distance_m"]
    return row


def _base_row(case: Case, group: str, timing: dict[str, Any]) -> dict[str, Any]:
    return {
        "key": f"{case.key}_{timing['name']}",
        "case": case.key,
        "group": group,
        "controller": case.controller,
        "variant": f"default-{case.controller}",
        "options": {},
        "road": case.road,
        "mu0": case.mu0,
        "lambda0": DEFAULT_LAMBDA0,
        "kappa": DEFAULT_KAPPA,
        "tau_s": case.tau_s,
        "speed_kmh": case.speed_kmh,
        "timing": timing,
    }


# ----------------------------------------------------------------------------- the real run
@dataclass
class RealRun:
    """Files and exit codes of one case on the real bus."""

    case: Case
    plant_log: Path
    ecu_log: Path
    results: dict[str, Any]
    plant_rc: int
    ecu_rc: int | None
    wall_s: float


def bus_flags(args: argparse.Namespace) -> list[str]:
    """The shared bus flags (``-i -c -b --bus-config``) given, for the ECU and plant processes."""
    flags: list[str] = []
    for flag, value in (
        ("-i", args.interface),
        ("-c", args.channel),
        ("-b", args.bitrate),
        ("--bus-config", args.bus_config),
    ):
        if value is not None:
            flags += [flag, str(value)]
    return flags


def _stop_process(proc: subprocess.Popen[bytes], timeout_s: float = 10.0) -> int | None:
    """SIGTERM (the CLIs flush their logs on it), then kill if it does not end."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=timeout_s)
        return None


def run_real_case(
    case: Case,
    bus: Sequence[str],
    stops: int,
    logs: Path,
    python: str = sys.executable,
    secoc: Sequence[str] = (),
) -> RealRun:
    """Run one case: ``python -m ecu`` in the background, ``python -m plant`` to the end.

    stdout/stderr of both land in ``logs`` next to their CAN logs. ``secoc``: flags both
    processes get (``--secoc-key FILE``: one key file, its freshness state shared).

    Raises
    ------
    RealtimeError
        The plant wrote no results (its stderr's last line says why).
    """
    stem = logs / case.key
    paths = {k: Path(f"{stem}_{k}") for k in ("plant.log", "ecu.log", "plant.json",
                                               "plant.txt", "ecu.txt")}  # fmt: skip
    for p in paths.values():
        p.unlink(missing_ok=True)
    ecu_cmd = [
        python, "-m", "ecu", *bus, "--controller", case.controller,
        "--mu0", f"{case.mu0:g}", "--lambda0", f"{DEFAULT_LAMBDA0:g}", "--kappa",
        f"{DEFAULT_KAPPA:g}", "--timeout-factor", str(TIMEOUT_FACTOR),
        "--log", str(paths["ecu.log"]), *secoc,
        "--duration-s", f"{WAIT_ECU_S + stops * (MAX_STOP_S + PAUSE_S) + 30.0:g}",
    ]  # fmt: skip
    plant_cmd = [
        python, "-m", "plant", *bus, "--road", case.road, "--speed-kmh", f"{case.speed_kmh:g}",
        "--actuator", case.actuator, "--stops", str(stops), "--pause-s", f"{PAUSE_S:g}",
        "--driver-pressure-bar", f"{DRIVER_PRESSURE_BAR:g}", "--max-stop-s", f"{MAX_STOP_S:g}",
        "--wait-ecu-s", f"{WAIT_ECU_S:g}", "--command-timeout-factor", str(TIMEOUT_FACTOR),
        "--log", str(paths["plant.log"]), "--results", str(paths["plant.json"]), *secoc,
    ]  # fmt: skip
    started = time.monotonic()
    with paths["ecu.txt"].open("wb") as ecu_out, paths["plant.txt"].open("wb") as plant_out:
        ecu = subprocess.Popen(ecu_cmd, stdout=ecu_out, stderr=subprocess.STDOUT,
                               stdin=subprocess.DEVNULL)  # fmt: skip
        try:
            plant = subprocess.run(
                plant_cmd, stdout=plant_out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                timeout=WAIT_ECU_S + stops * (MAX_STOP_S + PAUSE_S) + 60.0, check=False,
            )  # fmt: skip
        finally:
            ecu_rc = _stop_process(ecu)
    wall = time.monotonic() - started
    if not paths["plant.json"].is_file() or not paths["ecu.log"].is_file():
        text = paths["plant.txt"].read_text(errors="replace").strip().splitlines()
        why = text[-1] if text else "no output"
        raise RealtimeError(f"{case.key}: the plant process wrote no results ({why})")
    return RealRun(case, paths["plant.log"], paths["ecu.log"],
                   json.loads(paths["plant.json"].read_text(encoding="utf-8")),
                   plant.returncode, ecu_rc, wall)  # fmt: skip


def _status_faults(plant: Sequence[Record], codec: Codec, t0: int, t1: int) -> int:
    return sum(
        1
        for r in _within(select(plant, "ECU_STATUS", is_rx=True), t0, t1)
        if decode(codec, r).get("EcuState") == "FAULT"
    )


def _ns(x: float | None) -> int:
    """Seconds (None: 0) as whole ns, negative (clock mapping) as 0."""
    return max(0, round((x or 0.0) * 1e9))


def _median_ns(values: Sequence[int]) -> int:
    """The p50 of a sample as the profile uses it (:func:`_ns` of its ``percentiles``)."""
    return _ns(percentiles(values)["p50_s"])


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


def pool_timing(windows: Sequence[Mapping[str, Any]], period_ns: int) -> dict[str, Any]:
    """A case's timing pooled over its stops (:func:`timing_of_window` results, ``_raw``
    included): counts summed, percentiles over every stop's values, the median sent period,
    and the twin's release-jitter quantile tables (:func:`excess_quantiles_ns`):
    ``WHEEL_SPEED`` of send lateness and one-way delay, ``BRAKE_PRESSURE_CMD`` of ECU latency
    and its one-way delay."""
    raw: dict[str, list[int]] = {k: [] for k in ("ws_lateness", "ws_delay", "ecu_latency",
                                                 "cmd_delay", "loop")}  # fmt: skip
    for timing in windows:
        for k, values in timing["_raw"].items():
            raw[k] += values
    return {
        "period_ns": period_ns,
        "ws_sent_period_s": float(np.median([t["ws_sent"]["period_s"] for t in windows])),
        "ws_sent_gaps": sum(t["ws_sent"]["gaps"] for t in windows),
        "ws_sent_n": sum(t["ws_sent_n"] for t in windows),
        "ws_lost": sum(t["ws_lost"] for t in windows),
        "ws_skipped": sum(t["ws_skipped"] for t in windows),
        "cmd_sent_n": sum(t["cmd_sent_n"] for t in windows),
        "cmd_lost": sum(t["cmd_lost"] for t in windows),
        **{k: percentiles(v) for k, v in raw.items()},
        "twin_jitter_quantiles_ns": {
            "WHEEL_SPEED": excess_quantiles_ns(raw["ws_lateness"], raw["ws_delay"]),
            "BRAKE_PRESSURE_CMD": excess_quantiles_ns(raw["ecu_latency"], raw["cmd_delay"]),
        },
    }


def real_rows(
    run: RealRun, interface: str, codec: Codec
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The results.json rows of a case's stops, and the case's pooled timing."""
    plant = read_records(run.plant_log, codec)
    ecu = read_records(run.ecu_log, codec)
    period_ns = int(codec.period_ns("WHEEL_SPEED") or 10_000_000)
    car = make_car(run.case)
    windows = stop_windows(plant, codec)
    stop_results = run.results.get("stops", [])
    commands = select(plant, "BRAKE_PRESSURE_CMD", is_rx=True)
    if not commands:
        raise RealtimeError(
            f"{run.case.key}: the plant received no BRAKE_PRESSURE_CMD from the ECU process "
            f"(see {run.ecu_log.with_suffix('.txt')})"
        )
    rows: list[dict[str, Any]] = []
    pooled_ws: list[dict[str, Any]] = []
    for index, (window, result) in enumerate(zip(windows, stop_results, strict=False), start=1):
        t0, t1 = window[0].t_ns, window[-1].t_ns
        timing = timing_of_window(plant, ecu, t0, t1, period_ns)
        pooled_ws.append(timing)
        end = StopEnd(result.get("stopping_distance_m"), result.get("stop_time_s"))
        trace, states = trace_from_log(window, commands, end, car, codec)
        ws_lost, ws_n = timing["ws_lost"], timing["ws_sent_n"]
        spec = {
            "name": f"realtime-{interface}",
            "period_s": timing["ws_sent"]["period_s"],
            "latency_s": timing["ws_delay"]["p50_s"],
            "jitter_s": timing["ws_received"]["jitter"]["p99_s"],
            "drop_rate": ws_lost / ws_n if ws_n else 0.0,
            "bus_load": 0.0, "bus": True, "quantize": True, "quantized": True,
            "interface": interface,
        }  # fmt: skip
        row = _base_row(run.case, "realtime", spec)
        row["key"] += f"_stop{index}"
        row["stop"] = index
        row["trace_source"] = "PLANT_STATE"
        row["stopped"] = bool(result.get("completed"))
        row.update(metrics_row(run.case, trace, states, car))
        row["measured_timing"] = timing
        row["ecu_fault_status_frames"] = _status_faults(plant, codec, t0, t1)
        row["driver_fallback_s"] = float(result.get("driver_fallback_s", 0.0))
        rejected = sum(result.get("rejected_commands", {}).values())
        row["frames"] = {
            "sent": timing["ws_sent_n"] + timing["cmd_sent_n"],
            "received": timing["ws_sent_n"] - ws_lost + timing["cmd_sent_n"] - timing["cmd_lost"],
            "dropped": ws_lost + timing["cmd_lost"],
            "rejected": rejected,
            "rejected_plant": rejected,
        }
        rows.append(row)
    if not rows:
        raise RealtimeError(f"{run.case.key}: no stop found in {run.plant_log}")
    pooled = pool_timing(pooled_ws, period_ns)
    for timing in pooled_ws:
        del timing["_raw"]
    return rows, pooled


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
    jitter of width p99 − p50 (what this twin used before) delays every frame by half that on
    average, far more than the real bus did; the table keeps the measured shape.

    Slots the plant skipped (``ws_skipped``: a late tick after a host stall sends one frame in
    place of all the slots due meanwhile, :func:`tools.realtime_timing.send_lateness`) are not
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


def skipped_share(pooled: Mapping[str, Any]) -> dict[str, Any]:
    """The sender's skipped ``WHEEL_SPEED`` slots of a case, which the twin does not reproduce
    (:func:`measured_profile`): ``skipped``, ``slots`` (sent + skipped) and their ratio."""
    skipped = int(pooled["ws_skipped"])
    slots = int(pooled["ws_sent_n"]) + skipped
    return {"skipped": skipped, "slots": slots, "fraction": skipped / slots if slots else 0.0}


def simulate_case(
    case: Case, profile: TimingProfile, log_path: Path, codec: Codec
) -> tuple[metrics.Trace, list[State], StopEnd, dict[str, Any]]:
    """One stop of ``case`` on the simulated bus under ``profile``; the log goes to
    ``log_path``. Returns the plant's 1 ms trace, its states, the stop's end and frame counts."""
    car = make_car(case)
    samples: list[TraceSample] = []
    period_ns = profile.message("WHEEL_SPEED").period_ns
    plant = PlantNode(
        PlantConfig(
            vehicle=car.vehicle, actuator=car.actuator, road=car.road,
            initial_speed_m_s=case.speed_kmh / 3.6,
            driver=PanicStop(pressure_bar=DRIVER_PRESSURE_BAR, ramp_s=0.0),
            wheel_speed_period_ns=period_ns, max_step_s=PLANT_STEP_S,
            max_duration_ns=round(MAX_STOP_S * _S), command_timeout_factor=TIMEOUT_FACTOR,
        ),
        codec=codec, trace=samples.append,
    )  # fmt: skip
    ecu = EcuNode(
        EcuConfig(
            controller=case.controller,
            controller_options={"mu0": case.mu0, "lambda0": DEFAULT_LAMBDA0,
                                "kappa_per_s": DEFAULT_KAPPA},
            trigger="event", timeout_factor=TIMEOUT_FACTOR,
        ),
        codec=codec,
    )  # fmt: skip
    sim = Simulation(profile, message_name=codec.message_name)
    sim.add_node("plant", plant)
    sim.add_node("ecu", ecu, processing_ns=profile.ecu.processing_ns)
    result = sim.run(until_ns=round(MAX_STOP_S * _S) + 1, stop=lambda: plant.finished)
    write_log(result, log_path)
    states, cmd_t, cmd_nm = states_from_trace(car, plant, samples)
    end = StopEnd(plant.stopping_distance_m, plant.stop_time_s)
    arr = np.array([(s.t_s, s.v_m_s, s.omega_rad_s, s.torque_nm, s.distance_m) for s in states])
    trace = metrics.Trace(
        t_s=arr[:, 0], v_m_s=arr[:, 1], omega_rad_s=arr[:, 2], torque_nm=arr[:, 3],
        distance_m=arr[:, 4], slip=np.array([car.slip(s) for s in states]),
        command_t_s=np.asarray(cmd_t[: len(states)]), command_nm=np.asarray(cmd_nm[: len(states)]),
    )  # fmt: skip
    counters = result.counters
    frames = {
        "sent": sum(c.sent for c in counters.values()),
        "received": sum(c.delivered for c in counters.values()),
        "dropped": sum(c.dropped for c in counters.values()),
        "rejected": ecu.rejected_total + sum(plant.rejected.values()),
    }
    return trace, states, end, frames


def sim_row(
    case: Case, pooled: Mapping[str, Any], interface: str, seed: int, logs: Path, codec: Codec
) -> dict[str, Any]:
    """The simulated twin of a case (:func:`measured_profile`) as a results.json row, with the
    same metrics from its log's ``PLANT_STATE`` under ``plant_state_metrics``."""
    name = f"sim-measured-{interface}"
    data = measured_profile(pooled, name, seed)
    profile = profile_from_dict(data, name=name)
    log_path = logs / f"{case.key}_sim.log"
    trace, states, end, frames = simulate_case(case, profile, log_path, codec)
    car = make_car(case)
    ws = data["messages"]["WHEEL_SPEED"]
    timing = {
        "name": name,
        "period_s": ws["period_ns"] / 1e9,
        "latency_s": ws["latency_ns"] / 1e9,
        "jitter_s": profile.message("WHEEL_SPEED").jitter.bound_ns / 1e9,  # J's largest value
        "jitter_kind": profile.message("WHEEL_SPEED").jitter.kind,
        "drop_rate": ws["drop"],
        "bus_load": 0.0, "bus": True, "quantize": True, "quantized": True,
        "profile": data,
        "not_reproduced": {"ws_skipped_slots": skipped_share(pooled)},
    }  # fmt: skip
    row = _base_row(case, "realtime-sim", timing)
    row["trace_source"] = "plant"
    row["stopped"] = end.distance_m is not None
    row.update(metrics_row(case, trace, states, car))
    row["frames"] = frames
    logged = [Record(t, codec.message_name(f.arbitration_id) or "", True, f.data)
              for t, f in read_log(log_path)]  # fmt: skip
    windows = stop_windows(logged, codec)
    if windows:
        ps_trace, ps_states = trace_from_log(
            windows[0], select(logged, "BRAKE_PRESSURE_CMD"), end, car, codec
        )
        row["plant_state_metrics"] = metrics_row(case, ps_trace, ps_states, car)
    return row


# ----------------------------------------------------------------------------- output
def merge_results(path: Path, rows: list[dict[str, Any]], meta: dict[str, Any]) -> dict[str, Any]:
    """results.json with earlier realtime rows replaced by ``rows`` (a new file if none)."""
    doc: dict[str, Any] = {}
    if path.is_file():
        doc = json.loads(path.read_text(encoding="utf-8"))
    kept = [r for r in doc.get("runs", []) if r.get("group") not in ("realtime", "realtime-sim")]
    doc["runs"] = kept + rows
    doc["realtime"] = meta
    doc.setdefault("seed", meta["seed"])
    return doc


def splice_section(text: str, section: str, heading: str = report_realtime.HEADING) -> str:
    """``text`` with its ``heading`` section (to the next ``## `` heading) replaced by
    ``section``, or ``section`` appended."""
    lines = text.splitlines()
    if heading in lines:
        start = lines.index(heading)
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")),
                   len(lines))  # fmt: skip
        lines[start:end] = [*section.rstrip("\n").splitlines(), ""]
        return "\n".join(lines).rstrip("\n") + "\n"
    return (text.rstrip("\n") + "\n\n" if text.strip() else "") + section.rstrip("\n") + "\n"


def run(args: argparse.Namespace) -> int:
    """``brake-study --realtime``: run the cases, write results.json rows and the report section.

    Raises
    ------
    RealtimeError, vbus.errors.VbusError
        A bad configuration, a bus that cannot be opened (``BusConfigError``), an ``--out``
        that cannot be made, a run without data.
    """
    cases = parse_cases(args.cases)
    stops = DEFAULT_STOPS if args.stops is None else args.stops
    if stops < 1:
        raise RealtimeError("--stops must be at least 1")
    if args.interface in IN_PROCESS_INTERFACES:
        raise RealtimeError(
            f"interface {args.interface!r} does not cross processes; use udp_multicast, "
            "socketcan or an adapter"
        )
    # Open the bus once here: a bad interface or channel is one line before any process starts.
    # python-can logs its own ERROR line before raising; the user gets ours alone.
    can_log = logging.getLogger("can")
    level = can_log.level
    can_log.setLevel(logging.CRITICAL)
    try:
        open_bus(args.interface, args.channel, args.bitrate, config_file=args.bus_config).shutdown()
    finally:
        can_log.setLevel(level)
    interface = args.interface or "configured"
    seed = 1 if args.seed is None else int(args.seed)
    out = make_output_dir(args.out, "logs/realtime")
    logs = out / "logs" / "realtime"
    codec = Codec()
    bus = bus_flags(args)
    secoc: list[str] = []
    if getattr(args, "secoc_key", None) is not None:
        read_key(args.secoc_key)  # a bad key file is one line before any process starts
        secoc = ["--secoc-key", os.path.abspath(args.secoc_key)]
    started = time.monotonic()
    print(f"brake-study --realtime: {len(cases)} case(s) x {stops} stop(s) on {interface} "
          f"{args.channel or ''} -> {out}", file=sys.stderr)  # fmt: skip
    real: list[tuple[RealRun, list[dict[str, Any]], dict[str, Any]]] = []
    for i, case in enumerate(cases, start=1):
        print(f"  [{i}/{len(cases)}] {case.key} on the bus ...", file=sys.stderr, flush=True)
        rr = run_real_case(case, bus, stops, logs, secoc=secoc)
        rows, pooled = real_rows(rr, interface, codec)
        real.append((rr, rows, pooled))
    # Simulations only after every real run: they would compete for the cores.
    all_rows: list[dict[str, Any]] = []
    for rr, rows, pooled in real:
        all_rows.append(sim_row(rr.case, pooled, interface, seed, logs, codec))
        all_rows += rows
    wall = time.monotonic() - started
    meta = {
        "interface": interface,
        "channel": args.channel,
        "stops_per_case": stops,
        "timeout_factor": TIMEOUT_FACTOR,
        "seed": seed,
        "wall_time_s": wall,
        "cases": [
            {"key": rr.case.key, "plant_exit": rr.plant_rc, "ecu_exit": rr.ecu_rc,
             "wall_s": rr.wall_s, "pooled_timing": pooled,
             "plant_log": str(rr.plant_log.relative_to(out)),
             "ecu_log": str(rr.ecu_log.relative_to(out))}
            for rr, _, pooled in real
        ],
    }  # fmt: skip
    results = out / "results.json"
    doc = merge_results(results, all_rows, meta)
    results.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    report = out / "report.md"
    old = report.read_text(encoding="utf-8") if report.is_file() else ""
    if not old:
        old = "# Chattering study: real bus\n"
    report.write_text(splice_section(old, report_realtime.section(doc)), encoding="utf-8")
    for line in report_realtime.headline(doc):
        print(line, file=sys.stderr)
    print(f"brake-study --realtime: {len(cases)} case(s) in {wall:.1f} s; wrote {report}",
          file=sys.stderr)  # fmt: skip
    return 0
