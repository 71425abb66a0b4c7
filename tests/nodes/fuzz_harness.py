"""Drive the pure nodes with generated traffic and compare them with the reference, frame by frame.

Every comparison raises ``AssertionError`` with the frame index, time and what differed, so a
fuzz test fails at the first frame where a node and :mod:`tests.helpers.rx_reference` disagree.

With SecOC on (the node built with a :class:`dbc.secoc.SecOcContext`, the reference with the
same key) and the generator's labels (:class:`tests.helpers.fuzz_frames.Traffic`), each frame
of a secured message is also judged by who made it: no attacker frame is accepted (the
reference must reject it by length, E2E or authentication, and neither the node's freshness
receiver nor its accepted values may move), every genuine one authenticates, and the node's
freshness state equals the reference's after every frame. The ECU's own secured commands are
checked too: authentic under the key, each freshness value one above the previous one.
"""

from __future__ import annotations

import random
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import FreshnessTransmitter, SecOcContext
from ecu.config import EcuConfig
from ecu.control import Command, Measurement
from ecu.node import EcuNode
from ecu.status import EcuState
from ecu.supervision import Reason
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.node import PlantNode
from tests.helpers.fuzz_frames import (
    PHASES,
    SECOC_PHASES,
    GenuineSender,
    Traffic,
    receiver_traffic,
)
from tests.helpers.rx_reference import (
    AUTH,
    DATABASE,
    INTEGRITY,
    EcuReference,
    MessageReference,
    PlantReference,
    SecOcRules,
    brake_demand_rules,
    cmac_truncated,
    keyed_cmac,
    pressure_cmd_rules,
    wheel_speed_rules,
)

CODEC = Codec()
#: Frames of each run the mutation tests give a wrong node (or reference) to be caught in.
MUTATION_FRAMES = 20_000
# The plant's supervision does not depend on time but for the command timeout, which the
# reference takes at the same times: its traffic is compressed 200x (and grouped on a 20 µs
# grid) so that a chunk is well under a second of physics and the car, braked by whatever
# commands are accepted, never stops inside a chunk.
PLANT_TIME_DIVISOR = 200
PLANT_TIME_GRID_NS = 20_000


def plant_time_ns(t_ns: int) -> int:
    """A receive time of the fuzz traffic on the plant's compressed time grid."""
    return t_ns // PLANT_TIME_DIVISOR // PLANT_TIME_GRID_NS * PLANT_TIME_GRID_NS


def fuzz_plant_config() -> PlantConfig:
    """The plant the fuzz runs drive: 40 m/s, pedal released, no end of run (it never stops
    inside a chunk)."""
    return PlantConfig(initial_speed_m_s=40.0, driver=PanicStop(0.0), max_duration_ns=None)


CMD = pressure_cmd_rules()
CMD_PRESSURE = CMD.field("PressureCmd")
STATUS_ID = CODEC.frame_id("ECU_STATUS")
REJECTED_MAX = 65535  # RejectedFrames' DBC maximum: the count saturates there
# AuthFailures saturates at its DBC maximum (the DBC comment: 255).
AUTH_MAX = int(
    DATABASE.get_message_by_name("ECU_STATUS").get_signal_by_name("AuthFailures").maximum
)


@dataclass
class CommandAuthenticity:
    """The ECU's secured commands, checked with the key: each one's MAC is the CMAC over its
    authentic PDU and a freshness value exactly one above the previous command's (the first: 1)."""

    key: bytes
    rules: SecOcRules = field(init=False)
    latest: int = 0
    checked: int = 0

    def __post_init__(self) -> None:
        rules = SecOcRules.from_dbc("BRAKE_PRESSURE_CMD")
        assert rules is not None
        self.rules = rules
        self.keyed = keyed_cmac(self.key)

    def check(self, frame: Frame, where: object) -> None:
        rules, data = self.rules, frame.data
        value = self.latest + 1
        assert data[rules.authentic_length] == value & rules.freshness_mask, (
            f"{where}: command freshness {data[rules.authentic_length]}, expected {value}"
        )
        mac = data[rules.mac_offset : rules.mac_offset + rules.mac_bytes]
        assert mac == cmac_truncated(rules, self.keyed, data, value), f"{where}: command MAC"
        self.latest = value
        self.checked += 1


