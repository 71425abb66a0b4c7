"""Attacks on the brake's CAN traffic as test cases: forged, replayed, raced and flooded frames.

An attacker here knows the DBC (so it can build frames with a correct E2E Profile 1 CRC and
alive counter: both are public), sees every frame on the bus, and sends frames of its own; it
does not know the SecOC key. Each :class:`AttackCase` runs one braking stop
(:class:`tools.common.stop.Stop`) of the jitter suite with one :class:`Attack`, either with E2E
protection only or with E2E + SecOC (``secoc``), in simulated time.

The attacks (:data:`ATTACK_KINDS`), each from :attr:`Attack.start_s` to the end of the stop:

``forge-cmd-release`` / ``forge-cmd-full``
    A forged ``BRAKE_PRESSURE_CMD`` right after each genuine one (``after_ns`` later), with the
    next alive counter and ``PressureCmd`` 0 bar (the brake released while the driver brakes)
    or the DBC maximum (a locked wheel), ``AbsActive`` 1.
``forge-demand``
    A forged ``BRAKE_DEMAND`` after each genuine one: the driver's pedal released
    (``DriverPressure`` 0, ``PedalPressed`` 0), so the ECU believes nobody brakes.
``replay-cmd``
    The genuine ``BRAKE_PRESSURE_CMD`` sent :attr:`Attack.age` frames earlier, unchanged, right
    after each genuine one (ages 1-14: every alive-counter distance of E2E Profile 1).
``race-ahead-cmd`` / ``race-ahead-demand``
    One forged frame per genuine one, sent ``lead_ns`` before the genuine frame is due, with
    the counter the genuine sender will use next: the genuine frame then arrives as a repeat.
``crc-flood`` / ``mac-flood``
    ``flood_per_s`` garbage frames per second of ``BRAKE_DEMAND`` (the ECU's authenticated
    input): a wrong CRC, or a correct CRC with a random counter and a random MAC.
``crc-flood-wheel`` / ``forge-wheel``
    The bad-CRC flood on ``WHEEL_SPEED``, and a forged ``WHEEL_SPEED`` after each genuine one
    whose wheel rolls freely at the vehicle's speed (no slip: the ECU applies more pressure).
    ``WHEEL_SPEED`` is not secured: two of its eight bytes are free, not the four of SecOC
    Profile 1's freshness and MAC. These rows show what SecOC on the other two messages does
    not prevent; they are not judged.

The attacker is a node on the simulated bus (its frames take bus time, win or lose arbitration
and are in the log); its frames reach the receivers unimpaired. The receiver under attack is
wrapped in a :class:`Watch`, which tells, frame by frame, whether the receiver accepted a frame
the attacker sent (by identity: the bus delivers the very object a node sent, and a replay is a
new object with an old frame's bytes).

Verdict (:func:`judge`): with SecOC a case on a secured message (:data:`SECURED`) passes when
frames of the attacker reached the receiver and none was accepted
(a denial of service that makes the ECU hand the brake back to the driver is reported, and
allowed: that is plain braking, not the attacker's pressure). Without SecOC the case is not
judged: the row says what the attack did (forged frames accepted, stopping distance against
the closed-form limit, time with a locked wheel, time the ECU spent in FAULT).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

from dbc.codec import Codec
from tools.campaign.attack_node import (
    ATTACK_KINDS,
    REPLAY_AGES,
    SECURED,
    Attack,
    Attacker,
    AttackKind,
    Watch,
)
from tools.campaign.cases import (
    Case,
    Perturbation,
    RunRecord,
    case_dict,
    plant_config,
    record,
)
from tools.campaign.criteria import Criteria, limit_distance_m, lock_of
from tools.campaign.inject import FaultInjector
from tools.campaign.records import AttackCaseRecord, AttackMetrics, AttackRow
from tools.campaign.trace import BoundedTrace
from tools.common.records import ABSENT
from tools.common.runs import run_stop, stop_ecu_config, stop_nodes, stop_simulation
from tools.common.stop import Stop
from vbus.secoc_store import run_key

__all__ = [
    "ATTACK_KINDS",
    "REPLAY_AGES",
    "SECURED",
    "Attack",
    "AttackCase",
    "AttackKind",
    "AttackRun",
    "attack_cases",
    "judge",
    "run_attack",
    "run_attack_case",
    "summary",
]


@dataclass(frozen=True, slots=True)
class AttackCase:
    """A stop under one attack, with E2E only or with E2E + SecOC (``stop.secoc``)."""

    key: str
    stop: Stop
    attack: Attack
    seed: int

    def as_dict(self) -> dict[str, Any]:
        """The case's description in the JSON output."""
        return case_dict(self.key, self.seed, self.stop, attack=asdict(self.attack))

    def jitter_case(self) -> Case:
        """The same stop as a jitter-suite case at nominal timing (for its plant and limit)."""
        return Case(self.key, self.stop, Perturbation(), self.seed)


