"""SecOC in the nodes: verified before anything else, forged and replayed frames discarded.

The genuine sender of each secured message is played by a :class:`FreshnessTransmitter` with
the shared key; the attacker has the DBC and the codec, not the key.
"""

from __future__ import annotations

import random

import e2e.p01

from dbc.frame import Frame
from dbc.secoc import FreshnessTransmitter, SecOcContext
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState
from ecu.supervision import Reason
from plant.config import PlantConfig
from plant.node import PlantNode
from tests.nodes.nodekit import CODEC, MS, Recorder, brake_demand, command, wheel_speed

KEY = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")


def sender(name: str, key: bytes = KEY) -> FreshnessTransmitter:
    spec = CODEC.secoc_spec(name)
    assert spec is not None
    return FreshnessTransmitter(spec, key)


def secured(tx: FreshnessTransmitter, frame: Frame) -> Frame:
    out = tx.secure(frame)
    assert out is not None
    return out


def with_mac(frame: Frame, truncated_freshness: int, mac: bytes) -> Frame:
    """A frame whose SecOC fields an attacker chose (bytes 4..7; the CRC stays valid)."""
    data = frame.data[:4] + bytes([truncated_freshness]) + mac
    return Frame(frame.arbitration_id, data, frame.is_extended_id)


def out_of_range_secured(counter: int) -> Frame:
    """BRAKE_DEMAND with a correct CRC over bytes 0..3, DriverPressure raw 0xFFFF (> 250 bar)."""
    data = bytearray(8)
    data[1] = 0x10 | counter  # PedalPressed, counter
    data[2:4] = (0xFFFF).to_bytes(2, "little")
    spec = CODEC.e2e_spec("BRAKE_DEMAND")
    assert spec is not None
    e2e.p01.e2e_p01_protect(data, spec.data_id, length=spec.data_length, increment_counter=False)
    return Frame(CODEC.frame_id("BRAKE_DEMAND"), bytes(data))


class Feed:
    """A genuine plant side for the ECU: WHEEL_SPEED every 10 ms, secured BRAKE_DEMAND every 20."""

    def __init__(self, node: EcuNode, key: bytes = KEY) -> None:
        self.node = node
        self.tx = sender("BRAKE_DEMAND", key)
        self.ws = 0
        self.bd = 0

    def wheel(self, t_ns: int) -> None:
        self.node.on_frame(wheel_speed(self.ws), t_ns)
        self.ws += 1

    def demand(self, t_ns: int, pressure: float = 150.0) -> Frame:
        frame = secured(self.tx, brake_demand(self.bd, pressure))
        self.bd += 1
        self.node.on_frame(frame, t_ns)
        return frame


def secured_ecu(**config: object) -> tuple[EcuNode, Recorder]:
    recorder = Recorder()
    node = EcuNode(EcuConfig(**config), controller=recorder, secoc=SecOcContext(KEY))  # type: ignore[arg-type]
    return node, recorder


def test_ecu_accepts_genuine_and_secures_its_commands() -> None:
    node, _ = secured_ecu()
    feed = Feed(node)
    feed.demand(0)
    feed.wheel(MS)
    node.on_tick(MS)
    assert node.state is EcuState.STANDBY
    out = node.on_frame(wheel_speed(1), 11 * MS)
    (cmd,) = out
    plant_side = SecOcContext(KEY).receiver(CODEC.secoc_spec("BRAKE_PRESSURE_CMD"))  # type: ignore[arg-type]
    assert plant_side.accept(cmd.data, 0) and plant_side.latest == 2  # the second command
    assert node.auth_failures == 0


def test_forged_demand_is_discarded_counted_and_reported() -> None:
    node, _ = secured_ecu()
    feed = Feed(node)
    feed.demand(0, 150.0)
    feed.wheel(MS)
    forged = brake_demand(1, 0.0)  # encoded with the codec, no key: SecOC fields 0
    node.on_frame(forged, 5 * MS)
    node.on_frame(with_mac(brake_demand(1, 0.0), 2, b"\x12\x34\x56"), 6 * MS)
    node.on_frame(out_of_range_secured(1), 7 * MS)  # auth first: not a RANGE rejection
    assert node.rejected[Reason.AUTH] == 3 and node.rejected[Reason.RANGE] == 0
    assert node.auth_failures == 3
    feed.wheel(11 * MS)
    assert node.last_command is not None and node.last_command.pressure_bar == 150.0
    status = next(
        f for f in node.on_tick(100 * MS) if f.arbitration_id == CODEC.frame_id("ECU_STATUS")
    )
    assert CODEC.decode(status).signals["AuthFailures"] == 3