@dataclass
class RecordingController:
    """A controller that records the measurements it is stepped with (ABS never engaged)."""

    steps: int = 0
    last: Measurement | None = None

    def initial_state(self) -> None:
        return None

    def step(self, state: None, measurement: Measurement, dt_s: float) -> tuple[None, Command]:
        self.steps += 1
        self.last = measurement
        pressure = measurement.driver_pressure_bar
        return None, Command(pressure, 10.0 * pressure, False, 0.0)


@dataclass
class Tally:
    """What a run covered (for the tests' coverage assertions) and how much it did."""

    frames: int = 0
    consumed: int = 0
    ticks: int = 0
    statuses: int = 0
    commands: int = 0
    fault_entries: int = 0
    states: set[str] = field(default_factory=set)
    last_state: str = ""
    #: SecOC: attacker frames of secured messages refused, genuine ones authenticated.
    attacks_refused: int = 0
    genuine_secured: int = 0
    command_auth: CommandAuthenticity | None = None


def _state_name(state: EcuState) -> str:
    if state is EcuState.ACTIVE or state is EcuState.STANDBY:
        return EcuReference.HEALTHY
    return state.value


# The ECU's count dicts are in Reason order: compared as tuples of their values (an Enum's
# hash is Python code; per frame, hashing 14 of them would cost more than the ECU's work).
REASON_ORDER = tuple(r.value for r in Reason)


def ecu_counts(ecu: EcuNode) -> list[tuple[int, ...]]:
    """The ECU's rejections by message (WHEEL_SPEED, BRAKE_DEMAND) as tuples in Reason order."""
    by_message = ecu.rejected_by_message
    return [tuple(by_message[name].values()) for name in ("WHEEL_SPEED", "BRAKE_DEMAND")]


_ZEROS = (0,) * len(REASON_ORDER)


def expected_counts(ref: EcuReference) -> list[tuple[int, ...]]:
    """The reference's counts, as :func:`ecu_counts`: a reason it does not count (a timeout
    rejects no frame; no authenticator without a key) must be 0."""
    return [
        tuple(map(ref.ws.counts.get, REASON_ORDER, _ZEROS)),
        tuple(map(ref.bd.counts.get, REASON_ORDER, _ZEROS)),
    ]


def _check_count_order(ecu: EcuNode) -> None:
    for counts in ecu.rejected_by_message.values():
        assert list(counts) == list(Reason), "the ECU's counts are not in Reason order"


def _where(index: int, now: int, frame: Frame) -> str:
    """Where a comparison failed (built only in a failure message: a frame's repr is slow)."""
    return f"frame {index} at {now} ns {frame}"


def _check_measurement(ecu_ref: EcuReference, got: Measurement | None, where: object) -> None:
    ws, bd = ecu_ref.ws, ecu_ref.bd
    assert ws.values is not None and bd.values is not None and got is not None, where
    fields = ws.rules
    want = (
        fields.field("WheelSpeed").value(ws.values["WheelSpeed"]),
        fields.field("VehicleSpeed").value(ws.values["VehicleSpeed"]),
        bd.rules.field("DriverPressure").value(bd.values["DriverPressure"]),
    )
    have = (got.wheel_speed_rad_s, got.vehicle_speed_m_s, got.driver_pressure_bar)
    assert all(abs(a - b) <= 1e-9 for a, b in zip(have, want, strict=True)), (
        f"{where}: controller stepped with {have}, last accepted values are {want}"
    )


# A DBC whose command can say "no valid pressure": then a failed BRAKE_DEMAND is not passed on.
CMD_HAS_INVALID = CMD.has("PressureCmdInvalid")


