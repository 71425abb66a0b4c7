"""``results.json`` of ``brake-study``: the typed rows the report and the figures read.

:class:`StudyResults` is the document; each run of the matrix is a :class:`StudyRun`: the run
spec (controller, road, actuator, timing), its metrics (:class:`tools.common.metrics.RunMetrics`,
inline), the closed-form bounds (:class:`Bounds`, inline) and the frame counts of a run on the
simulated bus; the section 'A real car' is a :class:`tools.study.car_records.CarSection`.
Records: :mod:`tools.common.records`; the reference: ``docs/RESULTS.md``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Annotated

from tools.campaign.records import AttackRow
from tools.common.metrics import RunMetrics
from tools.common.records import (
    ABSENT,
    EMPTY_WHEN_NONE,
    INLINE,
    Absent,
    JsonValue,
    Record,
)
from tools.study.car_records import CarSection


@dataclass(frozen=True, slots=True)
class TimingRecord(Record):
    """How the ECU saw the plant (:class:`tools.common.presets.TimingSpec`, plus ``quantized``)."""

    name: str  #: timing name (tools.common.presets.ALL_TIMINGS): continuous, can-10ms, ...
    period_s: float  #: WHEEL_SPEED period (0: continuous, the paper's setting) [s]
    latency_s: float  #: fixed latency of every message [s]
    jitter_s: float  #: bound of the uniform release jitter of every message [s]
    drop_rate: float  #: independent loss probability of every frame [-]
    bus_load: float  #: background bus load, share of the bit rate [-]
    bus: bool  #: on the simulated CAN bus (false with a period: the ablation's direct loop)
    quantize: bool  #: ablation: measurements rounded to the DBC's resolutions
    quantized: bool  #: measurements passed the DBC scaling (on the bus, or zohq-)


@dataclass(frozen=True, slots=True)
class MessageCounts(Record):
    """Frames of one DBC message on the simulated bus."""

    #: frames transmitted on the bus (a duplicate counts twice; the dropped are not among
    #: them: the senders output about sent + dropped)
    sent: int
    delivered: int  #: frames delivered to the receivers
    dropped: int  #: frames lost before the bus (the timing's loss): output, never sent


@dataclass(frozen=True, slots=True, kw_only=True)
class BusFrames(Record):
    """Frame counts of a run on the simulated bus (``{}`` for a run without a bus)."""

    #: frames transmitted on the bus by every node, background traffic included (the
    #: dropped not among them)
    sent: int
    received: int  #: frames delivered
    dropped: int  #: frames lost before the bus, never sent
    rejected: int  #: frames rejected by the ECU's and the plant's receive checks
    #: frames the ECU's receive supervision rejected (CRC, counter, length, range, validity
    #: bit, SecOC); a receive timeout is no frame and is not among them
    rejected_ecu: int
    rejected_plant: int  #: frames the plant rejected
    bus_utilisation: float  #: share of the bit time the bus was busy [-]
    by_message: dict[str, MessageCounts]  #: counts per DBC message (background left out)
    #: brake-study --secoc: frames rejected for their SecOC MAC
    auth_rejected: int | Absent = ABSENT


@dataclass(frozen=True, slots=True)
class Bounds(Record):
    """Closed-form limits of a run's road, λ0 and actuator (:func:`tools.study.rows.bounds`)."""

    #: shortest stop from 80 to 4 km/h at μ0 with drag,
    #: d = m/(2C)·ln[(μ0 m g + C v1²)/(μ0 m g + C v2²)], piecewise at a change of surface [m]
    limit_distance_m: float
    #: the same with the torque rising behind τ, Tb ≤ 1200(1 − e^(−t/τ)) [m]
    actuator_limit_distance_m: float
    #: largest torque the wheel carries at λ0 without locking,
    #: r μ0 Fz + J(1 − λ0)(μ0 Fz + C v²)/(m r) − B ω, maximised over the stop's speeds and
    #: the road's surfaces [Nm]
    lock_free_torque_nm: float
    mu_low: float  #: the lower friction peak of the road's surfaces [-]


