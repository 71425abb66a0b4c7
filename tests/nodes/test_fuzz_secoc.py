"""Fuzz and property tests of both nodes' receive supervision with SecOC on.

The same harness as ``test_fuzz`` (:mod:`tests.nodes.fuzz_harness`), with both nodes
built with a :class:`dbc.secoc.SecOcContext` (a key per test) and the reference
(:mod:`tests.helpers.rx_reference`) modelling SecOC from the documented rules with the same
key. The genuine senders secure their frames with :class:`dbc.secoc.FreshnessTransmitter`;
the attacker has the DBC and not the key (:mod:`tests.helpers.fuzz_frames`): random payloads
with a correct CRC, forged frames at every counter delta 0..14 with the genuine values
changed, bad-MAC frames, replays of genuine secured frames at every age 0..300, race-ahead
frames, and a garbage flood on the secured messages.

Asserted frame by frame, on top of what ``test_fuzz`` asserts: every rejection counted by
reason, ``auth`` included (``ECU_STATUS.AuthFailures`` saturating at 255); no attacker frame
of a secured message accepted (the reference rejects it, the node's freshness receiver, the
plant's accepted count and commanded pressure do not move); every genuine secured frame
authenticated; the node's freshness state equal to the reference's; the ECU's own commands
authentic, their freshness stepping by one. Per chunk: garbage never fails ``BRAKE_DEMAND``
(its window takes no CRC, length or auth rejection), while ``WHEEL_SPEED``, not secured,
keeps its error window and does fail by it.

Not in the random traffic: a genuine freshness jump of more than the 256 values an 8-bit
truncated value bridges (the generator keeps restart margins below it); the refusal of such
a jump before the timeout and the resynchronisation after it are a test of their own here.
The tests at the end run the harness against deliberately wrong nodes and a wrong reference.
"""

from __future__ import annotations

import dataclasses
import random
from collections.abc import Callable, Iterator

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import FreshnessReceiver, SecOcContext, SecOcSpec, authenticator
from ecu.node import EcuNode
from ecu.supervision import Reason
from plant.node import PlantNode
from tests.helpers.fuzz_frames import (
    MAX_SECOC_REPLAY_AGE,
    SECOC_ATTACK_KINDS,
    SECOC_PHASES,
    GenuineSender,
    Traffic,
    attack_frame,
    e2e_protect,
)
from tests.helpers.rx_reference import (
    AUTH,
    RESYNC,
    RESYNC_ATTEMPTS,
    RESYNC_WINDOW_NS,
    EcuReference,
    FreshnessReference,
    PlantReference,
    cmac_truncated,
    pressure_cmd_rules,
    rebuilt_freshness,
)
from tests.nodes.fuzz_harness import (
    AUTH_MAX,
    MUTATION_FRAMES,
    STATUS_ID,
    RecordingController,
    drive_ecu,
    ecu_run,
    ecu_senders,
    fuzz_plant_config,
    key_for,
    plant_run,
    transmitter,
)

CODEC = Codec()
MS = 1_000_000

# 5 x 50,000 to the ECU, 2 x 50,000 to the plant: 350,000 frames with SecOC on (a chunk
# takes 2-3 s on an idle core).
ECU_CHUNKS = 5
ECU_CHUNK_FRAMES = 50_000
PLANT_CHUNKS = 2
PLANT_CHUNK_FRAMES = 50_000


def _secured_ecu(seed: int) -> tuple[bytes, EcuNode, EcuReference]:
    """A SecOC key of ``seed``, an ECU secured with it (recording its controller's inputs) and
    the reference receiver with the same key."""
    key = key_for(seed)
    ecu = EcuNode(codec=CODEC, controller=RecordingController(), secoc=SecOcContext(key))
    return key, ecu, EcuReference.default(key=key)