def _check_fault_command(ref: EcuReference, frame: Frame, where: object) -> None:
    _, _, raws = CMD.decode(frame.data)
    assert raws, f"{where}: the ECU sent a BRAKE_PRESSURE_CMD its receiver rejects"
    assert ref.bd.values is not None, f"{where}: a FAULT command without a known driver pressure"
    want = {"PressureCmd": ref.bd.values["DriverPressure"], "AbsActive": 0}
    if CMD_HAS_INVALID:
        # The last driver pressure while BRAKE_DEMAND is not failed, else 0 marked invalid.
        failed = bool(ref.bd.failure)
        want = {**want, "PressureCmdInvalid": int(failed)}
        if failed:
            want["PressureCmd"] = 0
    got = {name: raws[name] for name in want}
    assert got == want, f"{where}: FAULT command {got} (raw), expected {want}"


def _check_tick_output(
    ref: EcuReference, ecu: EcuNode, out: list[Frame], now: int, tally: Tally
) -> None:
    where = ("tick at ns", now)
    state = ref.state()
    assert _state_name(ecu.state) == state, f"{where}: ECU {ecu.state}, reference {state}"
    for frame in out:
        if frame.arbitration_id == STATUS_ID:
            tally.statuses += 1
            signals = CODEC.decode(frame).signals
            assert signals["RejectedFrames"] == min(ref.rejected_total(), REJECTED_MAX), (
                f"{where}: RejectedFrames {signals['RejectedFrames']}, "
                f"reference {ref.rejected_total()} (saturating at {REJECTED_MAX})"
            )
            assert _state_name(EcuState(signals["EcuState"])) == state, where
            assert signals["AuthFailures"] == min(ref.auth_total(), AUTH_MAX), (
                f"{where}: AuthFailures {signals['AuthFailures']}, reference "
                f"{ref.auth_total()} (saturating at {AUTH_MAX})"
            )
            bits = {b for b in ("FaultRxTimeout", "FaultCrc", "FaultCounter", "FaultRange")}
            reported = frozenset(b for b in bits if signals[b] == 1)
            assert reported == ref.fault_bits(), (
                f"{where}: fault bits {sorted(reported)}, reference {sorted(ref.fault_bits())}"
            )
        else:
            assert frame.arbitration_id == CMD.frame_id, f"{where}: unexpected {frame}"
            assert state == "FAULT", f"{where}: a command from on_tick outside FAULT"
            tally.commands += 1
            _check_fault_command(ref, frame, where)
            if tally.command_auth is not None:
                tally.command_auth.check(frame, where)


def drive_ecu(
    ecu: EcuNode,
    ref: EcuReference,
    traffic: Iterable[tuple[int, Frame]],
    recorder: RecordingController | None = None,
    stalls: random.Random | None = None,
    labels: Traffic | None = None,
) -> Tally:
    """Feed ``traffic`` to ``ecu``, ticking it at its deadlines, and compare every event.

    Per consumed frame: the counts by message and reason, the state, the command (one for a
    valid ``WHEEL_SPEED`` once the driver's pressure is known, none otherwise; in FAULT the last
    valid driver pressure with ``AbsActive`` 0 and no controller step; otherwise a controller
    step with the last accepted values). Per ignored frame: nothing changes. Per tick: the
    state, ``ECU_STATUS`` (``RejectedFrames`` saturating, the state, the fault bits) and FAULT
    commands. ``recorder`` (the ECU's controller) makes the measurements visible.

    ``stalls``: one frame in five is delivered before the deadlines already due (as a runner
    does after a host stall: the frames waiting first), and those are then ticked once, late,
    at the frame's time.

    ``labels``: the generator's record of who made each frame (SecOC on: module docstring).
    """
    _check_count_order(ecu)
    tally = Tally()
    if ecu.secoc is not None:
        assert labels is not None, "SecOC on: the harness needs to know the attacker's frames"
        tally.command_auth = CommandAuthenticity(ecu.secoc.key)
    tally.last_state = ref.state()
    last_tick = -1
    for index, (now, frame) in enumerate(traffic):
        stalled = stalls is not None and stalls.random() < 0.2
        deadline = ecu.next_deadline_ns()
        while deadline <= now and not stalled:
            assert deadline > last_tick, f"deadline {deadline} ns not after the last tick"
            ref.advance(deadline)
            out = ecu.on_tick(deadline)
            tally.ticks += 1
            last_tick = deadline
            _check_tick_output(ref, ecu, out, deadline, tally)
            deadline = ecu.next_deadline_ns()
        # Deadlines left due by a stall: ticked once after the frame, at its time.
        late_tick = stalled and deadline <= now and now > last_tick
        tally.frames += 1
        message: MessageReference | None = ref.message_of(frame)
        if message is None:
            state_before, total_before = ecu.state, ecu.rejected_total
            assert ecu.on_frame(frame, now) == [], _where(index, now, frame)
            assert (ecu.state, ecu.rejected_total) == (state_before, total_before), _where(
                index, now, frame
            )
        else:
            _check_consumed(ecu, ref, message, frame, index, now, recorder, tally, labels)
        if late_tick:
            ref.advance(now)
            out = ecu.on_tick(now)
            tally.ticks += 1
            last_tick = now
            _check_tick_output(ref, ecu, out, now, tally)
    return tally


