"""The "Real bus" section of report.md: measured timing, simulated twin, real vs simulated.

Rendered from the rows that :mod:`tools.study.realtime` adds to results.json (groups
``realtime`` and ``realtime-sim``, read as :class:`tools.study.records.RealtimeRun` and
:class:`tools.study.records.RealtimeSimRun`) and its ``realtime`` object; every figure and
every comparison in it is computed from those numbers.
"""

from __future__ import annotations

import statistics
from collections.abc import Mapping, Sequence
from typing import Any

from dbc.codec import Codec
from ecu.config import EcuConfig
from tools.common.records import ABSENT, Absent
from tools.study.records import (
    Quantiles,
    RealCar,
    RealtimeHead,
    RealtimeMeta,
    RealtimeRun,
    RealtimeSimRun,
    StopMetrics,
    TwinTiming,
)
from vbus.timing import Jitter

HEADING = "## Real bus"

Row = RealtimeRun | RealtimeSimRun


def _ms(x: float | None, digits: int = 3) -> str:
    return "–" if x is None else f"{x * 1e3:.{digits}f}"


def _pp(p: Quantiles) -> str:
    """``p50 / p99`` in ms of a percentiles object."""
    return f"{_ms(p.p50_s)} / {_ms(p.p99_s)}"


def _g(x: float) -> str:
    return f"{x:.3g}"


def car_text(car: RealCar) -> str:
    """The real-car options of a case in words."""
    return (f"wheel sensor {car.wheel_sensor}, vehicle speed {car.vehicle_speed}, "
            f"hydraulics {car.hydraulics}")  # fmt: skip


def _case(row: Row) -> str:
    return case_label(row.head)


def case_label(h: RealtimeHead) -> str:
    """A case in words: controller, road, the lag's τ (not behind the valves), start speed and
    the real car's options when it is not the ideal one."""
    # Behind the valves the first-order lag, and so its τ, takes no part in the run.
    valves = h.real_car is not ABSENT and h.real_car.hydraulics == "valves"
    actuator = "" if valves else f" τ={h.tau_s:g} s"
    label = f"{h.controller.upper()} {h.road}{actuator} {h.speed_kmh:g} km/h"
    return label if h.real_car is ABSENT else f"{label} ({car_text(h.real_car)})"


TIMING_HEAD = [
    "| case | stop | WHEEL_SPEED sent: period ms | sent jitter p50 / p99 ms | send lateness "
    "p50 / p99 ms | skipped slots (sender) | at ECU: jitter "
    "p50 / p99 ms | late samples | WS delay p50 / p99 ms | ECU latency p50 / p99 ms | CMD delay "
    "p50 / p99 ms | loop p50 / p99 ms | late commands | lost WS (bus) | lost CMD (bus) | "
    "FAULT status | driver fallback s |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
]

METRIC_HEAD = [
    "| case | run | trace | distance m | ÷ limit | time s | ISE %²·s | mean Nm | peak Nm | "
    "steady: torque RMS>10Hz Nm | torque TV Nm/s | reversals/s | cmd TV Nm/s | lock | dropped |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
]


def _timing_line(row: RealtimeRun) -> str:
    t = row.measured_timing
    sent, rx = t.ws_sent, t.ws_received
    return "| " + " | ".join([
        _case(row), str(row.stop), _ms(sent.period_s), _pp(sent.jitter),
        _pp(t.ws_lateness), str(t.ws_skipped), _pp(rx.jitter),
        f"{rx.late}/{rx.gaps}", _pp(t.ws_delay),
        _pp(t.ecu_latency), _pp(t.cmd_delay), _pp(t.loop_latency),
        f"{t.late_commands}/{t.loop_latency.n}", f"{t.ws_lost}/{t.ws_sent_n}",
        f"{t.cmd_lost}/{t.cmd_sent_n}", str(row.ecu_fault_status_frames),
        f"{row.driver_fallback_s:.3f}",
    ]) + " |"  # fmt: skip