def _assert_secoc_traffic_covered(traffic: Traffic) -> None:
    assert set(traffic.kinds) == {*SECOC_ATTACK_KINDS, "genuine", "race"}, traffic.kinds
    # Every replay age 0..300 (0: a duplicate of the latest frame).
    assert traffic.replay_ages >= set(range(MAX_SECOC_REPLAY_AGE + 1))
    assert traffic.forged_deltas == set(range(15)), traffic.forged_deltas
    assert set(traffic.phases) == {phase.name for phase, _ in SECOC_PHASES}


def test_the_reference_reads_the_documented_resync_attempts() -> None:
    # The reference states the dbc.secoc docstring's number itself; the code's must agree.
    from dbc import secoc

    assert secoc.RESYNC_ATTEMPTS == RESYNC_ATTEMPTS == 64
    assert secoc.RESYNC_WINDOW_NS == RESYNC_WINDOW_NS == 100 * MS


@pytest.mark.parametrize("chunk", range(ECU_CHUNKS))
def test_ecu_with_secoc_matches_the_reference_frame_by_frame(chunk: int) -> None:
    ecu, ref, tally, traffic = ecu_run(
        3000 + chunk, ECU_CHUNK_FRAMES, secoc=True, stalls=chunk == 1
    )
    assert tally.frames >= ECU_CHUNK_FRAMES
    _assert_secoc_traffic_covered(traffic)
    ws, bd = ref.ws, ref.bd
    # The reasons at BRAKE_DEMAND, auth included: a genuine sender's restart makes the counter
    # errors (and, when its counter lands on the last one, a repeat); range: the faulty
    # sender's authentic frames only (an attacker's out-of-range frame is unauthentic, and
    # that is checked first); resync: forged frames while unsynchronised, the budget spent.
    reasons = {r for r, n in bd.counts.items() if n > 0}
    _assert_secured_reasons(reasons)
    assert ws.counts[AUTH] == 0
    # Garbage never failed BRAKE_DEMAND: its only failures are timeouts (silent sender).
    assert bd.failures_by_window == 0 and bd.failures_by_timeout > 0
    # WHEEL_SPEED, not secured, keeps its error window.
    assert ws.failures_by_window > 0 and ws.recoveries > 0
    assert tally.states == {"INIT", "HEALTHY", "FAULT"}
    # The attacker's frames were many, none was accepted; the genuine ones all were.
    assert tally.attacks_refused > 5000 and tally.genuine_secured > 1000
    assert ref.auth_total() > AUTH_MAX  # AuthFailures saturated on ECU_STATUS
    assert tally.command_auth is not None and tally.command_auth.checked > 1000
    unauthentic = ecu.rejected[Reason.AUTH] + ecu.rejected[Reason.RESYNC]
    assert unauthentic == ecu.auth_failures == ref.auth_total()
    assert ecu.rejected_total == ref.rejected_total()


def _assert_secured_reasons(reasons: set[str]) -> None:
    """The rejections of a secured message under the fuzz: every kind, besides the repeats,
    conflicts (a genuine frame on a counter already seen) and resyncs (the frames while
    unsynchronised, within the budget's refill after a search) that a chunk may not meet."""
    assert reasons - {"repeated", "conflict", RESYNC} == {
        "crc",
        "length",
        "range",
        "counter",
        AUTH,
    }, reasons


@pytest.mark.parametrize("chunk", range(PLANT_CHUNKS))
def test_plant_with_secoc_matches_the_reference_frame_by_frame(chunk: int) -> None:
    plant, ref, tally, traffic = plant_run(4000 + chunk, PLANT_CHUNK_FRAMES, secoc=True)
    assert tally.frames >= PLANT_CHUNK_FRAMES
    _assert_secoc_traffic_covered(traffic)
    reasons = {r for r, n in ref.counts.items() if n > 0}
    _assert_secured_reasons(reasons)
    assert plant.rejected == {**dict.fromkeys(plant.rejected, 0), **ref.counts}
    assert tally.attacks_refused > 5000 and tally.genuine_secured > 5000
    assert plant.commands_accepted == ref.accepted > 5000


FLOOD_KINDS = ("random_e2e", "bad_crc", "length", "bad_mac", "forged", "range", "replay")