def _check_consumed(
    ecu: EcuNode,
    ref: EcuReference,
    message: MessageReference,
    frame: Frame,
    index: int,
    now: int,
    recorder: RecordingController | None,
    tally: Tally,
    labels: Traffic | None = None,
) -> None:
    """Deliver a consumed frame to the ECU and the reference; compare (see drive_ecu)."""
    tally.consumed += 1
    steps_before = recorder.steps if recorder is not None else 0
    ref.advance(now)
    reason = message.receive(frame.data, now)
    secured = message.secoc
    if secured is None:
        out = ecu.on_frame(frame, now)
    else:
        assert ecu.secoc is not None and labels is not None
        rx = ecu.secoc.receivers[message.rules.name]
        before = rx.accepted, rx.latest
        out = ecu.on_frame(frame, now)
        _check_secured(labels, reason, before, (rx.accepted, rx.latest), secured.latest, tally)
    assert ecu_counts(ecu) == expected_counts(ref), (
        f"{_where(index, now, frame)}: reference says {reason or 'valid'}; ECU counts "
        f"{ecu_counts(ecu)}, reference {expected_counts(ref)} (in order {REASON_ORDER})"
    )
    state = ref.state()
    assert _state_name(ecu.state) == state, (
        f"{_where(index, now, frame)}: ECU {ecu.state}, reference {state}"
    )
    tally.states.add(state)
    if state == "FAULT" and tally.last_state != "FAULT":
        tally.fault_entries += 1
    tally.last_state = state
    stepped = recorder.steps - steps_before if recorder is not None else None
    if reason is None and message is ref.ws and ref.bd.values is not None:
        assert len(out) == 1, f"{_where(index, now, frame)}: a valid WHEEL_SPEED gave {out}"
        tally.commands += 1
        if tally.command_auth is not None:
            tally.command_auth.check(out[0], (index, now, frame))
        if state == "FAULT":
            _check_fault_command(ref, out[0], (index, now, frame))
            assert stepped in (0, None), f"{_where(index, now, frame)}: stepped in FAULT"
        elif recorder is not None:
            assert stepped == 1, f"{_where(index, now, frame)}: {stepped} controller steps"
            _check_measurement(ref, recorder.last, (index, now, frame))
    else:
        assert out == [], (
            f"{_where(index, now, frame)}: reference says {reason or 'valid'}, ECU sent {out}"
        )
        assert stepped in (0, None), (
            f"{_where(index, now, frame)}: controller stepped on a {reason} frame"
        )


def _check_secured(
    labels: Traffic,
    reason: str | None,
    before: tuple[int, int],
    after: tuple[int, int],
    reference_latest: int,
    tally: Tally,
) -> None:
    """A frame of a secured message, SecOC on: by who made it (module docstring).

    ``before``/``after``: the node's freshness receiver (accepted count, latest value) around
    the frame; ``reference_latest``: the reference's latest value after it.
    """
    kind = labels.current
    assert after[1] == reference_latest, (
        f"{kind} frame: node freshness {after[1]}, reference {reference_latest}"
    )
    if kind == "genuine":
        assert reason != AUTH, f"a genuine frame (freshness {labels.freshness}) refused as auth"
        assert after == (before[0] + 1, labels.freshness), (
            f"genuine frame (freshness {labels.freshness}): receiver {before} -> {after}"
        )
        tally.genuine_secured += 1
    else:
        # Refused by length, E2E or authentication: never judged on its counter or values.
        assert reason in INTEGRITY, (
            f"the reference accepted an attacker's {kind} frame past authentication ({reason})"
        )
        assert after == before, f"an attacker's {kind} frame moved the receiver: {after}"
        tally.attacks_refused += 1