def _metric_line(case: str, run: str, source: str, stop: StopMetrics, dropped: object) -> str:
    m = stop.metrics
    ct, cc = m.chattering_steady.torque, m.chattering_steady.command
    return "| " + " | ".join([
        case, run, source, f"{m.stopping_distance_m:.2f}", f"{stop.limit_ratio:.3f}",
        f"{m.stopping_time_s:.3f}", _g(m.ise_pct2_s), f"{m.mean_torque_nm:.0f}",
        f"{m.peak_torque_nm:.0f}", _g(ct.rms_hf_hann_nm), _g(ct.tv_per_s),
        _g(ct.reversals_per_s), _g(cc.tv_per_s), f"{m.lock_fraction:.3f}", str(dropped),
    ]) + " |"  # fmt: skip


def jitter_text(jitter: Mapping[str, Any] | None) -> str:
    """A profile's release jitter J in words (the profile dict's ``jitter``; None: none)."""
    if not jitter or jitter.get("kind") == "none":
        return "no jitter"
    if jitter.get("kind") == "empirical":
        q = jitter["quantiles_ns"]
        # The law the simulated bus samples (Jitter.quantile_ns, as vbus.impair draws it).
        law = Jitter("empirical", quantiles_ns=tuple(q))
        p50, p90, p99 = (law.quantile_ns(p) / 1e6 for p in (0.5, 0.9, 0.99))
        return (f"empirical J (p50 {p50:.3f}, p90 {p90:.3f}, p99 {p99:.3f}, "
                f"max {q[-1] / 1e6:.3f} ms; {len(q) - 1} steps)")  # fmt: skip
    bound = jitter.get("bound_ns", 0) / 1e6
    if jitter.get("kind") == "normal":
        return f"normal J (σ {jitter.get('sigma_ns', 0) / 1e6:.3f} ms) in [0, {bound:.3f} ms]"
    return f"U[0, {bound:.3f} ms]"


def _profile_line(case: str, timing: TwinTiming) -> str:
    """One line on the twin's timing ``timing`` of the case labelled ``case``."""
    prof = timing.profile
    ws, cmd = prof["messages"]["WHEEL_SPEED"], prof["messages"]["BRAKE_PRESSURE_CMD"]

    def delay(m: Mapping[str, Any]) -> str:
        return (f"{m['latency_ns'] / 1e6:.3f} ms + {jitter_text(m.get('jitter'))}, "
                f"bus loss {m['drop']:.2%}")  # fmt: skip

    skip = timing.not_reproduced.ws_skipped_slots
    left_out = (f"; not reproduced: the {skip.skipped} of {skip.slots} WHEEL_SPEED "
                f"slots ({skip.fraction:.2%}) the real plant skipped")  # fmt: skip
    return (
        f"- {case}: WHEEL_SPEED every {ws['period_ns'] / 1e6:.3f} ms, delay {delay(ws)}; "
        f"ECU processing {prof['ecu']['processing_ns'] / 1e6:.3f} ms; BRAKE_PRESSURE_CMD delay "
        f"{delay(cmd)}{left_out}."
    )


def _groups(rows: Sequence[Row]) -> list[tuple[RealtimeSimRun, list[RealtimeRun]]]:
    sims = [r for r in rows if isinstance(r, RealtimeSimRun)]
    out = []
    for sim in sims:
        real = [r for r in rows if isinstance(r, RealtimeRun) and r.head.case == sim.head.case]
        out.append((sim, real))
    return out


def _steady(stop: StopMetrics) -> tuple[float, float]:
    """Steady-window torque TV [Nm/s] and reversals [1/s] of a stop."""
    c = stop.metrics.chattering_steady.torque
    return c.tv_per_s, c.reversals_per_s


