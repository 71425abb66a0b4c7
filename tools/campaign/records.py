"""The result rows of the fault and attack cases (``brake-jitter``, the study's security section).

:class:`JitterRow` is one judged case of the timing-jitter suite
(:func:`tools.campaign.criteria.evaluate`), :class:`AttackRow` one attack case
(:func:`tools.campaign.attacks.judge`). Both start with the case's description (its fields
inline, as :meth:`tools.campaign.cases.Case.as_dict` gives them), then the verdicts and the
figures behind them. Records: :mod:`tools.common.records`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

from tools.common.records import ABSENT, INLINE, Absent, Record
from vbus.wall import BUS_GONE

Verdict = Literal["pass", "fail", "n/a"]


@dataclass(frozen=True, slots=True)
class ScenarioRecord(Record):
    """The stop of a case as the suite describes it (:func:`tools.campaign.cases.scenario_dict`)."""

    road: str  #: road: dry, icy, dry-ice (μ jump dry to ice) or ice-dry
    speed_kmh: float  #: start speed of the panic stop [km/h]
    #: our ECU's controller (fbl, fblpid, pi, rule, none); null: an ECU on a bus, not ours
    controller: str | None
    actuator: str  #: brake actuator: fast (τ = 0.03 s) or table2 (τ = 0.3 s)
    #: the ECU's friction model: nominal (start road's μ0) or estimated; null on a bus
    friction: str | None
    hydraulics: str  #: the plant's hydraulics: conventional or brake-by-wire


@dataclass(frozen=True, slots=True)
class PerturbationRecord(Record):
    """What the ECU's received frames suffer (:class:`tools.campaign.cases.Perturbation`)."""

    period_ms: float  #: WHEEL_SPEED period [ms]
    latency_ms: float  #: fixed latency of every input frame [ms]
    jitter_ms: float  #: bound of the uniform release jitter of every input frame [ms]
    loss: float  #: independent loss probability per frame [-]
    burst_enter: float  #: probability per frame of entering a loss burst [-]
    burst_frames: float  #: mean length of a loss burst [frames]
    duplicate: float  #: probability that a frame is delivered twice [-]
    bus_load: float  #: background bus load, share of the bit rate [-]
    #: content fault (tools.campaign.inject.FAULT_KINDS): none, frozen-counter, crc,
    #: sensor-stop or replay
    fault: str
    fault_at_s: float  #: start of the fault window [s]
    fault_s: float  #: length of the fault window [s]
    fault_rate: float  #: share of the frames in the window the fault hits [-]


@dataclass(frozen=True, slots=True)
class CaseRecord(Record):
    """A jitter-suite case as the row describes it (:meth:`tools.campaign.cases.Case.as_dict`)."""

    key: str  #: case name, unique in the campaign, file-name safe
    seed: int  #: seed of the case's random draws (loss, jitter, fault hits)
    scenario: ScenarioRecord  #: the braking scenario
    perturbation: PerturbationRecord  #: the perturbation of the ECU's inputs
    secoc: bool  #: SecOC on BRAKE_PRESSURE_CMD and BRAKE_DEMAND


@dataclass(frozen=True, slots=True)
class JitterVerdicts(Record):
    """Each criterion's verdict (:mod:`tools.campaign.criteria`): pass, fail or n/a."""

    #: stopping distance ≤ distance_factor × closed-form limit (a fault case: plus
    #: fallback_allowance_m; n/a for one whose ECU never recovered and that stopped)
    distance: Verdict
    fault_entry: Verdict  #: FAULT reported within fault_within_s of the first bad frame
    handback: Verdict  #: applied pressure = the driver's during the fault
    recovery: Verdict  #: STANDBY or ACTIVE within recover_within_s after the fault
    rejections_counted: Verdict  #: RejectedFrames counts the bad frames delivered
    no_lock: Verdict  #: locked wheel above lock_min_speed_kmh at most max_lock_s