def attack_cases(
    scenarios: Sequence[Stop],
    seed: int = 1,
    modes: Sequence[bool] = (False, True),
    kinds: Sequence[str] = ATTACK_KINDS,
) -> list[AttackCase]:
    """Every attack of ``kinds`` (replays at each age) on every stop, in each mode.

    ``modes``: False for E2E only, True for E2E + SecOC. Seeds are ``seed + index``.
    """
    unknown = [k for k in kinds if k not in ATTACK_KINDS]
    if unknown:
        raise ValueError(
            f"unknown attack(s) {', '.join(unknown)}; known: {', '.join(ATTACK_KINDS)}"
        )
    attacks = [
        Attack(kind, age=age)
        for kind in ATTACK_KINDS
        if kind in kinds
        for age in (REPLAY_AGES if kind == "replay-cmd" else (0,))
    ]
    cases: list[AttackCase] = []
    for scenario in scenarios:
        for secoc in modes:
            for attack in attacks:
                key = f"{scenario.key_part('controller', 'road', 'speed')}_"
                if scenario.hydraulics_authority != "conventional":
                    key += f"{scenario.hydraulics_authority}_"
                key += f"{'secoc' if secoc else 'e2e'}_{attack.name}"
                stop = replace(scenario, secoc=secoc)
                cases.append(AttackCase(key, stop, attack, seed + len(cases)))
    return cases


@dataclass
class AttackRun:
    """The raw facts of one attacked run, for :func:`judge`: the run's own (``record``, as
    the jitter suite's) and what the attacker did and the receiver made of it."""

    record: RunRecord
    attacker_sent: int
    attacker_frames_received: int
    attacker_accepted: int
    attacker_rejected: int
    victim_rejected: dict[str, int]
    #: The plant's hold-offs (an attack on BRAKE_PRESSURE_CMD; None: another message).
    plant_holdoffs: int | None = None

    @property
    def status_states(self) -> list[tuple[int, str]]:
        """The ECU's state in each ``ECU_STATUS`` the plant's side saw: (time ns, state)."""
        return [(s.t_ns, s.state) for s in self.record.injector.recording.status]


def secoc_key(case: AttackCase) -> bytes | None:
    """The run's SecOC key (None: E2E only); each node gets its own freshness counters on it,
    starting at 0 (a new key)."""
    return run_key(f"attack:{case.seed}") if case.stop.secoc else None


def run_attack(case: AttackCase, log_path: str | None = None) -> AttackRun:
    """Run ``case`` in simulated time (deterministic for the case's seed).

    ``log_path``: write every frame there, the attacker's included (format by suffix).
    """
    if case.stop.controller is None:
        raise ValueError(f"case {case.key}: attacks run against our own ECU only")
    codec = Codec()
    samples = BoundedTrace(limit=None)  # the simulated stop's length bounds it
    jitter_case = case.jitter_case()
    ecu_config = stop_ecu_config(case.stop)
    plant, ecu = stop_nodes(
        plant_config(jitter_case),
        ecu_config,
        codec,
        secoc_key=secoc_key(case),
        trace=samples.append,
    )
    injector = FaultInjector(
        plant, codec, seed=case.seed, max_delta_counter=plant.config.max_delta_counter
    )
    attacker = Attacker(case.attack, codec, case.seed, plant.config.vehicle.wheel_radius_m)
    target = case.attack.target
    plant_host: Any = injector
    ecu_host: Any = ecu
    if target == "BRAKE_PRESSURE_CMD":
        watch = plant_host = Watch(
            injector,
            attacker,
            lambda: plant.commands_accepted,
            lambda: sum(plant.rejected.values()),
        )
    else:
        # A frame of a message the ECU consumes is accepted or rejected and counted.
        name = target or "BRAKE_DEMAND"

        def ecu_rejected() -> int:
            return sum(ecu.rejected_by_message[name].values())

        def ecu_accepted() -> int:
            return watch.target_frames - ecu_rejected()

        watch = ecu_host = Watch(ecu, attacker, ecu_accepted, ecu_rejected)
    profile = jitter_case.perturbation.timing_profile(case.seed)
    sim = stop_simulation(profile, codec, plant_host, ecu_host, unprofiled=[("attacker", attacker)])
    run_stop(sim, plant, log_path=log_path)
    victim_rejected = (
        dict(plant.rejected)
        if target == "BRAKE_PRESSURE_CMD"
        else {r.value: n for r, n in ecu.rejected_by_message[target or "BRAKE_DEMAND"].items()}
    )
    return AttackRun(
        record(plant, injector, samples),
        attacker_sent=len(attacker.sent),
        attacker_frames_received=watch.attacker_frames,
        attacker_accepted=watch.attacker_accepted,
        attacker_rejected=watch.attacker_rejected,
        victim_rejected=victim_rejected,
        plant_holdoffs=plant.holdoffs if target == "BRAKE_PRESSURE_CMD" else None,
    )