@dataclass(frozen=True, slots=True)
class StudyRun(Record):
    """One run of the study matrix: a stop from 80 km/h to 4 km/h."""

    key: str  #: run name, unique in the file: variant, road, τ and timing joined by _
    #: core, variant, sensitivity, ablation or estimated (tools.study.matrix), or control (the
    #: control facts' option runs, tools.study.report_control)
    group: str
    controller: str  #: make_controller name: fbl, fblpid, pi, rule, none
    variant: str  #: variant (tools.common.presets.VARIANTS): default-fbl, structure-b, ...
    options: dict[str, JsonValue]  #: the variant's make_controller options
    road: str  #: road: dry, icy or dry-ice (μ changes 15 m into the stop)
    mu0: float  #: the ECU's nominal friction peak μ0 (the start road's) [-]
    lambda0: float  #: slip λ0 at the friction peak (road and ECU model) [-]
    kappa: float  #: FBL gain κ of eq. (16) [1/s]
    tau_s: float  #: actuator time constant τ [s]
    timing: TimingRecord  #: how the ECU saw the plant
    hydraulics_authority: str  #: the plant's hydraulics: conventional or brake-by-wire
    stopped: bool  #: the car reached 4 km/h within the time limit, with finite metrics
    metrics: Annotated[RunMetrics, INLINE]  #: the trace's metrics
    #: relative residual of ∫Tb dt = r[m(v0 − v_end) − C∫v² dt] − B∫ω dt + J(ω0 − ω_end)
    #: (plant.limits.torque_impulse_residual) [-]
    impulse_residual: float
    bounds: Annotated[Bounds, INLINE]  #: the closed-form bounds
    limit_ratio: float  #: stopping_distance_m ÷ limit_distance_m [-]
    #: frame counts on the simulated bus; {} for a run without a bus
    frames: Annotated[BusFrames | None, EMPTY_WHEN_NONE]


@dataclass(frozen=True, slots=True)
class SpeedQuantum(Record):
    """One WheelSpeed quantum's torque at one vehicle speed."""

    v_m_s: float  #: vehicle speed v [m/s]
    slip_quantum: float  #: slip step of one quantum, r·Δω/v [-]
    nm_per_quantum: float  #: Kp/ψ × slip quantum [Nm]
    #: first-sample discrete gain × slip quantum, keyed by the sample period in ms [Nm]
    nm_per_quantum_discrete: dict[str, float]


@dataclass(frozen=True, slots=True)
class Mechanism(Record):
    """Why FBL+PID amplifies the DBC resolution: the PID's gain to one wheel-speed quantum."""

    kp: float  #: PID gain Kp of eq. (23) (Table 1) [Nm per unit slip]
    psi: float  #: derivative filter ψ of eq. (23) [-]
    td_s: float  #: derivative time Td [s]
    ti_s: float  #: integral time Ti [s]
    hf_gain_nm_per_slip: float  #: high-frequency gain Kp/ψ [Nm per unit slip]
    #: backward-Euler first-sample gain Kp(Td/T + 1)/(ψTd/T + 1), keyed by T in ms
    #: [Nm per unit slip]
    discrete_gain_nm_per_slip: dict[str, float]
    wheel_speed_resolution_rad_s: float  #: DBC scale of WheelSpeed Δω [rad/s]
    vehicle_speed_resolution_m_s: float  #: DBC scale of VehicleSpeed [m/s]
    wheel_radius_m: float  #: wheel radius r (Table 2) [m]
    kappa_per_s: float  #: default FBL gain κ [1/s]
    wheel_inertia_kg_m2: float  #: wheel inertia J (Table 2) [kg·m²]
    fbl_nm_per_quantum: float  #: FBL's κ·J·Δω: its torque per quantum at any speed [Nm]
    by_speed: list[SpeedQuantum]  #: the quantum's torque at 80 km/h, 10, 5 m/s, 4 km/h


@dataclass(frozen=True, slots=True)
class SecurityResults(Record):
    """The security section's attack cases (tools.study.report_security)."""

    cases: list[AttackRow]  #: each attack on the study's stop, E2E only and with SecOC


