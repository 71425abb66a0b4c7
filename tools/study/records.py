"""``results.json`` of ``brake-study``: the typed rows the report and the figures read.

:class:`StudyResults` is the document; each run of the matrix is a :class:`StudyRun`: the run
spec (controller, road, actuator, timing), its metrics (:class:`tools.common.metrics.RunMetrics`,
inline), the closed-form bounds (:class:`Bounds`, inline) and the frame counts of a run on the
simulated bus. Records: :mod:`tools.common.records`; the reference: ``docs/RESULTS.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

from tools.campaign.records import AttackRow
from tools.common.metrics import RunMetrics
from tools.common.records import ABSENT, Absent, JsonValue, Record, described


@dataclass(frozen=True, slots=True)
class TimingRecord(Record):
    """How the ECU saw the plant (:class:`tools.common.presets.TimingSpec`, plus ``quantized``)."""

    name: str = described(
        "timing name (tools.common.presets.ALL_TIMINGS): continuous, can-10ms, ..."
    )
    period_s: float = described("WHEEL_SPEED period (0: continuous, the paper's setting) [s]")
    latency_s: float = described("fixed latency of every message [s]")
    jitter_s: float = described("bound of the uniform release jitter of every message [s]")
    drop_rate: float = described("independent loss probability of every frame [-]")
    bus_load: float = described("background bus load, share of the bit rate [-]")
    bus: bool = described(
        "on the simulated CAN bus (false with a period: the ablation's direct loop)"
    )
    quantize: bool = described("ablation: measurements rounded to the DBC's resolutions")
    quantized: bool = described("measurements passed the DBC scaling (on the bus, or zohq-)")


@dataclass(frozen=True, slots=True)
class MessageCounts(Record):
    """Frames of one DBC message on the simulated bus."""

    sent: int = described("frames queued for sending")
    delivered: int = described("frames delivered to the receivers")
    dropped: int = described("frames lost before the bus (the timing's loss)")


@dataclass(frozen=True, slots=True, kw_only=True)
class BusFrames(Record):
    """Frame counts of a run on the simulated bus (``{}`` for a run without a bus)."""

    sent: int = described("frames sent by every node, background traffic included")
    received: int = described("frames delivered")
    dropped: int = described("frames lost before the bus")
    rejected: int = described("frames rejected by the ECU's and the plant's receive checks")
    rejected_ecu: int = described("frames the ECU rejected (E2E, timeouts, range)")
    rejected_plant: int = described("frames the plant rejected")
    bus_utilisation: float = described("share of the bit time the bus was busy [-]")
    by_message: dict[str, MessageCounts] = described("counts per DBC message (background left out)")
    auth_rejected: int | Absent = described(
        "brake-study --secoc: frames rejected for their SecOC MAC", default=ABSENT
    )


@dataclass(frozen=True, slots=True)
class Bounds(Record):
    """Closed-form limits of a run's road, λ0 and actuator (:func:`tools.study.rows.bounds`)."""

    limit_distance_m: float = described(
        "shortest stop from 80 to 4 km/h at μ0 with drag, d = m/(2C)·ln[(μ0 m g + C v1²)/"
        "(μ0 m g + C v2²)], piecewise at a change of surface [m]"
    )
    actuator_limit_distance_m: float = described(
        "the same with the torque rising behind τ, Tb ≤ 1200(1 − e^(−t/τ)) [m]"
    )
    lock_free_torque_nm: float = described(
        "largest torque the wheel carries at λ0 without locking, r μ0 Fz + J(1 − λ0)(μ0 Fz + "
        "C v²)/(m r) − B ω, maximised over the stop's speeds [Nm]"
    )
    mu_low: float = described("the lower friction peak of the road's surfaces [-]")