def _flooded_demand(
    seed: int, key: bytes, per_period: int, traffic: Traffic
) -> Iterator[tuple[int, Frame]]:
    """Genuine WHEEL_SPEED (10 ms) and secured BRAKE_DEMAND (20 ms) on time, never lost, and
    ``per_period`` garbage BRAKE_DEMAND frames between each pair of WHEEL_SPEED periods."""
    rng = random.Random(f"flood:{seed}")
    ws, bd = ecu_senders(key, range_p=0.0)
    for k in range(1500):
        t = k * 10 * MS
        if k % 2 == 0:
            frame = bd.send(rng)
            traffic.count("genuine")
            traffic.freshness = bd.freshness
            yield t, frame
        frame = ws.send(rng)
        traffic.count("genuine")
        yield t, frame
        for j in range(per_period if k > 10 else 0):
            kind = FLOOD_KINDS[(k + j) % len(FLOOD_KINDS)]
            garbage, _ = attack_frame(rng, kind, bd, e2e_protect, traffic)
            traffic.count(kind)
            yield t + (j + 1) * 10 * MS // (per_period + 1), garbage


def test_a_garbage_flood_on_brake_demand_never_faults_an_ecu_with_secoc() -> None:
    # 8 garbage frames per 10 ms (800 per second, about 30 times what kept an E2E-only ECU in
    # FAULT) on BRAKE_DEMAND: every genuine frame is accepted, the ECU never leaves
    # STANDBY/ACTIVE once initialised; without SecOC the same traffic faults it.
    key, ecu, ref = _secured_ecu(12)
    traffic = Traffic()
    tally = drive_ecu(ecu, ref, _flooded_demand(12, key, 8, traffic), labels=traffic)
    assert tally.states == {"INIT", "HEALTHY"} and tally.fault_entries == 0
    assert tally.genuine_secured == 750 and tally.attacks_refused == ref.bd.counts[AUTH] + sum(
        ref.bd.counts[r] for r in ("crc", "length")
    )
    assert ref.bd.counts[AUTH] > 5000 and ecu.auth_failures == ref.auth_total()
    plain = EcuNode(codec=CODEC, controller=RecordingController())
    plain_tally = drive_ecu(plain, EcuReference.default(), _flooded_demand(12, key, 8, Traffic()))
    assert "FAULT" in plain_tally.states


# ---------------------------------------------------------------------------------------------
# A freshness jump beyond 8 bits: refused until the timeout, then resynchronised


def _command(sender: GenuineSender, pressure_raw: int) -> Frame:
    return sender.send_raws({"PressureCmd": pressure_raw, "AbsActive": 1, "PressureCmdInvalid": 0})