def comparison(sim: RealtimeSimRun, real: Sequence[RealtimeRun]) -> str:
    """One sentence per case: the medians of the real stops that reached 4 km/h against the
    simulated twin. A stop cut short (``--max-stop-s``, a signal, a lost bus) has no stopping
    distance, only where it was cut, so it is counted, never in a median; with none complete,
    or a twin that did not stop, nothing is compared."""
    if not real:
        return f"- {_case(sim)}: no real stop recorded."
    done = [r for r in real if r.stopped]
    reached = f"{len(done)} of {len(real)} real stops reached 4 km/h"
    if not done or not sim.stopped:
        why = "the simulated twin did not" if done else "none did"
        return f"- {_case(sim)}: {reached}; no distance or chattering compared ({why})."
    d_real = statistics.median(r.metrics.metrics.stopping_distance_m for r in done)
    d_sim = sim.metrics.metrics.stopping_distance_m
    ps = sim.metrics if isinstance(sim.plant_state_metrics, Absent) else sim.plant_state_metrics
    tv_real = statistics.median(_steady(r.metrics)[0] for r in done)
    rev_real = statistics.median(_steady(r.metrics)[1] for r in done)
    tv_sim, rev_sim = _steady(ps)
    return (
        f"- {_case(sim)}: {reached}; their median distance "
        f"{d_real:.2f} m vs simulated {d_sim:.2f} m ({100 * (d_real - d_sim) / d_sim:+.1f} %); "
        f"steady torque TV (both from PLANT_STATE) median real {tv_real:.3g} vs simulated "
        f"{tv_sim:.3g} Nm/s, reversals {rev_real:.3g} vs {rev_sim:.3g} /s."
    )


def default_timeout_note() -> str:
    """Why the runs widen the timeouts, with the default's numbers from EcuConfig and the DBC."""
    factor = EcuConfig().timeout_factor
    period_ns = Codec().period_ns("WHEEL_SPEED")
    assert period_ns is not None
    return (
        f"at the default {factor} a host stall over {factor * period_ns / 1e6:g} ms "
        "without WHEEL_SPEED is a FAULT"
    )


def _stopped_lines(meta: RealtimeMeta | None) -> list[str]:
    """A paragraph on a run a stop signal ended before its last case (none otherwise)."""
    if meta is None or isinstance(meta.stopped_by, Absent):
        return []
    not_run = [] if isinstance(meta.cases_not_run, Absent) else meta.cases_not_run
    how = f"an error ({meta.error})" if not isinstance(meta.error, Absent) else meta.stopped_by
    return [
        f"**Stopped by {how}** before its last case: the cases below are those that "
        f"finished; not run (the first one interrupted, no row of it): {', '.join(not_run)}.",
        "",
    ]


def foreign_lines(foreign: Mapping[str, Mapping[str, int]]) -> list[str]:
    """A line per case whose logs hold another sender's frames on its nodes' own messages
    (``foreign``: case key -> message name -> count; none for a case without)."""
    return [
        f"{key}: {sum(counts.values())} frame(s) on the plant's or the ECU's own messages came "
        f"from another sender on the bus ("
        + ", ".join(f"{n} {name}" for name, n in counts.items())
        + "); not used in its trace or timing"
        for key, counts in foreign.items()
        if counts
    ]


def _foreign_paragraph(meta: RealtimeMeta | None) -> list[str]:
    lines = foreign_lines({c.key: c.foreign_frames for c in meta.cases}) if meta else []
    return [*(f"**Another sender:** {line}." for line in lines), *([""] if lines else [])]


