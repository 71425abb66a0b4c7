"""What a 4-bit alive counter can and cannot tell, without authentication (both nodes).

The rule (AUTOSAR E2E Profile 1, as :mod:`ecu.supervision` and the plant implement it): the
receiver keeps a reference counter, the counter of the last frame that passed CRC and range,
whatever its counter verdict; ``delta = (received - reference) mod 15``; 0 is a repeated frame
(dropped, not an error), 1..3 accepted (2 and 3: one or two frames lost), 4..14 a counter error
(dropped, an error, and the reference resyncs to it).

A *replay at age a* is the genuine frame sent ``a`` frames before the latest genuine one, sent
again right after it (age 0: a duplicate of the latest). Its delta is ``(-a) mod 15``, so

- ``a mod 15 == 0`` (0, 15, 30...): repeated, dropped; the next genuine frame is accepted;
- ``a mod 15 in {12, 13, 14}`` (12-14, 27-29...): **accepted**: the receiver takes the stale
  values (the ECU steps its controller on them) and the next genuine frame, at delta
  ``(a + 1) mod 15`` from the replayed counter, is a counter error (ages 12, 13) or a
  repeated frame (age 14);
- any other age: a counter error; the resync makes the next genuine frame's delta
  ``(a + 1) mod 15``: accepted for ages 1 and 2 (as frames lost), a second counter error for
  ages 3-11. Two such replays within the ECU's error window (10 frames) are three errors:
  the message fails and the ECU goes to FAULT (a denial of service, not a takeover).

Both nodes tell a repeat from a conflict: a frame at delta 0 whose bytes differ from those of the
frame that set the reference is no duplicate but a second sender (a *conflict*: dropped, and an
error at the ECU, the end of the held command's control at the plant). So the repeated
verdicts above are conflicts unless the bytes are the same
(the duplicate at age 0): a replay at age 15 or 30, and the genuine frame after an accepted
replay at age 14. The plant judges alike.

A *race-ahead* frame carries the counter the real sender will use next and arrives just before
it: delta 1, accepted; the genuine frame is then delta 0 with other bytes, a conflict. At the
plant no command controls for five command periods from then (the driver's pressure): repeated
every period, the attacker's first command alone set the brake, for the 0.1 ms to the genuine
one. At the ECU the third conflict in its error window fails the message and the ECU goes to
FAULT, handing the brake back to the driver (a denial of service, not a takeover; the attacker's
values steered two control steps).

No counter rule can do better with 4 bits: only authentication (a MAC over a freshness value
the attacker cannot predict) tells a genuine frame from a replayed or forged one.
"""

from __future__ import annotations

import random

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.node import EcuNode
from ecu.status import EcuState
from ecu.supervision import Reason
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.node import PlantNode
from tests.helpers.fuzz_frames import GenuineSender, e2e_protect, forged_frame
from tests.helpers.rx_reference import (
    MessageRules,
    brake_demand_rules,
    pressure_cmd_rules,
    wheel_speed_rules,
)
from tests.nodes.fuzz_harness import RecordingController

CODEC = Codec()
MS = 1_000_000
MODULUS = 15
MAX_DELTA = 3
WARMUP_FRAMES = 64  # periods: 32 BRAKE_DEMAND frames, enough for age 30
AGES = range(0, 31)


def verdict(delta: int) -> str | None:
    """The counter verdict of a delta: None (accepted), "repeated" or "counter"."""
    if delta == 0:
        return "repeated"
    return None if delta <= MAX_DELTA else "counter"


def replay_verdicts(age: int) -> tuple[str | None, str | None]:
    """(the replay, the genuine frame after it) for a replay at ``age`` (module docstring)."""
    return verdict(-age % MODULUS), verdict((age + 1) % MODULUS)


def ecu_replay_verdicts(age: int) -> tuple[str | None, str | None]:
    """:func:`replay_verdicts` as the nodes judge: a repeat is a conflict unless its bytes are
    those of the frame that set the reference (only the replay at age 0 is: a duplicate)."""
    replay, after = replay_verdicts(age)
    return (
        "conflict" if replay == "repeated" and age != 0 else replay,
        "conflict" if after == "repeated" else after,
    )


def test_the_stated_rule_in_a_table() -> None:
    # The closed form above, spelled out for the ages the docstring names.
    accepted = [a for a in AGES if replay_verdicts(a)[0] is None]
    repeated = [a for a in AGES if replay_verdicts(a)[0] == "repeated"]
    assert accepted == [12, 13, 14, 27, 28, 29]
    assert repeated == [0, 15, 30]
    after_accepted = {a: replay_verdicts(a)[1] for a in (12, 13, 14)}
    assert after_accepted == {12: "counter", 13: "counter", 14: "repeated"}
    assert [a for a in range(1, 12) if replay_verdicts(a)[1] is None] == [1, 2]