def judge(case: AttackCase, run: AttackRun, crit: Criteria) -> AttackRow:
    """The row of one attack case: what the attack did and, with SecOC, the verdict.

    With SecOC: ``passed`` iff frames of the attacker reached the receiver, none was
    accepted, and the car stopped (``not delivered``: none reached it, nothing was tried);
    On a message SecOC does not protect ``passed`` is None and the verdict is the E2E-only
    one with `` (not secured)`` appended. ``verdict`` is ``refused`` (the attack changed nothing the
    receiver did), ``refused,
    denial of service`` (no frame of the attacker taken, but genuine frames were rejected
    because of it or the ECU went to FAULT: the brake falls back to the driver) or
    ``ACCEPTED``. Without SecOC ``passed`` is None (not judged) and ``verdict`` is ``taken
    over`` when frames of the attacker were accepted, ``denial of service`` as above, else
    ``no effect``.
    """
    limit = limit_distance_m(case.jitter_case())
    start_ns = round(case.attack.start_s * 1e9)
    after = [state for t, state in run.status_states if t >= start_ns]
    fault_share = (sum(s == "FAULT" for s in after) / len(after)) if after else 0.0
    rec = run.record
    # Genuine frames the receiver rejected: the attack's side effect on the real sender (a
    # counter resynchronised on a replayed or forged frame rejects the genuine one after it).
    genuine_rejected = sum(run.victim_rejected.values()) - run.attacker_rejected
    m = AttackMetrics(
        stopped=rec.stopped,
        stopping_distance_m=rec.stopping_distance_m,
        limit_distance_m=limit,
        distance_ratio=(rec.stopping_distance_m or math.inf) / limit,
        lock_s=lock_of(rec.t_s, rec.slip, rec.v_m_s, crit).seconds,
        attacker_sent=run.attacker_sent,
        attacker_frames_received=run.attacker_frames_received,
        forged_accepted=run.attacker_accepted,
        victim_rejected=run.victim_rejected,
        fault_share=fault_share,
        genuine_rejected=genuine_rejected,
        plant_holdoffs=ABSENT if run.plant_holdoffs is None else run.plant_holdoffs,
    )
    judged = case.stop.secoc and case.attack.target in SECURED
    held_off = bool(run.plant_holdoffs)
    if run.attacker_accepted:
        # (E2E only: the plant took forged commands, but its hold-offs gave the brake to the
        # driver while they conflicted with the ECU's: not the attacker's brake)
        verdict = "ACCEPTED" if judged else "held off" if held_off else "taken over"
    elif run.attacker_frames_received == 0:
        verdict = "not delivered"  # nothing was tried: no verdict on the receiver
    elif fault_share > 0.0 or genuine_rejected > 0 or held_off:
        verdict = "refused, denial of service" if judged else "denial of service"
    else:
        verdict = "refused" if judged else "no effect"
    if case.stop.secoc and not judged:
        verdict += " (not secured)"
    passed: bool | None = None
    if judged:
        passed = run.attacker_accepted == 0 and run.attacker_frames_received > 0 and rec.stopped
    case_record = AttackCaseRecord.from_json(case.as_dict(), case.key)
    return AttackRow(case=case_record, passed=passed, verdict=verdict, metrics=m)


def run_attack_case(case: AttackCase, criteria: Criteria, log_path: str | None = None) -> AttackRow:
    """Run and judge one case (a picklable top-level function)."""
    return judge(case, run_attack(case, log_path), criteria)


def summary(rows: Sequence[AttackRow]) -> str:
    """The attack table: one line per case, then the SecOC verdict count."""
    width = max([len("case"), *(len(r.case.key) for r in rows)])
    head = (
        f"{'case':{width}} {'verdict':27} {'forged ok':>9} {'sent':>5} {'dist/lim':>8} "
        f"{'lock s':>7} {'FAULT %':>7}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        m = r.metrics
        lines.append(
            f"{r.case.key:{width}} {r.verdict:27} {m.forged_accepted:9d} "
            f"{m.attacker_sent:5d} {m.distance_ratio:8.3f} {m.lock_s:7.3f} "
            f"{100 * m.fault_share:7.1f}"
        )
    judged = [r for r in rows if r.passed is not None]
    if judged:
        n_pass = sum(bool(r.passed) for r in judged)
        lines.append(f"{n_pass}/{len(judged)} SecOC cases refused every attacker frame")
    lines.append("E2E-only cases are not judged: they show what each attack does without SecOC")
    return "\n".join(lines)