@dataclass(frozen=True, slots=True, kw_only=True)
class JitterMetrics(Record):
    """The figures behind a jitter case's verdicts."""

    stopped: bool  #: the car reached 4 km/h
    stopping_distance_m: float | None  #: distance to 4 km/h (null: did not stop) [m]
    #: closed-form shortest stop on the case's road, piecewise at a μ jump [m]
    limit_distance_m: float
    distance_ratio: float  #: stopping distance ÷ limit (Infinity when the car did not stop) [-]
    #: fault cases whose ECU recovered: what the driver-fallback window may add to the
    #: allowed distance, the speed at the first bad frame × the window (from it to
    #: lock_grace_s after the recovery) [m]
    fallback_allowance_m: float | Absent = ABSENT
    max_rejected_reported: int  #: largest RejectedFrames on ECU_STATUS [frames]
    #: ECU_STATUS frames that reached the plant side and were believed (they decoded and their
    #: alive counter followed the stream's): the statuses the criteria read
    status_frames: int
    #: ECU_STATUS frames received during the stop and refused, so not judged: a bad CRC, length
    #: or range, an alive counter repeated or beyond the largest step (a replayed or forged
    #: frame, or the ECU's own next frame after one), or one past the 65 536 a case records (a
    #: flood: tools.campaign.inject.STATUS_RECORDS_MAX); always on the bus target, on the
    #: simulated target only when some were (absent: none): an ECU all of whose statuses were
    #: refused reported nothing the criteria could read
    status_refused: int | Absent = ABSENT
    commands_received: int  #: BRAKE_PRESSURE_CMD frames the plant received
    #: bus target: the received commands our plant took (absent: simulated target)
    commands_accepted: int | Absent = ABSENT
    #: bus target: the received commands our plant refused, by reason (crc, length, range,
    #: repeated, conflict: the counter repeated with other bytes, a second sender, counter,
    #: auth, resync: unauthentic while unsynchronised, refused after one probe): an ECU whose
    #: commands were all refused never braked the wheel
    commands_rejected: dict[str, int] | Absent = ABSENT
    faulted_frames: int  #: input frames the content fault hit
    #: frames our ECU rejected, by its own count (null: an ECU on a bus)
    ecu_rejected_internal: int | None
    #: fault cases: first FAULT status after the first bad frame (null: none) [s]
    fault_entry_s: float | Absent | None = ABSENT
    #: fault cases: largest |applied − driver| pressure in the handback window
    #: (null: empty window) [bar]
    handback_error_bar: float | Absent | None = ABSENT
    #: fault cases: first STANDBY/ACTIVE status after the fault ended (null: none) [s]
    recovery_s: float | Absent | None = ABSENT
    #: fault cases with statuses (not sensor-stop): the RejectedFrames the count must reach
    #: (its value before the fault plus the bad frames delivered)
    rejections_expected_at_least: int | Absent = ABSENT
    #: time with λ > lock_slip above lock_min_speed_kmh, outside the degraded window [s]
    lock_s: float
    #: the highest car speed among the samples lock_s counts (null: no lock) [km/h]
    lock_top_speed_kmh: float | None