def section(rows: Sequence[Row], meta: RealtimeMeta | None) -> str:
    """The whole "Real bus" section (markdown) of the real-bus ``rows`` and their ``meta``."""
    real = [r for r in rows if isinstance(r, RealtimeRun)]
    groups = _groups(rows)
    stops, interface, channel, wall, factor = (
        (None, None, None, 0.0, None) if meta is None
        else (meta.stops_per_case, meta.interface, meta.channel, meta.wall_time_s,
              meta.timeout_factor)
    )  # fmt: skip
    lines = [
        HEADING, "",
        f"The key cases with the ECU as a separate process (`python -m ecu`) and the plant as "
        f"another (`python -m plant --stops {stops}`) on python-can "
        f"`{interface}` channel `{channel}`: {len(groups)} case(s), "
        f"{len(real)} stop(s) recorded, {wall:.1f} s wall time. Receive "
        f"and command timeouts at {factor} periods in the real and the "
        f"simulated runs alike ({default_timeout_note()}).", "",
        *_stopped_lines(meta),
        *_foreign_paragraph(meta),
        "Timing from the frame timestamps of both processes' `--log` files (one host clock): "
        "*sent* = the plant's send stamps, *at ECU* = the ECU's receive stamps; jitter = "
        "|gap − T| with T the nominal WHEEL_SPEED period; *send lateness* = send stamp − its "
        "slot on the sender's grid t0 + kT (t0 the stop's usual send phase; a send belongs to "
        "the latest grid point before it), *skipped slots (sender)* = grid slots without a "
        "send of their own: the plant's tick came more than a period late (a host stall) and "
        "sent one frame in place of all the slots due meanwhile, so the ECU saw a longer gap, "
        "not a missing frame (the next frame carries the next alive counter); *late samples* = "
        "gaps at the ECU above 1.5 T (skipped slots and lost frames alike); *WS / CMD delay* = "
        "receive stamp − send stamp of the same frame (matched "
        "by its bytes); *ECU latency* = WHEEL_SPEED received → next BRAKE_PRESSURE_CMD sent, "
        "in the ECU's log; *loop* = WHEEL_SPEED sent → its command received, in the plant's "
        "log; *late commands* = loop above T; *lost (bus)* = sent and never received; *FAULT "
        "status* = ECU_STATUS frames reporting FAULT during the stop. Only frames inside a stop "
        "count.",
        "", "### Measured timing", "", *TIMING_HEAD,
    ]  # fmt: skip
    lines += [_timing_line(r) for r in real]
    lines += [
        "",
        "### The simulated twin of each case",
        "",
        "Each case run once in simulated time (`vbus.sim`) with a timing profile built "
        "from what that case measured, pooled over its stops: latency = p50 of the "
        "one-way delay (for WHEEL_SPEED plus the p50 send lateness); the ECU's p50 latency "
        "as its processing time; release jitter J = the empirical law of the measured "
        "per-frame excess over those medians (WHEEL_SPEED: send lateness + one-way delay; "
        "BRAKE_PRESSURE_CMD: ECU latency + its one-way delay; the two parts of each taken as "
        "independent, negative sums as 0), given as a quantile table and sampled by inverse "
        "CDF, linear between quantiles, so most frames keep the real run's near-zero lateness "
        "and a few get its host-stall tail (a uniform U[0, p99 − p50] on every frame would "
        "delay all of them); each line gives J's p50 / p90 / p99 / max; bus loss "
        "= the measured lost (bus) fraction. The slots the real plant skipped are not in "
        "the profile: a vbus timing profile has no sender-side gap (its jitter delays every "
        "frame of a message, in order), and as drops they would be independent losses with "
        "an alive-counter gap at the ECU that the real run did not have; the twin's plant "
        "sends every slot: the twin has the measured lateness and delays but none of the "
        "skipped slots (each line gives the share left out). The simulated bus adds its own "
        "frame time (500 kbit/s) on top.",
        "",
    ]
    lines += [_profile_line(_case(sim), sim.timing) for sim, _ in groups]
    lines += ["", "### Simulated vs real", "",
              "*trace*: `plant 1 ms` = the simulated plant's own trace (as every study run); "
              "`PLANT_STATE` = the 10 ms PLANT_STATE frames of the log (TrueSlip, BrakeTorque, "
              "Distance, TrueVehicleSpeed) and the commands the plant received, for the real "
              "stops and for the simulated one alike, so those rows compare like with like "
              "(10 ms samples resampled to the 1 ms grid; BrakeTorque in 1 Nm steps). Distance "
              "and time are the plant's exact 4 km/h crossing in every row. Chattering columns: "
              "steady window [1.0 s, t_stop − 0.1 s], as in the timing-sensitivity tables.", "",
              *METRIC_HEAD]  # fmt: skip
    for sim, reals in groups:
        case = _case(sim)
        dropped = sim.frames.dropped
        name = sim.timing.name
        lines.append(_metric_line(case, name, "plant 1 ms", sim.metrics, dropped))
        if not isinstance(sim.plant_state_metrics, Absent):
            psm = sim.plant_state_metrics
            lines.append(_metric_line(case, name, "PLANT_STATE", psm, dropped))
        for r in reals:
            lines.append(_metric_line(case, f"{r.timing.name} stop {r.stop}",
                                      "PLANT_STATE", r.metrics, r.frames.dropped))  # fmt: skip
    lines += ["", *[comparison(sim, reals) for sim, reals in groups], ""]
    return "\n".join(lines)


def headline(rows: Sequence[Row]) -> list[str]:
    """A few lines for stderr: per case, the real median against the simulated twin."""
    return [comparison(sim, reals)[2:] for sim, reals in _groups(rows)]
