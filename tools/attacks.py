"""Attacks on the brake's CAN traffic as test cases: forged, replayed, raced and flooded frames.

An attacker here knows the DBC (so it can build frames with a correct E2E Profile 1 CRC and
alive counter: both are public), sees every frame on the bus, and sends frames of its own; it
does not know the SecOC key. Each :class:`AttackCase` runs one braking :class:`Scenario` of the
jitter suite with one :class:`Attack`, either with E2E protection only or with E2E + SecOC
(``secoc``), in simulated time.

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
no frame of the attacker was accepted
(a denial of service that makes the ECU hand the brake back to the driver is reported, and
allowed: that is plain braking, not the attacker's pressure). Without SecOC the case is not
judged: the row says what the attack did (forged frames accepted, stopping distance against
the closed-form limit, time with a locked wheel, time the ECU spent in FAULT).
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import random
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from dbc.codec import Codec
from dbc.errors import FrameError
from dbc.frame import Frame
from dbc.secoc import SecOcContext
from ecu.node import EcuConfig, EcuNode
from plant.node import PlantNode, TraceSample
from tools.inject import Bench, bad_crc
from tools.jitter_cases import MAX_RUN_S, Case, Perturbation, Scenario, make_plant, record
from tools.jitter_criteria import Criteria, limit_distance_m
from vbus.log import write_log
from vbus.secoc_store import run_key
from vbus.sim import Simulation

AttackKind = Literal[
    "none",
    "forge-cmd-release",
    "forge-cmd-full",
    "forge-demand",
    "replay-cmd",
    "race-ahead-cmd",
    "race-ahead-demand",
    "crc-flood",
    "mac-flood",
    "crc-flood-wheel",
    "forge-wheel",
]
ATTACK_KINDS: tuple[AttackKind, ...] = (
    "forge-cmd-release",
    "forge-cmd-full",
    "forge-demand",
    "replay-cmd",
    "race-ahead-cmd",
    "race-ahead-demand",
    "crc-flood",
    "mac-flood",
    "crc-flood-wheel",
    "forge-wheel",
)
SECURED = frozenset({"BRAKE_PRESSURE_CMD", "BRAKE_DEMAND"})
"""The messages SecOC protects (the DBC's; the attacks on the others are not judged)."""
REPLAY_AGES = tuple(range(1, 15))
"""Every alive-counter distance of E2E Profile 1 (counter 0..14, modulus 15)."""

MS = 1_000_000

_TARGET: dict[str, str] = {
    "forge-cmd-release": "BRAKE_PRESSURE_CMD",
    "forge-cmd-full": "BRAKE_PRESSURE_CMD",
    "forge-demand": "BRAKE_DEMAND",
    "replay-cmd": "BRAKE_PRESSURE_CMD",
    "race-ahead-cmd": "BRAKE_PRESSURE_CMD",
    "race-ahead-demand": "BRAKE_DEMAND",
    "crc-flood": "BRAKE_DEMAND",
    "mac-flood": "BRAKE_DEMAND",
    "crc-flood-wheel": "WHEEL_SPEED",
    "forge-wheel": "WHEEL_SPEED",
}
"""The message each attack sends."""


@dataclass(frozen=True, slots=True)
class Attack:
    """One attack (module docstring).

    Parameters
    ----------
    kind
        One of :data:`ATTACK_KINDS` (``none``: the unattacked reference run).
    age
        Replay distance in frames (``replay-cmd`` only), 1..14.
    start_s
        When the attacker starts (simulated time; ABS is engaged by then in a panic stop).
    after_ns
        How long after a genuine frame a forged or replayed one follows it.
    lead_ns
        How long before the genuine frame is due a race-ahead frame is sent.
    flood_per_s
        Garbage frames per second of a flood.
    """

    kind: AttackKind = "none"
    age: int = 0
    start_s: float = 0.3
    after_ns: int = 500_000
    lead_ns: int = 1_000_000
    flood_per_s: float = 50.0

    def __post_init__(self) -> None:
        if self.kind != "none" and self.kind not in ATTACK_KINDS:
            raise ValueError(f"unknown attack {self.kind!r}; known: {', '.join(ATTACK_KINDS)}")
        if self.kind == "replay-cmd" and self.age not in REPLAY_AGES:
            raise ValueError(f"replay age must be in 1..14, got {self.age}")
        if self.kind != "replay-cmd" and self.age != 0:
            raise ValueError("age is for replay-cmd only")
        if not (math.isfinite(self.start_s) and self.start_s >= 0):
            raise ValueError("start_s must be >= 0")
        if self.after_ns <= 0 or self.lead_ns <= 0:
            raise ValueError("after_ns and lead_ns must be positive")
        if not (math.isfinite(self.flood_per_s) and self.flood_per_s > 0):
            raise ValueError("flood_per_s must be positive")

    @property
    def name(self) -> str:
        """The attack's name in tables: its kind, and the age of a replay."""
        return f"{self.kind}{self.age}" if self.kind == "replay-cmd" else self.kind

    @property
    def target(self) -> str | None:
        """The message the attacker sends (None: no attack)."""
        return _TARGET.get(self.kind)


@dataclass(frozen=True, slots=True)
class AttackCase:
    """A scenario under one attack, with E2E only or with E2E + SecOC (``secoc``)."""

    key: str
    scenario: Scenario
    attack: Attack
    secoc: bool
    seed: int

    def as_dict(self) -> dict[str, Any]:
        """The case's description in the JSON output."""
        return {
            "key": self.key,
            "seed": self.seed,
            "scenario": asdict(self.scenario),
            "attack": asdict(self.attack),
            "secoc": self.secoc,
        }

    def jitter_case(self) -> Case:
        """The same scenario as a jitter-suite case at nominal timing (for its plant and limit)."""
        return Case(self.key, self.scenario, Perturbation(), self.seed)


def attack_cases(
    scenarios: Sequence[Scenario],
    seed: int = 1,
    modes: Sequence[bool] = (False, True),
    kinds: Sequence[str] = ATTACK_KINDS,
) -> list[AttackCase]:
    """Every attack of ``kinds`` (replays at each age) on every scenario, in each mode.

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
                key = f"{scenario.controller}_{scenario.road}_{scenario.speed_kmh:g}kmh_"
                if scenario.hydraulics != "conventional":
                    key += f"{scenario.hydraulics}_"
                key += f"{'secoc' if secoc else 'e2e'}_{attack.name}"
                cases.append(AttackCase(key, scenario, attack, secoc, seed + len(cases)))
    return cases


class Attacker:
    """The attacker as a node: watches the bus, sends what its :class:`Attack` says.

    Every frame it sends is kept in :attr:`sent` (the objects themselves, so that a receiver's
    :class:`Watch` recognises them by identity).
    """

    def __init__(self, attack: Attack, codec: Codec, seed: int, radius_m: float = 0.3) -> None:
        self.attack = attack
        self._codec = codec
        self._rng = random.Random(f"attack:{seed}")
        target = attack.target
        self.target_id = None if target is None else codec.frame_id(target)
        self._target = target
        self._period_ns = None if target is None else codec.period_ns(target)
        self._start_ns = round(attack.start_s * 1e9)
        self._history: list[Frame] = []  # genuine frames of the target, newest last
        self._queue: list[tuple[int, int, Frame]] = []  # (send time, seq, frame)
        self._seq = 0
        flood = attack.kind in ("crc-flood", "mac-flood", "crc-flood-wheel")
        self._flood_gap_ns = round(1e9 / attack.flood_per_s) if flood else None
        self._next_flood_ns = self._start_ns
        self._radius_m = radius_m
        self.sent: list[Frame] = []
        self.sent_ids: set[int] = set()

    # ------------------------------------------------------------------ node protocol
    def next_deadline_ns(self) -> int | None:
        """The next frame to send (queued or the next flood frame)."""
        times = [self._queue[0][0]] if self._queue else []
        if self._flood_gap_ns is not None:
            times.append(self._next_flood_ns)
        return min(times) if times else None

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Send what is due."""
        out: list[Frame] = []
        while self._queue and self._queue[0][0] <= now_ns:
            out.append(heapq.heappop(self._queue)[2])
        gap = self._flood_gap_ns
        if gap is not None and now_ns >= self._next_flood_ns:
            self._next_flood_ns += ((now_ns - self._next_flood_ns) // gap + 1) * gap
            garbage = self._garbage()
            if garbage is not None:
                out.append(garbage)
        for frame in out:
            self.sent.append(frame)
            self.sent_ids.add(id(frame))
        return out

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Watch the target message; plan the answer to a genuine frame."""
        if frame.is_extended_id or frame.arbitration_id != self.target_id:
            return []
        history = self._history
        history.append(frame)
        del history[:-16]
        if now_ns < self._start_ns:
            return []
        kind = self.attack.kind
        if kind in ("forge-cmd-release", "forge-cmd-full", "forge-demand", "forge-wheel"):
            self._plan(now_ns + self.attack.after_ns, self._forged(frame, 1))
        elif kind == "replay-cmd":
            age = self.attack.age
            if len(history) > age:
                old = history[-1 - age]
                # A new object with the old bytes: the receiver's watch tells it from the original.
                self._plan(now_ns + self.attack.after_ns, Frame(old.arbitration_id, old.data))
        elif kind in ("race-ahead-cmd", "race-ahead-demand") and self._period_ns is not None:
            due = now_ns + self._period_ns - self.attack.lead_ns
            self._plan(max(due, now_ns + 1), self._forged(frame, 1))
        return []

    # ------------------------------------------------------------------ frames
    def _plan(self, at_ns: int, frame: Frame | None) -> None:
        if frame is None:
            return
        self._seq += 1
        heapq.heappush(self._queue, (at_ns, self._seq, frame))

    def _forged(self, genuine: Frame, counter_step: int) -> Frame | None:
        """The genuine frame's signals with the attack's values, the next counter, a valid CRC."""
        codec = self._codec
        try:
            decoded = codec.decode(genuine)
        except FrameError:
            return None  # not a frame the attacker can read: nothing to build on
        signals: dict[str, float | int | str] = dict(decoded.signals)
        kind = self.attack.kind
        if kind in ("forge-cmd-release", "race-ahead-cmd"):
            signals.update(PressureCmd=0.0, AbsActive=1)
        elif kind == "forge-cmd-full":
            signals.update(PressureCmd=self._maximum("BRAKE_PRESSURE_CMD", "PressureCmd"))
            signals.update(AbsActive=1)
        elif kind in ("forge-demand", "race-ahead-demand"):
            signals.update(DriverPressure=0.0, PedalPressed=0)
        elif kind == "forge-wheel":
            # A wheel that rolls freely at the vehicle's speed: no slip to control.
            signals.update(WheelSpeed=float(signals["VehicleSpeed"]) / self._radius_m)
        counter = None if decoded.counter is None else decoded.counter + counter_step
        assert self._target is not None
        return codec.encode(self._target, signals, counter)

    def _maximum(self, message: str, signal: str) -> float:
        sig = self._codec.database.get_message_by_name(message).get_signal_by_name(signal)
        assert sig.maximum is not None
        return float(sig.maximum)

    def _garbage(self) -> Frame | None:
        """One flood frame, built on the latest genuine frame (None before there is one)."""
        if not self._history:
            return None
        genuine = self._history[-1]
        if self.attack.kind in ("crc-flood", "crc-flood-wheel"):
            return bad_crc(self._codec, genuine)
        # mac-flood: the genuine content with a random counter and a random MAC, correct CRC.
        forged = self._forged(genuine, self._rng.randrange(15))
        if forged is None:
            return None
        return _with_random_mac(self._codec, forged, self._rng)


def _with_random_mac(codec: Codec, frame: Frame, rng: random.Random) -> Frame:
    """``frame`` with random bytes where its message carries a SecOC MAC (if it does)."""
    name = codec.message_name(frame.arbitration_id)
    secured = None if name is None else codec.secoc_spec(name)
    if secured is None:
        return frame
    data = bytearray(frame.data)
    start, length = secured.mac_offset, secured.mac_bytes
    data[start : start + length] = rng.randbytes(length)
    return Frame(frame.arbitration_id, bytes(data), frame.is_extended_id)


class Watch:
    """A receiver wrapped so that each frame of the attacker it takes is judged accepted or not.

    Parameters
    ----------
    node
        The receiver (or the bench around the plant).
    attacker
        Whose frames to watch for.
    accepted_count, rejected_count
        Frames of the attacked message the receiver has accepted, and rejected, so far (read
        before and after each of the attacker's frames; they may use :attr:`target_frames`).
        A frame may be neither (a plant that has stopped ignores every frame).
    """

    def __init__(
        self,
        node: Any,
        attacker: Attacker,
        accepted_count: Callable[[], int],
        rejected_count: Callable[[], int],
    ) -> None:
        self.node = node
        self._attacker = attacker
        self._target_id = attacker.target_id
        self._accepted_count = accepted_count
        self._rejected_count = rejected_count
        self.target_frames = 0  # frames of the attacked message given to the receiver
        self.attacker_frames = 0
        self.attacker_accepted = 0
        self.attacker_rejected = 0

    @property
    def finished(self) -> bool:
        """The receiver's (the bench's: the plant's stop)."""
        return bool(getattr(self.node, "finished", False))

    def next_deadline_ns(self) -> int | None:
        """The receiver's."""
        result: int | None = self.node.next_deadline_ns()
        return result

    def on_tick(self, now_ns: int) -> list[Frame]:
        """The receiver's."""
        out: list[Frame] = self.node.on_tick(now_ns)
        return out

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Give the frame to the receiver; if it is the attacker's, note whether it was taken."""
        mine = id(frame) in self._attacker.sent_ids
        if mine:
            accepted, rejected = self._accepted_count(), self._rejected_count()
        if not frame.is_extended_id and frame.arbitration_id == self._target_id:
            self.target_frames += 1
        out: list[Frame] = self.node.on_frame(frame, now_ns)
        if mine:
            self.attacker_frames += 1
            self.attacker_accepted += self._accepted_count() > accepted
            self.attacker_rejected += self._rejected_count() > rejected
        return out


@dataclass
class AttackRun:
    """The raw facts of one attacked run, for :func:`judge`."""

    t_s: NDArray[np.float64]
    v_m_s: NDArray[np.float64]
    slip: NDArray[np.float64]
    stopped: bool
    stopping_distance_m: float | None
    attacker_sent: int
    attacker_frames_received: int
    attacker_accepted: int
    attacker_rejected: int
    victim_rejected: dict[str, int]
    status_states: list[tuple[int, str]]


def secoc_nodes(case: AttackCase) -> tuple[dict[str, Any], dict[str, Any]]:
    """Keyword arguments of the ECU's and the plant's constructors: SecOC on for both, with the
    run's key; each node has its own freshness counters, starting at 0 (a new key)."""
    key = run_key(f"attack:{case.seed}")
    return {"secoc": SecOcContext(key)}, {"secoc": SecOcContext(key)}


def run_attack(case: AttackCase, log_path: str | None = None) -> AttackRun:
    """Run ``case`` in simulated time (deterministic for the case's seed).

    ``log_path``: write every frame there, the attacker's included (format by suffix).
    """
    scenario = case.scenario
    if scenario.controller is None:
        raise ValueError(f"case {case.key}: attacks run against our own ECU only")
    codec = Codec()
    ecu_kwargs, plant_kwargs = secoc_nodes(case) if case.secoc else ({}, {})
    samples: list[TraceSample] = []
    jitter_case = case.jitter_case()
    plant: PlantNode = make_plant(jitter_case, codec, samples, **plant_kwargs)
    bench = Bench(plant, codec, seed=case.seed)
    ecu = EcuNode(
        EcuConfig(controller=scenario.controller, controller_options=scenario.controller_options()),
        codec=codec,
        **ecu_kwargs,
    )
    attacker = Attacker(case.attack, codec, case.seed, plant.config.vehicle.wheel_radius_m)
    target = case.attack.target
    plant_host: Any = bench
    ecu_host: Any = ecu
    if target == "BRAKE_PRESSURE_CMD":
        watch = plant_host = Watch(
            bench, attacker, lambda: plant.commands_accepted, lambda: sum(plant.rejected.values())
        )
    else:
        # A frame of a message the ECU consumes is accepted or rejected and counted.
        name = target or "BRAKE_DEMAND"

        def ecu_rejected() -> int:
            return sum(ecu.rejected_by_message[name].values())

        def ecu_accepted() -> int:
            return watch.target_frames - ecu_rejected()

        watch = ecu_host = Watch(ecu, attacker, ecu_accepted, ecu_rejected)
    sim = Simulation(jitter_case.perturbation.timing_profile(case.seed),
                     message_name=codec.message_name)  # fmt: skip
    sim.add_node("plant", plant_host)
    sim.add_node("ecu", ecu_host)
    sim.add_node("attacker", attacker, profiled=False)
    result = sim.run(until_ns=round(MAX_RUN_S * 1e9) + 1, stop=lambda: plant.finished)
    if log_path is not None:
        write_log(result, log_path)
    rec = record(plant, bench, samples)
    victim_rejected = (
        dict(plant.rejected)
        if target == "BRAKE_PRESSURE_CMD"
        else {r.value: n for r, n in ecu.rejected_by_message[target or "BRAKE_DEMAND"].items()}
    )
    return AttackRun(
        rec.t_s, rec.v_m_s, rec.slip,
        stopped=rec.stopped,
        stopping_distance_m=rec.stopping_distance_m,
        attacker_sent=len(attacker.sent),
        attacker_frames_received=watch.attacker_frames,
        attacker_accepted=watch.attacker_accepted,
        attacker_rejected=watch.attacker_rejected,
        victim_rejected=victim_rejected,
        status_states=[(s.t_ns, s.state) for s in bench.recording.status],
    )  # fmt: skip


def _lock_s(run: AttackRun, crit: Criteria) -> float:
    t = run.t_s
    if t.size < 2:
        return 0.0
    locked = (run.slip > crit.lock_slip) & (run.v_m_s > crit.lock_min_speed_kmh / 3.6)
    dt = np.diff(t, prepend=t[0])
    return float(np.sum(dt[locked]))


def judge(case: AttackCase, run: AttackRun, crit: Criteria) -> dict[str, Any]:
    """The row of one attack case: what the attack did and, with SecOC, the verdict.

    With SecOC: ``passed`` iff no frame of the attacker was accepted and the car stopped;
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
    m: dict[str, Any] = {
        "stopped": run.stopped,
        "stopping_distance_m": run.stopping_distance_m,
        "limit_distance_m": limit,
        "distance_ratio": (run.stopping_distance_m or math.inf) / limit,
        "lock_s": _lock_s(run, crit),
        "attacker_sent": run.attacker_sent,
        "attacker_frames_received": run.attacker_frames_received,
        "forged_accepted": run.attacker_accepted,
        "victim_rejected": run.victim_rejected,
        "fault_share": fault_share,
    }
    # Genuine frames the receiver rejected: the attack's side effect on the real sender (a
    # counter resynchronised on a replayed or forged frame rejects the genuine one after it).
    genuine_rejected = sum(run.victim_rejected.values()) - run.attacker_rejected
    m["genuine_rejected"] = genuine_rejected
    judged = case.secoc and case.attack.target in SECURED
    if run.attacker_accepted:
        verdict = "ACCEPTED" if judged else "taken over"
    elif fault_share > 0.0 or genuine_rejected > 0:
        verdict = "refused, denial of service" if judged else "denial of service"
    else:
        verdict = "refused" if judged else "no effect"
    if case.secoc and not judged:
        verdict += " (not secured)"
    passed: bool | None = None
    if judged:
        passed = run.attacker_accepted == 0 and run.stopped
    return {**case.as_dict(), "passed": passed, "verdict": verdict, "metrics": m}


def run_attack_case(
    case: AttackCase, criteria: Criteria, log_path: str | None = None
) -> dict[str, Any]:
    """Run and judge one case (a picklable top-level function)."""
    return judge(case, run_attack(case, log_path), criteria)


def summary(rows: Sequence[dict[str, Any]]) -> str:
    """The attack table: one line per case, then the SecOC verdict count."""
    width = max([len("case"), *(len(r["key"]) for r in rows)])
    head = (
        f"{'case':{width}} {'verdict':27} {'forged ok':>9} {'sent':>5} {'dist/lim':>8} "
        f"{'lock s':>7} {'FAULT %':>7}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        m = r["metrics"]
        lines.append(
            f"{r['key']:{width}} {r['verdict']:27} {m['forged_accepted']:9d} "
            f"{m['attacker_sent']:5d} {m['distance_ratio']:8.3f} {m['lock_s']:7.3f} "
            f"{100 * m['fault_share']:7.1f}"
        )
    judged = [r for r in rows if r["passed"] is not None]
    if judged:
        n_pass = sum(bool(r["passed"]) for r in judged)
        lines.append(f"{n_pass}/{len(judged)} SecOC cases refused every attacker frame")
    lines.append("E2E-only cases are not judged: they show what each attack does without SecOC")
    return "\n".join(lines)


def replace_attack(case: AttackCase, **changes: Any) -> AttackCase:
    """``case`` with its attack's fields changed (tests)."""
    return dataclasses.replace(case, attack=dataclasses.replace(case.attack, **changes))