@dataclass(frozen=True, slots=True)
class WallStats(Record):
    """Tick statistics of the wall-clock runner of a bus-target case."""

    ticks: int  #: ticks of the runner
    late_ticks: int  #: ticks later than their deadline
    #: median tick lateness (upper edge of its 10 µs bin, at most the largest) [ns]
    lateness_p50_ns: int
    #: 99th percentile tick lateness (upper edge of its 10 µs bin, at most the largest) [ns]
    lateness_p99_ns: int
    #: what ended the run: finished, max duration, stopped, or bus gone (every receive failed
    #: for vbus.wall.BUS_GONE_NS: no measurement)
    stop_reason: str
    stop_detail: str  #: what ended the run, in words, when the reason alone does not say it
    #: why the case's log could no longer be written (null: written whole, or no log)
    log_error: str | None
    log_unwritten: int  #: log records lost once the log failed
    #: whether the ECU was ready (tools.common.ecu_readiness) as the case's stop started,
    #: after the standstill before it; false: the wait for it ran out
    ecu_ready_at_start: bool | Absent = ABSENT
    #: how long the car stood parked before the case's stop started [s] (null: it never
    #: started)
    stop_started_s: float | Absent | None = ABSENT
    #: frames the kernel dropped at the bus's receive socket during the case, its buffer full
    #: (vbus.kernel_drops; null: not measurable on the interface)
    rx_kernel_dropped: int | Absent | None = ABSENT
    #: frames waiting on the bus when the case's run ended, read then and written to its log,
    #: never given to the case (vbus.wall, "Frames waiting at the stop")
    rx_drained_at_stop: int | Absent = ABSENT
    #: samples of the plant's trace past the bound a case keeps (tools.campaign.trace,
    #: TRACE_SAMPLES_MAX: a flood of commands adds one each), counted, not kept; above 0 the
    #: case was not judged on its whole trace and does not pass
    trace_samples_beyond_limit: int | Absent = ABSENT
    #: frames received during the case (parked and stopping) on an id the plant sends
    #: (plant.node.published_ids): not its own, whose echoes never reach it, so another
    #: sender's, a bus conflict or a spoofer; above 0 the ECU did not see our frames alone
    foreign_on_own_ids: int | Absent = ABSENT
    #: echoes of the plant's frames its echo filter forgot during the case (vbus.busconfig,
    #: a flood): an own echo that came back after was delivered as a stranger's frame, so
    #: some of foreign_on_own_ids may then be the plant's own
    echoes_forgotten: int | Absent = ABSENT
    #: the plant's p90 tick lateness above a quarter of the case's WHEEL_SPEED period
    #: (tools.common.plant_watch.schedule_late): its frames went out late, so the ECU's inputs
    #: had that jitter besides the case's injected one
    schedule_late: bool | Absent = ABSENT
    #: 90th percentile tick lateness (upper edge of its 10 µs bin, at most the largest) [ns]:
    #: what schedule_late judges
    lateness_p90_ns: int | Absent = ABSENT
    #: time of the stop the ECU's command set the wheel pressure [s]
    ecu_control_s: float | Absent = ABSENT
    #: time of the stop the hydraulics followed the driver because no valid command held (the
    #: ECU absent, silent or late) [s]
    driver_fallback_s: float | Absent = ABSENT
    #: held commands that timed out during the stop before the next one came or the stop
    #: ended (plant.node.PlantNode.command_timeouts): the ECU went silent or late
    command_timeouts: int | Absent = ABSENT

    def run_fault(self) -> str | None:
        """Why this run is not a whole measurement (bus gone, log not written, trace cut), or
        None."""
        if self.stop_reason == BUS_GONE:
            return f"{BUS_GONE}: {self.stop_detail}"
        if self.log_error is not None:
            return f"log failed: {self.log_error}; {self.log_unwritten} records not written"
        if isinstance(self.trace_samples_beyond_limit, int) and self.trace_samples_beyond_limit:
            return f"trace cut: {self.trace_samples_beyond_limit} samples not kept"
        return None


@dataclass(frozen=True, slots=True)
class ReplicaRun(Record):
    """One replica of a case (:mod:`tools.campaign.replicas`): replica k of N."""

    index: int  #: k, from 0 (the case's own run, whose verdicts and metrics the row has)
    #: the plant's schedules started this long after the pedal: k/N of the WHEEL_SPEED
    #: period, rounded down [ns]
    start_offset_ns: int
    #: the seed of the run: the case's plus k (its bus's draws, the fault's hits, the SecOC
    #: key); the accelerometer's noise seed is k further too
    seed: int
    passed: bool  #: no verdict of this replica is fail
    #: the criteria this replica failed, in verdict order, then ``status_refused`` if it was
    #: judged on statuses some of which were refused, ``fault_not_applied`` if its fault hit
    #: no frame (each never a pass)
    failed_criteria: list[str]
    lock_s: float  #: metrics.lock_s of this replica [s]
    distance_ratio: float  #: metrics.distance_ratio of this replica (Infinity: no stop) [-]


@dataclass(frozen=True, slots=True)
class ReplicaOutcome(Record):
    """How the N replicas of a case came out (``brake-jitter --replicas N``, N > 1)."""

    runs: int  #: N, the replicas run (each started k/N of the WHEEL_SPEED period later)
    failed: int  #: replicas that failed, 0..runs (0 < failed < runs: the replicas disagree)
    #: per criterion that failed in some replica, in how many, in verdict order, and
    #: ``status_refused``: in how many a case judged on refused statuses was no pass, and
    #: ``fault_not_applied``: in how many the fault hit no frame (none failed: empty)
    failed_criteria: dict[str, int]
    per_replica: list[ReplicaRun]  #: every replica, in index order