def test_race_ahead_does_not_take_the_counter_reference() -> None:
    node, _ = secured_ecu()
    feed = Feed(node)
    feed.demand(0, 150.0)
    feed.wheel(MS)
    sup = node._rx["BRAKE_DEMAND"]
    before = (sup.last_counter, sup.last_valid_ns)
    # The next counter and the next truncated freshness, a guessed MAC, before the real frame.
    node.on_frame(with_mac(brake_demand(1, 0.0), 2, b"\x00\x00\x00"), 19 * MS)
    assert (sup.last_counter, sup.last_valid_ns) == before
    feed.demand(20 * MS, 140.0)  # the real frame with counter 1
    assert node.rejected[Reason.REPEATED] == 0 and node.rejected[Reason.AUTH] == 1
    assert sup.last_counter == 1 and sup.last_valid_ns == 20 * MS
    assert node._driver_bar == 140.0


def test_replays_at_every_age_are_discarded_by_the_ecu() -> None:
    node, _ = secured_ecu()
    feed = Feed(node)
    sent = [feed.demand(20 * MS * k) for k in range(400)]
    assert node.rejected[Reason.AUTH] == 0
    t = 400 * 20 * MS
    for age in range(1, 301):
        node.on_frame(sent[-age], t)
    assert node.rejected[Reason.AUTH] == 300
    assert sum(n for r, n in node.rejected.items() if r is not Reason.AUTH) == 0


def test_garbage_flood_does_not_fault_an_ecu_fed_on_time() -> None:
    """25 bad-MAC frames/s between genuine frames: no FAULT with SecOC; the same rate of
    bad-CRC frames without SecOC faults the ECU (what SecOC's supervision changes)."""
    rng = random.Random(1)

    def run(secure: bool) -> tuple[set[EcuState], int]:
        node, _ = secured_ecu() if secure else (EcuNode(controller=Recorder()), None)
        feed = Feed(node)
        states = set()
        bd_plain = 0
        for k in range(1000):  # 10 s of 10 ms steps
            t = k * 10 * MS
            feed.wheel(t + MS)
            if k % 2 == 0:
                if secure:
                    feed.demand(t + 2 * MS)
                else:
                    node.on_frame(brake_demand(bd_plain), t + 2 * MS)
                    bd_plain += 1
            if k % 4 == 0:  # 25 per second
                garbage = brake_demand(rng.randrange(15), rng.uniform(0, 250))
                if secure:  # valid CRC, next freshness byte, random MAC
                    garbage = with_mac(garbage, (feed.tx.latest + 1) & 0xFF, rng.randbytes(3))
                else:
                    data = bytearray(garbage.data)
                    data[0] ^= 0xFF  # bad CRC
                    garbage = Frame(garbage.arbitration_id, bytes(data))
                node.on_frame(garbage, t + 5 * MS)
            node.on_tick(t + 9 * MS)
            states.add(node.state)
        return states, node.rejected_total

    states, rejected = run(secure=True)
    assert EcuState.FAULT not in states and rejected == 250
    states, rejected = run(secure=False)
    assert EcuState.FAULT in states and rejected == 250


def test_a_timeout_still_faults_with_secoc() -> None:
    node, _ = secured_ecu()
    feed = Feed(node)
    feed.demand(0)
    for k in range(20):
        feed.wheel(k * 10 * MS)
        # Only forged demands after the first: the genuine sender is silent.
        node.on_frame(brake_demand(k % 15, 0.0), k * 10 * MS + 5 * MS)
    assert node.state is EcuState.FAULT
    assert "FaultRxTimeout" in node.faults(200 * MS)


def test_wrong_key_ecu_faults_by_timeout_not_by_applying() -> None:
    node, recorder = secured_ecu()
    feed = Feed(node, key=bytes(16))
    for k in range(10):
        feed.wheel(k * 10 * MS)
        if k % 2 == 0:
            feed.demand(k * 10 * MS + 2 * MS)
    assert node.state is EcuState.INIT and not recorder.calls  # never got a valid demand
    # Unsynchronised: the first is searched; the next 4 come within the budget's 100 ms refill
    # and are refused after one MAC each. All 5 are authentication failures on ECU_STATUS.
    assert (node.rejected[Reason.AUTH], node.rejected[Reason.RESYNC]) == (1, 4)
    assert node.auth_failures == 5


# ------------------------------------------------------------------ plant
def secured_plant() -> PlantNode:
    return PlantNode(PlantConfig(), secoc=SecOcContext(KEY))


def test_plant_applies_genuine_and_refuses_forged_commands() -> None:
    node = secured_plant()
    ecu = sender("BRAKE_PRESSURE_CMD")
    node.on_frame(secured(ecu, command(0, 150.0)), MS)
    assert node.commanded_pressure_bar == 150.0
    node.on_frame(command(1, 0.0), 2 * MS)  # forged 0 bar, codec-encoded without the key
    node.on_frame(with_mac(command(1, 250.0), 2, b"\xde\xad\xbe"), 3 * MS)  # forged full
    assert node.commanded_pressure_bar == 150.0
    assert node.rejected["auth"] == 2 and node.rejected["repeated"] == 0
    node.on_frame(secured(ecu, command(1, 120.0)), 4 * MS)  # the real next one: accepted
    assert node.commanded_pressure_bar == 120.0 and node.rejected["repeated"] == 0
    assert node.commands_accepted == 2