def test_a_jump_beyond_8_bits_is_refused_until_the_timeout_then_bridged() -> None:
    # Commands every 10 ms; at k = 50 the ECU restarts 1000 freshness values ahead (a stored
    # value with a margin) and resumes at once. The plant's reconstruction cannot bridge the
    # jump: refused (auth) until its command timeout (40 ms after the last accepted command,
    # k = 49); a frame then re-arms the resynchronisation and the extra upper parts bridge it.
    # The replay delivered first at the timeout takes that search: the frames after it get a
    # probe each (refused: resync) until the budget is whole again, 100 ms later (k = 63).
    key = key_for(77)
    plant = PlantNode(fuzz_plant_config(), codec=CODEC, secoc=SecOcContext(key))
    ref = PlantReference(key=key)
    sender = GenuineSender(pressure_cmd_rules(), tx=transmitter("BRAKE_PRESSURE_CMD", key))
    events: list[tuple[str, int, Frame]] = []
    for k in range(80):
        t = k * 10 * MS
        if k == 50:
            sender.restart(1000)
        if k == 53:
            # At the timeout, before the genuine frame: a replay of an accepted frame (refused,
            # synchronised or not) and one of the refused k = 51 (accepted: it is above the
            # latest accepted value, and freshness only orders values; 20 ms old).
            events.append(("replay", t, sender.history[-40]))
            events.append(("refused-replay", t, sender.history[-2]))
        events.append(("genuine", t, _command(sender, 100 + k)))
    events.append(("replay", 80 * 10 * MS, sender.history[-60]))
    assert plant.secoc is not None and ref.secoc is not None
    rx = plant.secoc.receivers["BRAKE_PRESSURE_CMD"]
    verdicts: list[tuple[str, str | None]] = []
    for label, t, frame in events:
        before = dict(plant.rejected)
        plant.on_frame(frame, t)
        changed = [r for r in before if plant.rejected[r] != before[r]]
        want = ref.receive(frame.data, t)
        assert changed == ([] if want is None else [want]), (label, t)
        assert rx.latest == ref.secoc.latest
        verdicts.append((label, want))
    genuine = [r for label, r in verdicts if label == "genuine"]
    assert genuine[50:53] == [AUTH] * 3  # k = 50, 51, 52: before the timeout
    assert [r for label, r in verdicts if label == "replay"] == [AUTH, AUTH]
    # The refused k = 51, delivered late, had its probe only (a probe that hit would take it:
    # its counter 1 after the last accepted 4, a counter error).
    assert [r for label, r in verdicts if label == "refused-replay"] in (["counter"], [RESYNC])
    # Bridged at the latest once the budget is whole (k = 63, 100 ms after the search); the
    # frames before, probed only, refused unless a probe hit; every frame after it valid.
    bridged = next(k for k in range(53, 80) if genuine[k] != RESYNC)
    assert bridged <= 53 + RESYNC_WINDOW_NS // (10 * MS), genuine[53:]
    assert genuine[bridged] in ("counter", None) and all(r is None for r in genuine[bridged + 1 :])
    assert plant.commanded_pressure_bar == pytest.approx((100 + 79) * 0.01)


def test_a_jump_beyond_8_bits_at_the_ecu_is_bridged_after_the_timeout() -> None:
    # The same at the ECU's BRAKE_DEMAND (20 ms, timeout 80 ms), WHEEL_SPEED on time: FAULT by
    # the BRAKE_DEMAND timeout, then recovery once its frames are bridged; node and reference
    # agree on every frame (the harness; the genuine frames refused are the documented jump).
    key, ecu, ref = _secured_ecu(78)
    ws, bd = ecu_senders(key, range_p=0.0)
    rng = random.Random("jump")
    verdicts: list[str | None] = []
    for k in range(300):
        t = k * 10 * MS
        while (deadline := ecu.next_deadline_ns()) <= t:
            ref.advance(deadline)
            ecu.on_tick(deadline)
        frames = [ws.send(rng)]
        if k % 2 == 0:
            if k == 100:
                bd.restart(5000)
            frames.insert(0, bd.send(rng))
        for frame in frames:
            message = ref.message_of(frame)
            assert message is not None
            ref.advance(t)
            want = message.receive(frame.data, t)
            ecu.on_frame(frame, t)
            assert [tuple(c.values()) for c in ecu.rejected_by_message.values()] == [
                tuple(m.counts.get(r.value, 0) for r in Reason) for m in (ref.ws, ref.bd)
            ]
            assert (ecu.state.name == "FAULT") == (ref.state() == "FAULT"), (k, ecu.state)
            if message is ref.bd:
                verdicts.append(want)
    # BRAKE_DEMAND k = 100, 102, 104 refused (the last accepted at k = 98, 980 ms: timed out
    # at 1060 ms); k = 106 at the timeout bridged (its counter restarted: a counter error),
    # every one after it valid.
    assert verdicts[50:53] == [AUTH] * 3 and verdicts[53] == "counter"
    assert all(v is None for v in verdicts[54:])
    assert ref.bd.failures_by_timeout == 1 and ref.bd.recoveries == 1
    assert ecu.state.name == "STANDBY"