@dataclass(frozen=True, slots=True)
class JitterRow(Record):
    """One judged case of the timing-jitter suite."""

    case: Annotated[CaseRecord, INLINE]  #: the case
    #: no verdict is fail, none judged on refused statuses, a fault case's fault hit a frame
    #: and, on the bus target, the run was whole (wall.run_fault: the bus was not gone, the
    #: log was written, the trace was kept whole); with replicas, every replica passed (the
    #: verdicts and metrics are replica 0's: see replicas)
    passed: bool
    verdicts: JitterVerdicts  #: each criterion's verdict
    metrics: JitterMetrics  #: the figures behind the verdicts
    #: --replicas N above 1 (simulated target): how the case's N replicas came out
    #: (absent: one run, the case's own)
    replicas: ReplicaOutcome | Absent = ABSENT
    #: simulated target: share of the bus's bit time used [-]
    bus_utilisation: float | Absent = ABSENT
    #: simulated target: our ECU's state at the end (STANDBY, ACTIVE, FAULT, ...)
    ecu_final_state: str | Absent = ABSENT
    wall: WallStats | Absent = ABSENT  #: bus target: the runner's tick statistics


@dataclass(frozen=True, slots=True)
class AttackRecord(Record):
    """One attack (:class:`tools.campaign.attack_node.Attack`)."""

    kind: str  #: attack kind (tools.campaign.attack_node.ATTACK_KINDS; none: reference)
    age: int  #: replay distance in frames (replay-cmd only, 1..14; else 0)
    start_s: float  #: when the attacker starts [s]
    after_ns: int  #: delay of a forged or replayed frame after the genuine one [ns]
    lead_ns: int  #: how long before the genuine frame a race-ahead frame goes [ns]
    flood_per_s: float  #: garbage frames per second of a flood [1/s]


@dataclass(frozen=True, slots=True)
class AttackCaseRecord(Record):
    """An attack case as the row describes it (``AttackCase.as_dict`` of tools.campaign.attacks)."""

    key: str  #: case name, unique in the campaign
    seed: int  #: seed of the case
    scenario: ScenarioRecord  #: the attacked stop
    attack: AttackRecord  #: the attack
    secoc: bool  #: E2E + SecOC (true) or E2E Profile 1 only (false)


@dataclass(frozen=True, slots=True)
class AttackMetrics(Record):
    """What an attack did to the stop and to the receiver."""

    stopped: bool  #: the car reached 4 km/h
    stopping_distance_m: float | None  #: distance to 4 km/h (null: no stop) [m]
    limit_distance_m: float  #: closed-form shortest stop of the scenario [m]
    distance_ratio: float  #: stopping distance ÷ limit (Infinity: no stop) [-]
    lock_s: float  #: time with a locked wheel above 4 km/h [s]
    attacker_sent: int  #: frames the attacker sent
    attacker_frames_received: int  #: attacker frames that reached the receiver
    forged_accepted: int  #: attacker frames the receiver accepted
    #: frames the attacked receiver rejected, by reason (crc, counter, auth, ...)
    victim_rejected: dict[str, int]
    fault_share: float  #: share of ECU_STATUS frames reporting FAULT after the start
    genuine_rejected: int  #: genuine frames rejected because of the attack
    #: times the plant held the brake off (plant.node.CONFLICT_HOLDOFF_PERIODS: a conflict, or
    #: its sequence window tripped), on an attack on BRAKE_PRESSURE_CMD: above 0 the driver
    #: braked for a while whatever the ECU commanded (absent: another message attacked)
    plant_holdoffs: int | Absent = ABSENT


@dataclass(frozen=True, slots=True)
class AttackRow(Record):
    """One attack case: what the attack did and, with SecOC on a secured message, the verdict."""

    case: Annotated[AttackCaseRecord, INLINE]  #: the case
    #: SecOC on a secured message: no attacker frame accepted, some delivered, the car stopped;
    #: null: not judged (E2E only, or a message SecOC does not protect)
    passed: bool | None
    #: refused, refused, denial of service, ACCEPTED (judged); no effect, denial of service,
    #: held off (forged commands taken, but the plant's hold-offs gave the brake to the
    #: driver), taken over (E2E only); not delivered; ' (not secured)' appended with SecOC on
    #: an unprotected message
    verdict: str
    metrics: AttackMetrics  #: the figures behind the verdict