@dataclass(frozen=True, slots=True, kw_only=True)
class StudyResults(Record):
    """A ``brake-study`` run: its settings, the mechanism, every run and the attack cases."""

    seed: int  #: seed of the simulated bus
    versions: dict[str, str]  #: Python and package versions
    quick: bool  #: --quick: the small matrix
    secoc: bool  #: --secoc: SecOC on every simulated run
    #: the matrix configuration: tools.study.matrix.DEFAULT_CONFIG (or QUICK_CONFIG) with
    #: --config's keys
    config: dict[str, JsonValue]
    wall_time_s: float  #: wall time of the runs [s]
    mechanism: Mechanism  #: the PID's gain to one wheel-speed quantum
    #: one row per run, in matrix order; brake-study --realtime adds its rows at the end
    runs: list[StudyRun | RealtimeRun | RealtimeSimRun]
    security: SecurityResults  #: the attack cases
    #: the section 'A real car' (tools.study.car_verdict.section_doc): its configuration,
    #: configurations, rows and verdict
    real_car: CarSection | Absent = ABSENT
    realtime: RealtimeMeta | Absent = ABSENT  #: brake-study --realtime: the bus and its cases
    #: a study cut short: the stop signal (SIGINT, SIGTERM, ...) or 'error' (a run raised or its
    #: workers kept dying: see error) that ended it before its last run; runs holds the matrix
    #: runs that finished, real_car is absent unless all its runs finished, security the attack
    #: cases that finished; absent: every run ran
    stopped_by: str | Absent = ABSENT
    #: stopped_by 'error': the error that ended the study, as its error: line gave it
    error: str | Absent = ABSENT
    #: with stopped_by: the keys of the runs whose rows this file lacks, in the order they would
    #: have run: matrix runs, real-car runs (replicas), attack cases
    runs_not_run: list[str] | Absent = ABSENT


# --- brake-study --realtime: rows written by tools.study.realtime, read by report_realtime ---


@dataclass(frozen=True, slots=True)
class Quantiles(Record):
    """Median and 99th percentile of measured times (null without samples)."""

    n: int  #: samples
    p50_s: float | None  #: median [s]
    p99_s: float | None  #: 99th percentile [s]


@dataclass(frozen=True, slots=True)
class PeriodJitter(Record):
    """The gaps of a periodic stream of frames against its nominal period T."""

    period_s: float | None  #: median gap (null: fewer than two frames) [s]
    jitter: Quantiles  #: |gap − T|
    late: int  #: gaps above 1.5 T
    gaps: int  #: gaps


@dataclass(frozen=True, slots=True)
class MeasuredTiming(Record):
    """The timing of one real stop, from both processes' logs (tools.study.realtime_timing)."""

    period_ns: int  #: nominal WHEEL_SPEED period T [ns]
    ws_sent: PeriodJitter  #: WHEEL_SPEED as the plant sent it
    ws_received: PeriodJitter  #: WHEEL_SPEED as the ECU received it
    ws_lateness: Quantiles  #: send stamp − its slot on the sender's grid
    ws_skipped: int  #: grid slots without a send of their own (a host stall)
    ws_delay: Quantiles  #: WHEEL_SPEED receive − send stamp of the same frame
    ecu_latency: Quantiles  #: WHEEL_SPEED received → next BRAKE_PRESSURE_CMD sent
    cmd_delay: Quantiles  #: BRAKE_PRESSURE_CMD receive − send stamp
    loop_latency: Quantiles  #: WHEEL_SPEED sent → its command received
    late_commands: int  #: loop latencies above T
    ws_sent_n: int  #: WHEEL_SPEED frames sent in the stop
    ws_lost: int  #: WHEEL_SPEED frames sent and never received
    cmd_sent_n: int  #: BRAKE_PRESSURE_CMD frames sent
    cmd_lost: int  #: BRAKE_PRESSURE_CMD frames sent and never received
    unanswered_samples: int  #: received WHEEL_SPEED frames no command answered


@dataclass(frozen=True, slots=True)
class StopMetrics(Record):
    """A real-bus stop's metrics and its closed-form limits (from its start speed)."""

    metrics: Annotated[RunMetrics, INLINE]  #: the trace's metrics
    impulse_residual: float  #: relative residual of the torque impulse identity [-]
    limit_distance_m: float  #: closed-form shortest stop at μ0 with drag [m]
    #: the same behind the actuator's τ [m]; null behind the valve hydraulics, whose build law
    #: is not the first-order lag's (no bound is claimed)
    actuator_limit_distance_m: float | None
    limit_ratio: float  #: stopping_distance_m ÷ limit_distance_m [-]