def _raws(rules: MessageRules, value_raw: int) -> dict[str, int]:
    """Valid values with the message's main signal at ``value_raw`` (to recognise a frame)."""
    raws = {f.name: 1 if f.name in rules.validity else 0 for f in rules.signals}
    main = {"WHEEL_SPEED": "WheelSpeed", "BRAKE_DEMAND": "DriverPressure"}
    raws[main.get(rules.name, "PressureCmd")] = value_raw
    if "PedalPressed" in raws:
        raws["PedalPressed"] = 1
    return raws


class _EcuBench:
    """An ECU fed genuine WHEEL_SPEED (10 ms) and BRAKE_DEMAND (20 ms) with numbered values."""

    def __init__(self) -> None:
        self.recorder = RecordingController()
        self.ecu = EcuNode(codec=CODEC, controller=self.recorder)
        self.ws = GenuineSender(wheel_speed_rules())
        self.bd = GenuineSender(brake_demand_rules())
        self.k = 0  # WHEEL_SPEED periods so far
        self.states: set[EcuState] = set()

    def deliver(self, frame: Frame, t_ns: int) -> list[Frame]:
        while (deadline := self.ecu.next_deadline_ns()) <= t_ns:
            self.ecu.on_tick(deadline)
            self.states.add(self.ecu.state)
        out = self.ecu.on_frame(frame, t_ns)
        self.states.add(self.ecu.state)
        return out

    def period(self, skip: GenuineSender | None = None) -> None:
        """One 10 ms period: BRAKE_DEMAND every second one, then WHEEL_SPEED."""
        t = self.k * 10 * MS
        if self.k % 2 == 0 and skip is not self.bd:
            self.deliver(self.bd.send_raws(_raws(self.bd.rules, 1000 + self.k)), t)
        if skip is not self.ws:
            self.deliver(self.ws.send_raws(_raws(self.ws.rules, 1000 + self.k)), t)
        self.k += 1

    def count(self, name: str, reason: Reason) -> int:
        return self.ecu.rejected_by_message[name][reason]


def _delivered_verdict(before: dict[Reason, int], after: dict[Reason, int]) -> str | None:
    changed = [r.value for r in Reason if after[r] != before[r]]
    assert len(changed) <= 1 and all(after[r] - before[r] in (0, 1) for r in Reason)
    return changed[0] if changed else None


@pytest.mark.parametrize("age", AGES)
@pytest.mark.parametrize("name", ["WHEEL_SPEED", "BRAKE_DEMAND"])
def test_ecu_replay_at_every_age(name: str, age: int) -> None:
    bench = _EcuBench()
    for _ in range(WARMUP_FRAMES):
        bench.period()
    sender = bench.ws if name == "WHEEL_SPEED" else bench.bd
    stale = sender.history[-1 - age]
    stale_raw = CODEC.decode(stale).signals
    expect_replay, expect_next = ecu_replay_verdicts(age)
    before = bench.ecu.rejected_by_message[name]
    out = bench.deliver(stale, bench.k * 10 * MS - 5 * MS)
    assert _delivered_verdict(before, bench.ecu.rejected_by_message[name]) == expect_replay
    if name == "WHEEL_SPEED":
        # An accepted stale WHEEL_SPEED steps the controller on the stale measurement.
        assert len(out) == (1 if expect_replay is None else 0)
        if expect_replay is None:
            last = bench.recorder.last
            assert last is not None and last.wheel_speed_rad_s == stale_raw["WheelSpeed"]
    # The next genuine frame of that message, in the next period (whose WHEEL_SPEED step
    # shows what the ECU holds): the new value if accepted, else the stale one if the replay
    # was accepted, else the genuine value before the replay.
    signal = "WheelSpeed" if name == "WHEEL_SPEED" else "DriverPressure"
    previous = CODEC.decode(sender.history[-1]).signals[signal]
    assert bench.k % 2 == 0  # the next period sends both messages
    before = bench.ecu.rejected_by_message[name]
    bench.period()
    assert _delivered_verdict(before, bench.ecu.rejected_by_message[name]) == expect_next
    new = CODEC.decode(sender.history[-1]).signals[signal]
    held = new if expect_next is None else stale_raw[signal] if expect_replay is None else previous
    last = bench.recorder.last
    assert last is not None
    assert (last.wheel_speed_rad_s if name == "WHEEL_SPEED" else last.driver_pressure_bar) == held
    # Then the sender is back in sequence: accepted, and the values are the genuine ones.
    for _ in range(4):
        bench.period()
    last = bench.recorder.last
    assert last is not None and last.wheel_speed_rad_s == pytest.approx((1000 + bench.k - 1) * 0.01)
    # One replay is at most two errors: never a FAULT.
    assert EcuState.FAULT not in bench.states


@pytest.mark.parametrize("age", [a for a in range(3, 12)])
def test_two_stale_replays_within_the_window_fault_the_ecu(age: int) -> None:
    bench = _EcuBench()
    for _ in range(WARMUP_FRAMES):
        bench.period()
    for _ in range(2):
        bench.deliver(bench.ws.history[-1 - age], bench.k * 10 * MS - 5 * MS)
        bench.period()
    # Replay, genuine (both counter errors), replay: the third error in ten frames.
    assert bench.count("WHEEL_SPEED", Reason.COUNTER) == 4
    assert EcuState.FAULT in bench.states