def test_a_timeout_is_registered_before_a_garbage_frame_that_arrives_after_it() -> None:
    # BRAKE_DEMAND times out (FAULT), resumes for two frames (recovering: 5 are needed), then
    # stops again; its second timeout is not a deadline of the ECU (it is already failed by a
    # timeout), so the first event after it may be a garbage BRAKE_DEMAND. Time comes first
    # (as for a frame that decodes): the timeout is registered at that instant with the
    # rejections since the last valid frame, none, and the garbage after it, an integrity
    # rejection on a hostile bus, is counted only: the status reports a timeout, no CRC fault.
    key, ecu, ref = _secured_ecu(13)
    ws, bd = ecu_senders(key, range_p=0.0)
    rng = random.Random("timeout-first")
    bd_times = [k * 20 * MS for k in range(10)] + [310 * MS, 330 * MS]
    last_bd = bd_times[-1]
    garbage_at = last_bd + 4 * 20 * MS + MS // 2  # 0.5 ms after the second timeout, no tick
    events: list[tuple[int, Frame]] = [(t, bd.send(rng)) for t in bd_times]
    events += [(k * 10 * MS + 5 * MS, ws.send(rng)) for k in range(60)]
    latest = bd.history[-1].data
    events.append((garbage_at, Frame(bd.rules.frame_id, bytes([latest[0] ^ 0xFF]) + latest[1:])))
    events.sort(key=lambda e: e[0])
    statuses = []
    for t, frame in events:
        while (deadline := ecu.next_deadline_ns()) <= t:
            ref.advance(deadline)
            statuses += [f for f in ecu.on_tick(deadline) if f.arbitration_id == STATUS_ID]
        message = ref.message_of(frame)
        assert message is not None
        ref.advance(t)
        message.receive(frame.data, t)
        ecu.on_frame(frame, t)
        assert ecu.faults(t) == ref.fault_bits(), (t, ecu.faults(t), ref.fault_bits())
    assert ref.bd.counts["crc"] == 1 and ref.bd.failures_by_timeout == 1
    assert ecu.faults(garbage_at) == {"FaultRxTimeout"}
    assert CODEC.decode(statuses[-1]).signals["FaultCrc"] == 0


# ---------------------------------------------------------------------------------------------
# The harness fails wrong nodes and a wrong reference (the SecOC assertions can fail)