@dataclass(frozen=True, slots=True)
class RealTiming(Record):
    """The timing a real stop measured, in the fields of a study run's timing."""

    name: str  #: realtime-<interface>
    period_s: float | None  #: median sent WHEEL_SPEED gap [s]
    latency_s: float | None  #: median WHEEL_SPEED one-way delay [s]
    jitter_s: float | None  #: 99th percentile received |gap − T| [s]
    drop_rate: float  #: lost WHEEL_SPEED ÷ sent [-]
    bus_load: float  #: 0: no background traffic is added on a real bus [-]
    bus: bool  #: true
    quantize: bool  #: true
    quantized: bool  #: true: the frames carry the DBC's resolutions
    interface: str  #: python-can interface


@dataclass(frozen=True, slots=True)
class SkippedSlots(Record):
    """The WHEEL_SPEED slots the real plant skipped, which the twin does not reproduce."""

    skipped: int  #: slots skipped
    slots: int  #: slots in the stops
    fraction: float  #: skipped ÷ slots [-]


@dataclass(frozen=True, slots=True)
class NotReproduced(Record):
    """What the simulated twin leaves out of the measured timing."""

    ws_skipped_slots: SkippedSlots  #: the sender's skipped slots


@dataclass(frozen=True, slots=True)
class TwinTiming(Record):
    """The simulated twin's timing, built from what the case measured."""

    name: str  #: sim-measured-<interface>
    period_s: float  #: WHEEL_SPEED period [s]
    latency_s: float  #: WHEEL_SPEED latency [s]
    jitter_s: float  #: largest value of the release jitter J [s]
    jitter_kind: str  #: kind of J: empirical, uniform, none
    drop_rate: float  #: WHEEL_SPEED loss [-]
    bus_load: float  #: background load [-]
    bus: bool  #: true
    quantize: bool  #: true
    quantized: bool  #: true
    profile: JsonValue  #: the twin's vbus timing profile (vbus.presets format)
    not_reproduced: NotReproduced  #: what the profile leaves out


@dataclass(frozen=True, slots=True)
class RealFrames(Record):
    """Frames of a real stop, counted from the logs."""

    sent: int  #: WHEEL_SPEED and BRAKE_PRESSURE_CMD frames sent
    received: int  #: of them received
    dropped: int  #: of them lost
    rejected: int  #: commands the plant rejected
    rejected_plant: int  #: the same, by the plant's own count


@dataclass(frozen=True, slots=True)
class FrameCounts(Record):
    """Frames of a simulated stop (tools.common.runs.frame_counts)."""

    sent: int  #: frames transmitted on the bus (the dropped not among them)
    received: int  #: frames delivered
    dropped: int  #: frames lost before the bus, never sent
    rejected: int  #: frames rejected by either node


@dataclass(frozen=True, slots=True)
class RealCar(Record):
    """The real-car options a real-bus case ran with (:class:`tools.common.stop.Stop`)."""

    wheel_sensor: str  #: the plant's wheel-speed sensor: ideal or tone-wheel
    vehicle_speed: str  #: plant and ECU: measured or estimated vehicle speed
    hydraulics: str  #: the plant's hydraulics: lag (first-order actuator) or valves


@dataclass(frozen=True, slots=True)
class RealtimeHead(Record):
    """The case part of a real-bus row (tools.study.realtime_cases.case_head)."""

    key: str  #: <case>_<timing name>[_stop<n>]
    #: the real-bus case (controller, road, actuator, speed, then the real-car options
    #: that are not the ideal car's: _ws-<sensor>, _v-<source>, _hyd-<hydraulics>)
    case: str
    group: str  #: realtime (a real stop) or realtime-sim (its simulated twin)
    controller: str  #: the ECU's controller
    variant: str  #: default-<controller>
    options: dict[str, JsonValue]  #: controller options (none)
    road: str  #: road
    mu0: float  #: the ECU's nominal μ0 [-]
    lambda0: float  #: λ0 [-]
    kappa: float  #: κ [1/s]
    tau_s: float  #: actuator time constant τ [s]
    speed_kmh: float  #: start speed [km/h]
    #: brake-study --realtime on a real car: the nodes' wheel sensor (ideal, tone-wheel),
    #: vehicle speed (measured, estimated) and hydraulics (lag, valves); absent: the ideal car
    real_car: RealCar | Absent = ABSENT