@dataclass(frozen=True, slots=True)
class StudyRun(Record):
    """One run of the study matrix: a stop from 80 km/h to 4 km/h."""

    key: str = described("run name, unique in the file: variant, road, τ and timing joined by _")
    group: str = described("core, variant, sensitivity, ablation or estimated (tools.study.matrix)")
    controller: str = described("make_controller name: fbl, fblpid, pi, rule, none")
    variant: str = described(
        "variant (tools.common.presets.VARIANTS): default-fbl, structure-b, ..."
    )
    options: dict[str, JsonValue] = described("the variant's make_controller options")
    road: str = described("road: dry, icy or dry-ice (μ changes 15 m into the stop)")
    mu0: float = described("the ECU's nominal friction peak μ0 (the start road's) [-]")
    lambda0: float = described("slip λ0 at the friction peak (road and ECU model) [-]")
    kappa: float = described("FBL gain κ of eq. (16) [1/s]")
    tau_s: float = described("actuator time constant τ [s]")
    timing: TimingRecord = described("how the ECU saw the plant")
    hydraulics_authority: str = described("the plant's hydraulics: conventional or brake-by-wire")
    stopped: bool = described("the car reached 4 km/h within the time limit, with finite metrics")
    metrics: RunMetrics = described("the trace's metrics", inline=True)
    impulse_residual: float = described(
        "relative residual of ∫Tb dt = r[m(v0 − v_end) − C∫v² dt] − B∫ω dt + J(ω0 − ω_end) "
        "(plant.limits.torque_impulse_residual) [-]"
    )
    bounds: Bounds = described("the closed-form bounds", inline=True)
    limit_ratio: float = described("stopping_distance_m ÷ limit_distance_m [-]")
    frames: BusFrames | None = described(
        "frame counts on the simulated bus; {} for a run without a bus", empty_when_none=True
    )


@dataclass(frozen=True, slots=True)
class SpeedQuantum(Record):
    """One WheelSpeed quantum's torque at one vehicle speed."""

    v_m_s: float = described("vehicle speed v [m/s]")
    slip_quantum: float = described("slip step of one quantum, r·Δω/v [-]")
    nm_per_quantum: float = described("Kp/ψ × slip quantum [Nm]")
    nm_per_quantum_discrete: dict[str, float] = described(
        "first-sample discrete gain × slip quantum, keyed by the sample period in ms [Nm]"
    )


@dataclass(frozen=True, slots=True)
class Mechanism(Record):
    """Why FBL+PID amplifies the DBC resolution: the PID's gain to one wheel-speed quantum."""

    kp: float = described("PID gain Kp of eq. (23) (Table 1) [Nm per unit slip]")
    psi: float = described("derivative filter ψ of eq. (23) [-]")
    td_s: float = described("derivative time Td [s]")
    ti_s: float = described("integral time Ti [s]")
    hf_gain_nm_per_slip: float = described("high-frequency gain Kp/ψ [Nm per unit slip]")
    discrete_gain_nm_per_slip: dict[str, float] = described(
        "backward-Euler first-sample gain Kp(Td/T + 1)/(ψTd/T + 1), keyed by T in ms "
        "[Nm per unit slip]"
    )
    wheel_speed_resolution_rad_s: float = described("DBC scale of WheelSpeed Δω [rad/s]")
    vehicle_speed_resolution_m_s: float = described("DBC scale of VehicleSpeed [m/s]")
    wheel_radius_m: float = described("wheel radius r (Table 2) [m]")
    kappa_per_s: float = described("default FBL gain κ [1/s]")
    wheel_inertia_kg_m2: float = described("wheel inertia J (Table 2) [kg·m²]")
    fbl_nm_per_quantum: float = described("FBL's κ·J·Δω: its torque per quantum at any speed [Nm]")
    by_speed: list[SpeedQuantum] = described("the quantum's torque at 80 km/h, 10, 5 m/s, 4 km/h")


@dataclass(frozen=True, slots=True)
class SecurityResults(Record):
    """The security section's attack cases (tools.study.report_security)."""

    cases: list[AttackRow] = described("each attack on the study's stop, E2E only and with SecOC")


@dataclass(frozen=True, slots=True, kw_only=True)
class StudyResults(Record):
    """A ``brake-study`` run: its settings, the mechanism, every run and the attack cases."""

    seed: int = described("seed of the simulated bus")
    versions: dict[str, str] = described("Python and package versions")
    quick: bool = described("--quick: the small matrix")
    secoc: bool = described("--secoc: SecOC on every simulated run")
    config: dict[str, JsonValue] = described(
        "the matrix configuration: tools.study.matrix.DEFAULT_CONFIG (or QUICK_CONFIG) with "
        "--config's keys"
    )
    wall_time_s: float = described("wall time of the runs [s]")
    mechanism: Mechanism = described("the PID's gain to one wheel-speed quantum")
    runs: list[StudyRun] = described("one row per run, in matrix order")
    security: SecurityResults = described("the attack cases")
    realtime: JsonValue | Absent = described(
        "brake-study --realtime: the real-bus cases (rows of groups realtime and realtime-sim "
        "are then in runs, written by tools.study.realtime, not typed by this version)",
        default=ABSENT,
    )
