"""The result rows of the fault and attack cases (``brake-jitter``, the study's security section).

:class:`JitterRow` is one judged case of the timing-jitter suite
(:func:`tools.campaign.criteria.evaluate`), :class:`AttackRow` one attack case
(:func:`tools.campaign.attacks.judge`). Both start with the case's description (its fields
inline, as :meth:`tools.campaign.cases.Case.as_dict` gives them), then the verdicts and the
figures behind them. Records: :mod:`tools.common.records`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from tools.common.records import ABSENT, Absent, Record, described

Verdict = Literal["pass", "fail", "n/a"]


@dataclass(frozen=True, slots=True)
class ScenarioRecord(Record):
    """The stop of a case as the suite describes it (:func:`tools.campaign.cases.scenario_dict`)."""

    road: str = described("road: dry, icy, dry-ice (μ jump dry to ice) or ice-dry")
    speed_kmh: float = described("start speed of the panic stop [km/h]")
    controller: str | None = described(
        "our ECU's controller (fbl, fblpid, pi, rule, none); null: an ECU on a bus, not ours"
    )
    actuator: str = described("brake actuator: fast (τ = 0.03 s) or table2 (τ = 0.3 s)")
    friction: str | None = described(
        "the ECU's friction model: nominal (start road's μ0) or estimated; null on a bus"
    )
    hydraulics: str = described("the plant's hydraulics: conventional or brake-by-wire")


@dataclass(frozen=True, slots=True)
class PerturbationRecord(Record):
    """What the ECU's received frames suffer (:class:`tools.campaign.cases.Perturbation`)."""

    period_ms: float = described("WHEEL_SPEED period [ms]")
    latency_ms: float = described("fixed latency of every input frame [ms]")
    jitter_ms: float = described("bound of the uniform release jitter of every input frame [ms]")
    loss: float = described("independent loss probability per frame [-]")
    burst_enter: float = described("probability per frame of entering a loss burst [-]")
    burst_frames: float = described("mean length of a loss burst [frames]")
    duplicate: float = described("probability that a frame is delivered twice [-]")
    bus_load: float = described("background bus load, share of the bit rate [-]")
    fault: str = described(
        "content fault (tools.campaign.inject.FAULT_KINDS): none, frozen-counter, crc, "
        "sensor-stop or replay"
    )
    fault_at_s: float = described("start of the fault window [s]")
    fault_s: float = described("length of the fault window [s]")
    fault_rate: float = described("share of the frames in the window the fault hits [-]")


@dataclass(frozen=True, slots=True)
class CaseRecord(Record):
    """A jitter-suite case as the row describes it (:meth:`tools.campaign.cases.Case.as_dict`)."""

    key: str = described("case name, unique in the campaign, file-name safe")
    seed: int = described("seed of the case's random draws (loss, jitter, fault hits)")
    scenario: ScenarioRecord = described("the braking scenario")
    perturbation: PerturbationRecord = described("the perturbation of the ECU's inputs")
    secoc: bool = described("SecOC on BRAKE_PRESSURE_CMD and BRAKE_DEMAND")


@dataclass(frozen=True, slots=True)
class JitterVerdicts(Record):
    """Each criterion's verdict (:mod:`tools.campaign.criteria`): pass, fail or n/a."""

    distance: Verdict = described(
        "stopping distance ≤ distance_factor × closed-form limit (n/a for a fault case that "
        "stopped)"
    )
    fault_entry: Verdict = described("FAULT reported within fault_within_s of the first bad frame")
    handback: Verdict = described("applied pressure = the driver's during the fault")
    recovery: Verdict = described("STANDBY or ACTIVE within recover_within_s after the fault")
    rejections_counted: Verdict = described("RejectedFrames counts the bad frames delivered")
    no_lock: Verdict = described("locked wheel above lock_min_speed_kmh at most max_lock_s")


@dataclass(frozen=True, slots=True, kw_only=True)
class JitterMetrics(Record):
    """The figures behind a jitter case's verdicts."""

    stopped: bool = described("the car reached 4 km/h")
    stopping_distance_m: float | None = described("distance to 4 km/h (null: did not stop) [m]")
    limit_distance_m: float = described(
        "closed-form shortest stop on the case's road, piecewise at a μ jump [m]"
    )
    distance_ratio: float = described(
        "stopping distance ÷ limit (Infinity when the car did not stop) [-]"
    )
    max_rejected_reported: int = described("largest RejectedFrames on ECU_STATUS [frames]")
    status_frames: int = described("ECU_STATUS frames that reached the plant side")
    commands_received: int = described("BRAKE_PRESSURE_CMD frames the plant received")
    faulted_frames: int = described("input frames the content fault hit")
    ecu_rejected_internal: int | None = described(
        "frames our ECU rejected, by its own count (null: an ECU on a bus)"
    )
    fault_entry_s: float | Absent | None = described(
        "fault cases: first FAULT status after the first bad frame (null: none) [s]",
        default=ABSENT,
    )
    handback_error_bar: float | Absent | None = described(
        "fault cases: largest |applied − driver| pressure in the handback window (null: "
        "empty window) [bar]",
        default=ABSENT,
    )
    recovery_s: float | Absent | None = described(
        "fault cases: first STANDBY/ACTIVE status after the fault ended (null: none) [s]",
        default=ABSENT,
    )
    rejections_expected_at_least: int | Absent = described(
        "fault cases with statuses (not sensor-stop): the bad frames RejectedFrames must count",
        default=ABSENT,
    )
    lock_s: float = described(
        "time with λ > lock_slip above lock_min_speed_kmh, outside the degraded window [s]"
    )