def drive_plant(
    plant: PlantNode,
    ref: PlantReference,
    traffic: Iterable[tuple[int, Frame]],
    labels: Traffic | None = None,
) -> Tally:
    """Feed ``traffic`` to ``plant`` (ticking it at its deadlines) and compare every frame.

    Per frame: the rejection counts by reason, the accepted count and the commanded pressure
    (changed by accepted commands only); the plant never answers a frame. With SecOC on,
    ``labels`` tells the attacker's frames (module docstring).
    """
    tally = Tally()
    rx = None
    if plant.secoc is not None:
        assert labels is not None and ref.secoc is not None, "SecOC on: labels and a key"
        rx = plant.secoc.receivers["BRAKE_PRESSURE_CMD"]
    # The plant's counts by reason: a reason the reference does not count must stay at 0.
    assert set(ref.counts) <= set(plant.rejected), (ref.counts, plant.rejected)
    zeros = dict.fromkeys(plant.rejected, 0)
    for index, (now, frame) in enumerate(traffic):
        deadline = plant.next_deadline_ns()
        while deadline is not None and deadline <= now:
            plant.on_tick(deadline)
            tally.ticks += 1
            deadline = plant.next_deadline_ns()
        tally.frames += 1
        where = (index, now, frame)  # formatted only in a failure message
        consumed = ref.consumes(frame)
        reason = ref.receive(frame.data, now) if consumed else None
        tally.consumed += consumed
        if rx is not None and consumed:
            assert labels is not None and ref.secoc is not None
            before = rx.accepted, rx.latest
            accepted, pressure = plant.commands_accepted, plant.commanded_pressure_bar
            assert plant.on_frame(frame, now) == [], where
            _check_secured(
                labels, reason, before, (rx.accepted, rx.latest), ref.secoc.latest, tally
            )
            if labels.current != "genuine":
                assert (plant.commands_accepted, plant.commanded_pressure_bar) == (
                    accepted,
                    pressure,
                ), f"{where}: an attacker's {labels.current} command was taken"
        else:
            assert plant.on_frame(frame, now) == [], where
        assert not plant.finished, f"{where}: the plant finished: the run is too long"
        assert plant.rejected == {**zeros, **ref.counts}, (
            f"{where}: reference says {reason or 'valid'}; "
            f"plant counts {plant.rejected}, reference {ref.counts}"
        )
        assert plant.commands_accepted == ref.accepted, where
        want = None if ref.values is None else CMD_PRESSURE.value(ref.values["PressureCmd"])
        got = plant.commanded_pressure_bar
        assert (got is None and want is None) or (
            got is not None and want is not None and abs(got - want) <= 1e-9
        ), f"{where}: commanded pressure {got}, last accepted {want}"
    return tally


# ---------------------------------------------------------------------------------------------
# Runs: generated traffic through a new node and the reference, with or without SecOC

#: With SecOC on, a faulty genuine sender: this fraction of its secured frames out of range
#: (authentic: a range rejection). It has no effect on an unsecured sender.
GENUINE_RANGE_P = 0.01


def key_for(seed: int) -> bytes:
    """A key per test (the nodes and the reference share it; the attacker never sees it)."""
    return random.Random(f"secoc-key:{seed}").randbytes(16)


def run_keying(
    seed: int, secoc: bool, context: SecOcContext | None
) -> tuple[bytes | None, SecOcContext | None]:
    """The key of a run of ``seed`` (:func:`key_for`; None without ``secoc``) and the node's
    SecOC context: ``context`` if given, else one under that key (None without SecOC)."""
    key = key_for(seed) if secoc else None
    if context is None and key is not None:
        context = SecOcContext(key)
    return key, context