def test_ecu_race_ahead_is_a_conflict_that_faults_the_message() -> None:
    bench = _EcuBench()
    for _ in range(WARMUP_FRAMES):
        bench.period()
    rng = random.Random("race")
    periods = 50
    max_errors = bench.ecu.config.max_errors_in_window
    faulted_at = None
    for i in range(periods):
        t = bench.k * 10 * MS
        forged = forged_frame(rng, bench.ws.rules, bench.ws.counter, e2e_protect, invalid_p=0.0)
        if bench.k % 2 == 0:
            bench.deliver(bench.bd.send_raws(_raws(bench.bd.rules, 1000 + bench.k)), t)
        bench.deliver(forged, t - 100_000)  # accepted: delta 1
        bench.deliver(bench.ws.send_raws(_raws(bench.ws.rules, 7)), t)  # delta 0, other bytes
        if faulted_at is None and bench.ecu.state is EcuState.FAULT:
            faulted_at = i
        bench.k += 1
    counts = bench.ecu.rejected_by_message["WHEEL_SPEED"]
    assert counts[Reason.CONFLICT] == periods  # every genuine frame: a second sender's mark
    assert counts[Reason.REPEATED] == 0 and sum(counts.values()) == periods
    # The (max_errors + 1)-th conflict in the window fails the message: FAULT, not a takeover.
    assert faulted_at == max_errors
    assert bench.ecu.state is EcuState.FAULT


def _plant() -> PlantNode:
    config = PlantConfig(initial_speed_m_s=30.0, driver=PanicStop(0.0), max_duration_ns=None)
    return PlantNode(config, codec=CODEC)


@pytest.mark.parametrize("age", AGES)
def test_plant_replay_at_every_age(age: int) -> None:
    plant, sender = _plant(), GenuineSender(pressure_cmd_rules())
    t = 0
    for k in range(WARMUP_FRAMES):
        t = k * 10 * MS
        plant.on_frame(sender.send_raws(_raws(sender.rules, 100 + k)), t)
    expect_replay, expect_next = ecu_replay_verdicts(age)  # (the plant's rule is the ECU's)
    stale = sender.history[-1 - age]
    before = dict(plant.rejected)
    plant.on_frame(stale, t + 5 * MS)
    changed = [r for r in before if plant.rejected[r] != before[r]]
    assert changed == ([] if expect_replay is None else [expect_replay])
    want = CODEC.decode(stale if expect_replay is None else sender.history[-1]).signals
    assert plant.commanded_pressure_bar == want["PressureCmd"]
    before = dict(plant.rejected)
    genuine = sender.send_raws(_raws(sender.rules, 999))
    plant.on_frame(genuine, t + 10 * MS)
    changed = [r for r in before if plant.rejected[r] != before[r]]
    assert changed == ([] if expect_next is None else [expect_next])
    held = genuine if expect_next is None else stale if expect_replay is None else None
    if held is not None:
        assert plant.commanded_pressure_bar == CODEC.decode(held).signals["PressureCmd"]
    else:
        assert plant.commanded_pressure_bar == want["PressureCmd"]


def test_plant_race_ahead_is_a_conflict_that_hands_the_brake_back() -> None:
    plant, sender = _plant(), GenuineSender(pressure_cmd_rules())
    rng = random.Random("race-plant")
    for k in range(100):
        t = k * 10 * MS
        forged = forged_frame(rng, sender.rules, sender.counter, e2e_protect)
        plant.on_frame(forged, t - 100_000)
        plant.on_frame(sender.send_raws(_raws(sender.rules, 100)), t)
        # The forged command taken (it came first), then the genuine one on its counter: a
        # conflict, so neither holds the hydraulics: the driver's pressure until the next.
        assert plant.commanded_pressure_bar == CODEC.decode(forged).signals["PressureCmd"]
        assert not plant.ecu_controls(t + 1)
    assert plant.rejected == {**dict.fromkeys(plant.rejected, 0), "conflict": 100}
    assert plant.commands_accepted == 100


def test_a_counter_of_15_with_a_correct_crc_is_a_crc_rejection_at_both_nodes() -> None:
    # Profile 1 counts 0..14: the E2E check refuses 15 whatever the CRC says.
    ecu = EcuNode(codec=CODEC, controller=RecordingController())
    plant = _plant()
    for rules, node in ((wheel_speed_rules(), ecu), (pressure_cmd_rules(), plant)):
        data = bytearray(rules.length)
        data[1] = 0x0F
        e2e_protect(rules, data)
        node.on_frame(Frame(rules.frame_id, bytes(data)), 0)
    assert ecu.rejected == {**dict.fromkeys(Reason, 0), Reason.CRC: 1}
    assert plant.rejected == {**dict.fromkeys(plant.rejected, 0), "crc": 1}