@dataclass(frozen=True, slots=True)
class WallStats(Record):
    """Tick statistics of the wall-clock runner of a bus-target case."""

    ticks: int = described("ticks of the runner")
    late_ticks: int = described("ticks later than their deadline")
    lateness_p50_ns: int = described("median tick lateness (upper bin edge) [ns]")
    lateness_p99_ns: int = described("99th percentile tick lateness (upper bin edge) [ns]")


@dataclass(frozen=True, slots=True)
class JitterRow(Record):
    """One judged case of the timing-jitter suite."""

    case: CaseRecord = described("the case", inline=True)
    passed: bool = described("no verdict is fail")
    verdicts: JitterVerdicts = described("each criterion's verdict")
    metrics: JitterMetrics = described("the figures behind the verdicts")
    bus_utilisation: float | Absent = described(
        "simulated target: share of the bus's bit time used [-]", default=ABSENT
    )
    ecu_final_state: str | Absent = described(
        "simulated target: our ECU's state at the end (STANDBY, ACTIVE, FAULT, ...)",
        default=ABSENT,
    )
    wall: WallStats | Absent = described("bus target: the runner's tick statistics", default=ABSENT)


@dataclass(frozen=True, slots=True)
class AttackRecord(Record):
    """One attack (:class:`tools.campaign.attack_node.Attack`)."""

    kind: str = described("attack kind (tools.campaign.attack_node.ATTACK_KINDS; none: reference)")
    age: int = described("replay distance in frames (replay-cmd only, 1..14; else 0)")
    start_s: float = described("when the attacker starts [s]")
    after_ns: int = described("delay of a forged or replayed frame after the genuine one [ns]")
    lead_ns: int = described("how long before the genuine frame a race-ahead frame goes [ns]")
    flood_per_s: float = described("garbage frames per second of a flood [1/s]")


@dataclass(frozen=True, slots=True)
class AttackCaseRecord(Record):
    """An attack case as the row describes it (``AttackCase.as_dict`` of tools.campaign.attacks)."""

    key: str = described("case name, unique in the campaign")
    seed: int = described("seed of the case")
    scenario: ScenarioRecord = described("the attacked stop")
    attack: AttackRecord = described("the attack")
    secoc: bool = described("E2E + SecOC (true) or E2E Profile 1 only (false)")


@dataclass(frozen=True, slots=True)
class AttackMetrics(Record):
    """What an attack did to the stop and to the receiver."""

    stopped: bool = described("the car reached 4 km/h")
    stopping_distance_m: float | None = described("distance to 4 km/h (null: no stop) [m]")
    limit_distance_m: float = described("closed-form shortest stop of the scenario [m]")
    distance_ratio: float = described("stopping distance ÷ limit (Infinity: no stop) [-]")
    lock_s: float = described("time with a locked wheel above 4 km/h [s]")
    attacker_sent: int = described("frames the attacker sent")
    attacker_frames_received: int = described("attacker frames that reached the receiver")
    forged_accepted: int = described("attacker frames the receiver accepted")
    victim_rejected: dict[str, int] = described(
        "frames the attacked receiver rejected, by reason (crc, counter, auth, ...)"
    )
    fault_share: float = described("share of ECU_STATUS frames reporting FAULT after the start")
    genuine_rejected: int = described("genuine frames rejected because of the attack")


@dataclass(frozen=True, slots=True)
class AttackRow(Record):
    """One attack case: what the attack did and, with SecOC on a secured message, the verdict."""

    case: AttackCaseRecord = described("the case", inline=True)
    passed: bool | None = described(
        "SecOC on a secured message: no attacker frame accepted, some delivered, the car "
        "stopped; null: not judged (E2E only, or a message SecOC does not protect)"
    )
    verdict: str = described(
        "refused, refused, denial of service, ACCEPTED (judged); no effect, denial of "
        "service, taken over (E2E only); not delivered; ' (not secured)' appended with SecOC "
        "on an unprotected message"
    )
    metrics: AttackMetrics = described("the figures behind the verdict")