def transmitter(name: str, key: bytes) -> FreshnessTransmitter:
    """The genuine sender's SecOC transmitter of message ``name`` under ``key``."""
    spec = CODEC.secoc_spec(name)
    assert spec is not None
    return FreshnessTransmitter(spec, key)


def ecu_senders(key: bytes | None = None, range_p: float = GENUINE_RANGE_P) -> list[GenuineSender]:
    """The genuine WHEEL_SPEED and BRAKE_DEMAND senders; with ``key``, BRAKE_DEMAND secured
    under it with ``range_p`` of its frames out of range (WHEEL_SPEED is not secured: the DBC)."""
    assert CODEC.secoc_spec("WHEEL_SPEED") is None
    tx = None if key is None else transmitter("BRAKE_DEMAND", key)
    return [
        GenuineSender(wheel_speed_rules()),
        GenuineSender(brake_demand_rules(), tx=tx, range_p=range_p),
    ]


def ecu_run(
    seed: int,
    n_frames: int,
    *,
    secoc: bool = False,
    config: EcuConfig | None = None,
    ecu_type: type[EcuNode] = EcuNode,
    context: SecOcContext | None = None,
    ref: EcuReference | None = None,
    recorded: bool = True,
    stalls: bool = False,
) -> tuple[EcuNode, EcuReference, Tally, Traffic]:
    """``n_frames`` of the traffic of ``seed`` through a new ECU and the reference
    (:func:`drive_ecu`).

    ``secoc``: the ECU, the reference and the BRAKE_DEMAND sender keyed with :func:`key_for`
    of ``seed``, the attacks of the SecOC phases. ``config``, ``ecu_type``, ``context`` (the
    ECU's SecOC context) and ``ref`` replace the defaults, to run a wrong node or reference;
    ``recorded``: the ECU steps a :class:`RecordingController`, else its own controller;
    ``stalls``: deliveries after a host stall (:func:`drive_ecu`).
    """
    key, context = run_keying(seed, secoc, context)
    recorder = RecordingController() if recorded else None
    ecu = ecu_type(config or EcuConfig(), codec=CODEC, controller=recorder, secoc=context)
    ref = ref or EcuReference.default(key=key)
    traffic = Traffic()
    phases = SECOC_PHASES if secoc else PHASES
    frames = receiver_traffic(seed, ecu_senders(key), n_frames, traffic, phases_table=phases)
    stall_rng = random.Random(f"stalls:{seed}") if stalls else None
    tally = drive_ecu(ecu, ref, frames, recorder, stall_rng, labels=traffic)
    return ecu, ref, tally, traffic


def plant_traffic(
    seed: int, n_frames: int, traffic: Traffic, key: bytes | None = None
) -> Iterator[tuple[int, Frame]]:
    """The BRAKE_PRESSURE_CMD traffic of ``seed`` on the plant's compressed time grid; with
    ``key``, secured under it (:func:`ecu_senders` for the faulty frames), the SecOC phases."""
    tx = None if key is None else transmitter("BRAKE_PRESSURE_CMD", key)
    sender = GenuineSender(pressure_cmd_rules(), tx=tx, range_p=GENUINE_RANGE_P)
    phases = PHASES if key is None else SECOC_PHASES
    for t_ns, frame in receiver_traffic(seed, [sender], n_frames, traffic, phases_table=phases):
        yield plant_time_ns(t_ns), frame


def plant_run(
    seed: int,
    n_frames: int,
    *,
    secoc: bool = False,
    config: PlantConfig | None = None,
    plant_type: type[PlantNode] = PlantNode,
    context: SecOcContext | None = None,
) -> tuple[PlantNode, PlantReference, Tally, Traffic]:
    """``n_frames`` of the traffic of ``seed`` through a new plant (:func:`fuzz_plant_config`)
    and the reference (:func:`drive_plant`); the options as :func:`ecu_run`'s."""
    key, context = run_keying(seed, secoc, context)
    plant = plant_type(config or fuzz_plant_config(), codec=CODEC, secoc=context)
    ref = PlantReference(key=key)
    traffic = Traffic()
    tally = drive_plant(plant, ref, plant_traffic(seed, n_frames, traffic, key), traffic)
    return plant, ref, tally, traffic