class _ReplayTolerantReceiver(FreshnessReceiver):
    """A wrong receiver: also accepts a MAC that matches one of the last 2 upper parts below
    the rebuilt value (a replay of a frame up to 512 values old)."""

    __slots__ = ("_key",)

    def __init__(self, spec: SecOcSpec, key: bytes) -> None:
        super().__init__(spec, key)
        self._key = key

    def verify(self, data: bytes, now_ns: int) -> int | None:
        value = super().verify(data, now_ns)
        if value is not None:
            return value
        step = 1 << self.spec.freshness_bits
        truncated = data[self.spec.authentic_length]
        rebuilt = (self.latest // step + 1) * step + truncated
        for candidate in (rebuilt - step, rebuilt - 2 * step):
            if candidate > 0 and self._matches(data, candidate):
                return candidate
        return None

    def _matches(self, data: bytes, freshness: int) -> bool:
        spec = self.spec
        mac = data[spec.mac_offset : spec.mac_offset + spec.mac_bytes]
        return authenticator(spec, self._key, data, freshness) == mac


def _context_with(receiver_type: type[FreshnessReceiver], name: str, key: bytes) -> SecOcContext:
    context = SecOcContext(key)
    spec = CODEC.secoc_spec(name)
    assert spec is not None
    context.receivers[name] = receiver_type(spec, key)
    return context


class _CommitFirstReceiver(FreshnessReceiver):
    """A wrong receiver: commits the rebuilt freshness value before the MAC is checked."""

    def accept(self, data: bytes, now_ns: int) -> bool:
        spec = self.spec
        truncated = data[spec.authentic_length]
        step = 1 << spec.freshness_bits
        low = self.latest % step
        rebuilt = (self.latest // step + (0 if truncated > low else 1)) * step + truncated
        ok = super().accept(data, now_ns)
        if not ok:
            self.latest = max(self.latest, rebuilt)
        return ok


@pytest.mark.parametrize("receiver_type", [_ReplayTolerantReceiver, _CommitFirstReceiver])
@pytest.mark.parametrize(
    ("message", "seed", "run"),
    [("BRAKE_DEMAND", 7, ecu_run), ("BRAKE_PRESSURE_CMD", 8, plant_run)],
    ids=["ecu", "plant"],
)
def test_the_harness_fails_a_node_with_a_wrong_freshness_check(
    receiver_type: type[FreshnessReceiver],
    message: str,
    seed: int,
    run: Callable[..., object],
) -> None:
    # The node that receives ``message`` checks its freshness with the wrong receiver.
    context = _context_with(receiver_type, message, key_for(seed))
    with pytest.raises(AssertionError, match=r"freshness|attacker|genuine|counts"):
        run(seed, MUTATION_FRAMES, secoc=True, context=context)


class _AuthAsCrcEcu(EcuNode):
    """A wrong ECU: counts an authentication failure as a CRC error."""

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        out = super().on_frame(frame, now_ns)
        for sup in self._rx.values():
            if sup.rejected[Reason.AUTH]:
                sup.rejected[Reason.CRC] += sup.rejected[Reason.AUTH]
                sup.rejected[Reason.AUTH] = 0
        return out


class _AuthAsCrcPlant(PlantNode):
    """A wrong plant: counts an authentication failure as a CRC error."""

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        out = super().on_frame(frame, now_ns)
        self.rejected["crc"] += self.rejected["auth"]
        self.rejected["auth"] = 0
        return out


def test_the_harness_fails_an_ecu_that_counts_auth_as_crc() -> None:
    with pytest.raises(AssertionError, match="ECU counts"):
        ecu_run(9, MUTATION_FRAMES, secoc=True, ecu_type=_AuthAsCrcEcu)


def test_the_harness_fails_a_plant_that_counts_auth_as_crc() -> None:
    with pytest.raises(AssertionError, match="plant counts"):
        plant_run(9, MUTATION_FRAMES, secoc=True, plant_type=_AuthAsCrcPlant)


class _GarbageQualifiesEcu(EcuNode):
    """A wrong ECU: BRAKE_DEMAND's CRC, length and auth rejections take window slots although
    SecOC is on (garbage can switch ABS off again)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        sup = self._rx["BRAKE_DEMAND"]
        sup.config = dataclasses.replace(sup.config, integrity_errors_qualify=True)


def test_the_harness_fails_an_ecu_whose_garbage_fills_the_secured_window() -> None:
    # BRAKE_DEMAND fails where the reference's does not: the state or the FAULT command differs.
    with pytest.raises(AssertionError, match=r"reference|FAULT command"):
        ecu_run(10, MUTATION_FRAMES, secoc=True, ecu_type=_GarbageQualifiesEcu)


class _ReplayTolerantReference(FreshnessReference):
    """A wrong reference: also takes a MAC that matches the previous upper part (a replay of
    up to 256 values back), and commits nothing for it."""

    def accept(self, data: bytes, now_ns: int) -> bool:
        if super().accept(data, now_ns):
            return True
        rules = self.rules
        step = 1 << rules.freshness_bits
        older = rebuilt_freshness(self.latest, data[rules.authentic_length], 8) - step
        mac = data[rules.mac_offset : rules.mac_offset + rules.mac_bytes]
        return older > 0 and cmac_truncated(rules, self.keyed, data, older) == mac


def test_the_harness_fails_a_reference_that_accepts_replays() -> None:
    # The attacker assertions do not trust the reference: one that accepts replays (the node
    # is right) is caught, by the label check as soon as it accepts a replayed frame.
    key = key_for(11)
    ref = EcuReference.default(key=key)
    assert ref.bd.secoc is not None
    ref.bd.secoc = _ReplayTolerantReference(ref.bd.secoc.rules, key)
    with pytest.raises(
        AssertionError, match="the reference accepted an attacker's replay frame past"
    ):
        ecu_run(11, MUTATION_FRAMES, secoc=True, ref=ref)