@dataclass(frozen=True, slots=True)
class RealtimeRun(Record):
    """One stop on a real bus: the ECU and the plant as processes (group ``realtime``)."""

    head: Annotated[RealtimeHead, INLINE]  #: the case
    timing: RealTiming  #: what the stop measured
    stop: int  #: the stop's number in the case, from 1
    trace_source: str  #: PLANT_STATE: the trace is the log's PLANT_STATE frames
    stopped: bool  #: the plant reported the stop completed
    metrics: Annotated[StopMetrics, INLINE]  #: metrics and limits
    measured_timing: MeasuredTiming  #: every timing figure of the stop
    ecu_fault_status_frames: int  #: ECU_STATUS frames reporting FAULT in the stop
    driver_fallback_s: float  #: time the hydraulics followed the driver [s]
    frames: RealFrames  #: frames of the stop


@dataclass(frozen=True, slots=True)
class RealtimeSimRun(Record):
    """A real-bus case's simulated twin (group ``realtime-sim``)."""

    head: Annotated[RealtimeHead, INLINE]  #: the case
    timing: TwinTiming  #: the twin's timing
    trace_source: str  #: plant: the simulated plant's own 1 ms trace
    stopped: bool  #: the car reached 4 km/h
    metrics: Annotated[StopMetrics, INLINE]  #: metrics and limits of the plant's trace
    frames: FrameCounts  #: frames of the stop
    #: the same metrics from the twin's logged PLANT_STATE frames
    plant_state_metrics: StopMetrics | Absent = ABSENT


@dataclass(frozen=True, slots=True)
class RealtimeCaseRun(Record):
    """How one real-bus case ran."""

    key: str  #: the case
    plant_exit: int  #: the plant process's exit code
    #: the ECU process's exit code: 143 once the plant is done (it is sent SIGTERM before the end
    #: of its --duration-s safety bound); null: killed
    ecu_exit: int | None
    wall_s: float  #: wall time of the case [s]
    pooled_timing: JsonValue  #: the timing pooled over its stops (the twin's input)
    plant_log: str  #: the plant's log, relative to --out
    ecu_log: str  #: the ECU's log, relative to --out
    #: frames of the plant's (or the ECU's) own messages that its log received, by message
    #: name: another sender's on the bus, counted and never used ({}: none)
    foreign_frames: dict[str, int]


@dataclass(frozen=True, slots=True)
class RealtimeMeta(Record):
    """``brake-study --realtime``: the bus and the cases."""

    interface: str  #: python-can interface
    channel: str | None  #: python-can channel
    stops_per_case: int  #: --stops
    timeout_factor: float  #: receive and command timeouts, in periods
    seed: int  #: seed of the simulated twins
    wall_time_s: float  #: wall time [s]
    cases: list[RealtimeCaseRun]  #: each case that ran to its end
    #: the stop signal (SIGINT, SIGTERM, ...) that ended the run before its last case, or
    #: "error": a case that gave no measurement (absent: every case ran); the finished cases'
    #: rows are written, the case under way has none
    stopped_by: str | Absent = ABSENT
    #: with stopped_by: the cases not run, the one the signal or the error interrupted first
    cases_not_run: list[str] | Absent = ABSENT
    #: with stopped_by "error": the error's message (the study's error: line)
    error: str | Absent = ABSENT


def find_run(
    rows: Iterable[StudyRun],
    group: str | None,
    variant: str,
    road: str,
    tau_s: float,
    timing: str,
) -> StudyRun | None:
    """The first run of ``group`` (None: any group) and ``variant`` on ``road`` at
    τ = ``tau_s`` and the timing named ``timing`` (None if the study has none)."""
    for row in rows:
        if (row.variant, row.road, row.tau_s, row.timing.name) == (
            variant, road, tau_s, timing
        ) and group in (None, row.group):  # fmt: skip
            return row
    return None