def test_plant_refuses_replayed_commands() -> None:
    node = secured_plant()
    ecu = sender("BRAKE_PRESSURE_CMD")
    sent = [secured(ecu, command(k, float(k % 200))) for k in range(300)]
    for k, frame in enumerate(sent):
        node.on_frame(frame, (k + 1) * MS)
    held = node.commanded_pressure_bar
    for age in range(1, 301):
        node.on_frame(sent[-age], 400 * MS)
    assert node.commanded_pressure_bar == held
    # By 400 ms the commands have timed out: the receiver searches again, the first replay
    # spends the budget, and the 299 others are refused after one MAC each.
    assert (node.rejected["auth"], node.rejected["resync"]) == (1, 299)
    assert node.commands_accepted == 300


def test_plant_secures_its_demand_and_prepared_ticks_use_each_value_once() -> None:
    node = secured_plant()
    ecu_side = SecOcContext(KEY).receiver(CODEC.secoc_spec("BRAKE_DEMAND"))  # type: ignore[arg-type]
    demand_id = CODEC.frame_id("BRAKE_DEMAND")
    seen = []
    t = 0
    for k in range(30):
        deadline = node.next_deadline_ns()
        assert deadline is not None
        if k % 3 == 0:
            node.prepare(deadline)
        if k % 5 == 0:
            node.prepare(deadline)
            node.on_frame(Frame(0x7FF, b""), deadline - 1)  # drops the preparation
        t = deadline
        for frame in node.on_tick(t):
            if frame.arbitration_id == demand_id:
                assert ecu_side.accept(frame.data, 0)
                seen.append(frame.data[4])
    assert seen == list(range(1, len(seen) + 1)) and len(seen) >= 5


def test_after_a_timeout_the_ecu_resynchronises_to_a_sender_that_ran_on() -> None:
    node, _ = secured_ecu()
    feed = Feed(node)
    feed.demand(0)
    feed.demand(20 * MS)
    # 400 demands lost (8 s) while the sender ran on: more than 8 bits of freshness bridge.
    for _ in range(400):
        assert feed.tx.secure(brake_demand(0)) is not None
    # Before the timeout a jump that far is refused (no attacker can make the ECU accept it).
    early = Feed(node)
    early.tx.latest = feed.tx.latest
    frame = secured(early.tx, brake_demand(2))
    node.on_frame(frame, 30 * MS)
    assert node.rejected[Reason.AUTH] == 1
    # After the timeout the next genuine frame is accepted again.
    feed.bd = 3
    feed.demand(8 * 1000 * MS, 120.0)
    assert node.rejected[Reason.AUTH] == 1
    # Counter 3 after 1 (the refused frame did not move the reference): two lost, accepted.
    assert node._driver_bar == 120.0


def test_after_a_command_timeout_the_plant_resynchronises() -> None:
    node = secured_plant()
    ecu = sender("BRAKE_PRESSURE_CMD")
    node.on_frame(secured(ecu, command(0, 100.0)), MS)
    node.on_frame(secured(ecu, command(1, 100.0)), 2 * MS)
    for _ in range(300):  # lost on the way
        ecu.secure(command(0, 0.0))
    node.on_frame(secured(ecu, command(2, 90.0)), 3 * MS)  # before the timeout: refused
    assert node.rejected["auth"] == 1 and node.commanded_pressure_bar == 100.0
    late = node.command_timeout_ns + 2 * MS
    node.on_frame(secured(ecu, command(3, 80.0)), late)
    assert node.rejected["auth"] == 1
    # Counter 3 after 1 (the refused frame did not move the reference): accepted.
    assert node.commands_accepted == 3 and node.commanded_pressure_bar == 80.0


def test_a_secured_repeat_of_the_same_values_is_a_duplicate_not_a_conflict() -> None:
    # A secured frame repeated on its counter with a new freshness value and MAC but the same
    # values authenticated as the sender's: compared by its authentic PDU, a duplicate (the same
    # fault without SecOC is one too); other values on the counter are a conflict.
    node, _ = secured_ecu()
    tx = sender("BRAKE_DEMAND")
    node.on_frame(secured(tx, brake_demand(5, 40.0)), 0)
    again = secured(tx, brake_demand(5, 40.0))  # the same PDU, the next freshness value
    node.on_frame(again, MS)
    assert node.auth_failures == 0
    assert node.rejected[Reason.REPEATED] == 1 and node.rejected[Reason.CONFLICT] == 0
    node.on_frame(secured(tx, brake_demand(5, 60.0)), 2 * MS)
    assert node.rejected[Reason.CONFLICT] == 1
    # The plant alike, for a secured command.
    plant = PlantNode(PlantConfig(), secoc=SecOcContext(KEY))
    cmd_tx = sender("BRAKE_PRESSURE_CMD")
    plant.on_frame(secured(cmd_tx, command(3, 50.0)), 0)
    plant.on_frame(secured(cmd_tx, command(3, 50.0)), MS)
    assert plant.rejected["repeated"] == 1 and plant.rejected["conflict"] == 0
    plant.on_frame(secured(cmd_tx, command(3, 20.0)), 2 * MS)
    assert plant.rejected["conflict"] == 1
