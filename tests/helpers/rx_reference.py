"""An independent reference of the nodes' receive supervision, for fuzz and property tests.

Written from the documented rules (the :mod:`ecu.supervision` docstring, the DBC), not from the
code under test: it decodes payloads itself (bit fields read from the DBC through cantools),
checks the E2E Profile 1 CRC with :mod:`tests.helpers.e2e_reference` (table driven here, for
speed, from the same bitwise definition), and keeps its own counter, window, failure and
recovery state. The nodes' code is never called.

The checks, in order, per received frame of a consumed message: length (the DBC length), E2E
(CRC correct and alive counter 0..14: Profile 1 has no counter 15, the E2E library refuses it
as it refuses a wrong CRC), range (every signal's decoded value within its DBC min/max), alive
counter (``delta = (received - reference) mod 15``: 0 repeated, or a conflict when the bytes
(a secured frame's authentic PDU) differ from those of the frame that set the reference, 1..3
accepted, more a counter
error; the reference follows every frame that passed E2E and range, as Profile 1 resyncs),
validity bits.

SecOC (a message whose ``SecOC_AuthenticatorBits`` is above 0, with a key given): the frame is
authenticated right after length and E2E, before range, counter and validity (the
:mod:`ecu.supervision` and :mod:`dbc.secoc` docstrings), by :class:`FreshnessReference`: the
AES-128 CMAC is computed here with ``cryptography`` directly over ``SecOC_DataID`` (2 bytes,
big-endian) || authentic PDU || full freshness value (8 bytes, big-endian), the full value
rebuilt from the latest accepted one as documented; a failure is an ``auth`` rejection. With
SecOC on, a secured message is supervised as on a hostile bus: its CRC, length and auth
rejections are counted and reported with a timeout, but take no error-window slot and never
restart a recovery.

Reasons are the strings of :class:`ecu.supervision.Reason` values (``"crc"``...), which are
also the keys of ``PlantNode.rejected``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import cantools
from cryptography.hazmat.primitives.ciphers import algorithms
from cryptography.hazmat.primitives.cmac import CMAC

import dbc
from tests.helpers.e2e_reference import crc8_sae_j1850

CRC, LENGTH, RANGE, INVALID, REPEATED, CONFLICT, COUNTER, TIMEOUT, AUTH, RESYNC = (
    "crc",
    "length",
    "range",
    "invalid",
    "repeated",
    "conflict",
    "counter",
    "timeout",
    "auth",
    "resync",
)
FRAME_REASONS = (CRC, LENGTH, RANGE, INVALID, REPEATED, CONFLICT, COUNTER, AUTH, RESYNC)
"""Why a frame is rejected (a timeout is a message failure, not a frame's)."""
ERRORS = frozenset({CRC, LENGTH, RANGE, INVALID, CONFLICT, COUNTER, AUTH, RESYNC})
"""Rejections that count against the error window (a repeated frame is not an error)."""
INTEGRITY = frozenset({CRC, LENGTH, AUTH, RESYNC})
"""Rejections anyone on the bus can cause: no window slot on a secured message, SecOC on."""
FAULT_BIT = {
    CRC: "FaultCrc",
    LENGTH: "FaultCrc",
    RANGE: "FaultRange",
    INVALID: "FaultRange",
    REPEATED: "FaultCounter",
    CONFLICT: "FaultCounter",
    COUNTER: "FaultCounter",
    TIMEOUT: "FaultRxTimeout",
    AUTH: "FaultCrc",
    RESYNC: "FaultCrc",
}
"""The ``ECU_STATUS`` fault bit of each failure reason (the DBC's comments)."""

DBC_PATH = Path(dbc.__file__).with_name("brake.dbc")
DATABASE = cantools.database.load_file(str(DBC_PATH))

# CRC-8 SAE J1850 (poly 0x1D) one byte at a time: the bitwise reference's shift register after
# one byte from register 0 (a chained call with start value 0xFF starts the register at
# 0xFF ^ 0xFF; the final XOR is undone).
_TABLE = tuple(crc8_sae_j1850(bytes([b]), 0xFF, first_call=False) ^ 0xFF for b in range(256))


def p01_crc(data_id: int, payload_without_crc: bytes) -> int:
    """E2E Profile 1 CRC (data-id mode BOTH, CRC in byte 0), table driven.

    The chain of :func:`tests.helpers.e2e_reference.p01_crc` with its XORs cancelled: the
    register starts at 0 and runs over the data id's low byte, its high byte and the payload.
    A test checks both agree.
    """
    crc = _TABLE[data_id & 0xFF]
    crc = _TABLE[crc ^ (data_id >> 8)]
    for byte in payload_without_crc:
        crc = _TABLE[crc ^ byte]
    return crc


@dataclass(frozen=True)
class SignalField:
    """One little-endian signal of a consumed message, read from the DBC. A signed signal's
    raw value is its two's-complement integer (negative below 0), an unsigned one's the bits."""

    name: str
    start: int
    mask: int
    scale: float
    offset: float
    minimum: float
    maximum: float
    raw_low: int
    raw_high: int
    signed: bool = False

    def raw(self, word: int) -> int:
        """The raw value in a payload read as one little-endian integer."""
        bits = (word >> self.start) & self.mask
        if self.signed and bits > self.mask >> 1:
            return bits - self.mask - 1
        return bits

    def raw_domain(self) -> tuple[int, int]:
        """Every raw value the field's bits can hold."""
        if self.signed:
            return -(self.mask + 1) // 2, self.mask >> 1
        return 0, self.mask

    def value(self, raw: int) -> float:
        """Physical value of a raw value (cantools' formula: raw * scale + offset)."""
        return raw * self.scale + self.offset

    def raw_range(self) -> tuple[int, int]:
        """The raw values whose physical value is within [minimum, maximum]."""
        return self.raw_low, self.raw_high


def _signal_field(signal: cantools.database.can.Signal) -> SignalField:
    scale, offset = float(signal.scale), float(signal.offset)
    minimum, maximum = float(signal.minimum), float(signal.maximum)
    mask = (1 << signal.length) - 1
    signed = bool(signal.is_signed)
    domain = range(-(mask + 1) // 2, (mask >> 1) + 1) if signed else range(mask + 1)
    inside = [r for r in domain if minimum <= r * scale + offset <= maximum]
    assert inside == list(range(inside[0], inside[-1] + 1)), signal.name
    return SignalField(
        signal.name,
        signal.start,
        mask,
        scale,
        offset,
        minimum,
        maximum,
        inside[0],
        inside[-1],
        signed,
    )


@dataclass(frozen=True)
class MessageRules:
    """What the DBC says about one E2E-protected consumed message."""

    name: str
    frame_id: int
    extended: bool
    length: int
    data_id: int
    period_ns: int
    counter_modulus: int
    #: The signals the application sees (not the CRC, not the counter).
    signals: tuple[SignalField, ...]
    counter: SignalField
    validity: tuple[str, ...]
    #: Bytes the E2E CRC covers (``E2E_DataLength``, 0 or absent: the whole message); the
    #: bytes after them (a SecOC freshness value and MAC) are not judged here.
    data_length: int = 0

    @classmethod
    def from_dbc(cls, name: str, validity: tuple[str, ...] = ()) -> MessageRules:
        message = DATABASE.get_message_by_name(name)
        attrs = message.dbc.attributes
        assert attrs["E2E_Profile"].value == 1 and attrs["E2E_DataIDMode"].value == 0, name
        fields: list[SignalField] = []
        counter: SignalField | None = None
        data_length = int(attrs["E2E_DataLength"].value) if "E2E_DataLength" in attrs else 0
        data_length = data_length or message.length
        for signal in message.signals:
            if signal.name in (f"{name}_Freshness", f"{name}_MAC"):
                continue  # SecOC fields, after the authentic part: no E2E or range check
            assert signal.byte_order == "little_endian", signal.name
            assert signal.start + signal.length <= 8 * data_length, "outside the E2E data"
            f = _signal_field(signal)
            if signal.name == f"{name}_Counter":
                assert (signal.start, signal.length) == (8, 4), "Profile 1 counter placement"
                counter = f
            elif signal.name == f"{name}_CRC":
                assert (signal.start, signal.length) == (0, 8), "Profile 1 CRC placement"
            else:
                fields.append(f)
        assert counter is not None
        return cls(
            name,
            message.frame_id,
            bool(message.is_extended_frame),
            message.length,
            int(attrs["E2E_DataID"].value),
            int(message.cycle_time) * 1_000_000,
            int(counter.maximum) + 1,
            tuple(fields),
            counter,
            validity,
            data_length,
        )

    def field(self, name: str) -> SignalField:
        return next(f for f in self.signals if f.name == name)

    def has(self, name: str) -> bool:
        return any(f.name == name for f in self.signals)

    def decode(self, data: bytes) -> tuple[str | None, int | None, dict[str, int]]:
        """(reason or None, counter, raw signal values) by length, E2E and range alone."""
        if len(data) != self.length:
            return LENGTH, None, {}
        counter = data[1] & 0x0F
        crc_ok = data[0] == p01_crc(self.data_id, data[1 : self.data_length])
        if not crc_ok or counter >= self.counter_modulus:
            return CRC, None, {}
        word = int.from_bytes(data, "little")
        raws = {f.name: f.raw(word) for f in self.signals}
        for f in self.signals:
            if not f.minimum <= f.value(raws[f.name]) <= f.maximum:
                return RANGE, None, {}
        return None, counter, raws


@dataclass(frozen=True)
class SecOcRules:
    """What the DBC says about one SecOC-secured message (Profile 1 layout)."""

    name: str
    data_id: int
    length: int
    #: Bytes 0 .. authentic_length - 1: the authentic PDU (the E2E data).
    authentic_length: int
    freshness_bits: int
    mac_offset: int
    mac_bytes: int

    @classmethod
    def from_dbc(cls, name: str) -> SecOcRules | None:
        """None if the message is not secured (``SecOC_AuthenticatorBits`` 0 or absent)."""
        message = DATABASE.get_message_by_name(name)
        attrs = message.dbc.attributes
        bits = (
            int(attrs["SecOC_AuthenticatorBits"].value) if "SecOC_AuthenticatorBits" in attrs else 0
        )
        if bits == 0:
            return None
        freshness = message.get_signal_by_name(f"{name}_Freshness")
        mac = message.get_signal_by_name(f"{name}_MAC")
        # Byte-aligned fields: one little-endian freshness byte, a big-endian (MSB at bit 7 of
        # its first byte) MAC right after it.
        assert freshness.length == int(attrs["SecOC_FreshnessBits"].value) == 8
        assert freshness.start % 8 == 0 and freshness.byte_order == "little_endian"
        assert mac.byte_order == "big_endian" and mac.start % 8 == 7 and mac.length == bits
        authentic = freshness.start // 8
        assert mac.start // 8 == authentic + 1
        return cls(
            name,
            int(attrs["SecOC_DataID"].value),
            int(message.length),
            authentic,
            freshness.length,
            mac.start // 8,
            bits // 8,
        )

    @property
    def freshness_mask(self) -> int:
        return (1 << self.freshness_bits) - 1


def cmac_truncated(rules: SecOcRules, keyed: CMAC, data: bytes, freshness: int) -> bytes:
    """The first ``mac_bytes`` of AES-128-CMAC(data id BE || authentic PDU || freshness BE8)."""
    mac = keyed.copy()
    mac.update(
        rules.data_id.to_bytes(2, "big")
        + bytes(data[: rules.authentic_length])
        + freshness.to_bytes(8, "big")
    )
    return mac.finalize()[: rules.mac_bytes]


def keyed_cmac(key: bytes) -> CMAC:
    """An AES-128 CMAC context keyed once (each MAC is computed on a copy)."""
    return CMAC(algorithms.AES(key))


def rebuilt_freshness(latest: int, truncated: int, bits: int) -> int:
    """The full value a receiver rebuilds from its latest accepted one (SecOC's rule).

    The latest value's upper part with the received low bits if those are above the latest
    value's low bits, else the next upper part with them: always above ``latest``.
    """
    step = 1 << bits
    upper, low = divmod(latest, step)
    return (upper if truncated > low else upper + 1) * step + truncated


#: Upper parts beyond the rebuilt one a receiver also tries until a frame verifies (at start,
#: and again once its message has timed out): the ``dbc.secoc`` docstring's 64.
RESYNC_ATTEMPTS = 64
#: The node time in which those extra MACs' budget refills (``dbc.secoc``: 100 ms).
RESYNC_WINDOW_NS = 100_000_000


@dataclass
class FreshnessReference:
    """A SecOC receiver of one message, as documented: latest accepted value, resync state.

    ``latest`` is 0 with a new key (the first authentic frame, freshness 1, is accepted).
    Until a frame verifies (:attr:`synced` False: at start, and after the node re-arms it once
    the message has timed out) the next :data:`RESYNC_ATTEMPTS` upper parts are tried too,
    but only by a frame that finds their budget whole: one tried part costs 1/64 of it, which
    comes back in 1/64 of :data:`RESYNC_WINDOW_NS`. A frame that finds it short tries one
    probe, the upper part ``1 + draw % 64`` of the next 2-byte draw of the CMACs of
    ``b"SecOC resync probe" || block number (8 bytes BE)``, blocks 0, 1, ... in order; failing
    it, it is refused (:attr:`refused`). A value is committed only once the frame verified.
    """

    rules: SecOcRules
    key: bytes
    latest: int = 0
    synced: bool = False
    attempts: int = RESYNC_ATTEMPTS
    accepted: int = 0
    #: Whether the last frame judged was judged synchronised (no extra attempts).
    last_synced: bool = False
    #: Whether the last frame was refused after the rebuilt value alone (budget short).
    refused: bool = False
    #: The budget, in tried parts, and when it was last counted [ns].
    budget: float = RESYNC_ATTEMPTS
    budget_ns: int = 0
    #: Probes drawn so far.
    probes: int = 0

    def __post_init__(self) -> None:
        self.keyed = keyed_cmac(self.key)

    def accept(self, data: bytes, now_ns: int) -> bool:
        """Verify; commit the value if authentic. True if authentic and fresh."""
        rules = self.rules
        start = rules.authentic_length
        truncated = data[start]
        value = rebuilt_freshness(self.latest, truncated, rules.freshness_bits)
        received = data[rules.mac_offset : rules.mac_offset + rules.mac_bytes]
        self.last_synced = self.synced
        self.refused = False
        step = 1 << rules.freshness_bits
        if now_ns < self.budget_ns:  # time went back (a new time base): the budget is whole
            self.budget = self.attempts
        refill = max(0, now_ns - self.budget_ns) * self.attempts / RESYNC_WINDOW_NS
        self.budget, self.budget_ns = min(self.attempts, self.budget + refill), now_ns
        for k in range(self.attempts + 1):
            candidate = value + k * step
            if candidate >= 1 << 64:
                return False
            if k == 1:  # the search beyond the rebuilt value
                if self.synced:
                    return False
                if self.budget < self.attempts - 1e-9:
                    return self._probe(data, value, received)
            if k >= 1:
                self.budget -= 1
            if cmac_truncated(rules, self.keyed, data, candidate) == received:
                assert candidate > self.latest
                self.latest = candidate
                self.accepted += 1
                self.synced = True
                return True
        return False

    def _probe(self, data: bytes, value: int, received: bytes) -> bool:
        """One drawn upper part (class docstring); refused if it does not verify either."""
        block, offset = divmod(self.probes, 8)
        self.probes += 1
        mac = self.keyed.copy()
        mac.update(b"SecOC resync probe" + block.to_bytes(8, "big"))
        draw = int.from_bytes(mac.finalize()[2 * offset : 2 * offset + 2], "big")
        candidate = value + (1 + draw % self.attempts) * (1 << self.rules.freshness_bits)
        if (
            candidate < 1 << 64
            and cmac_truncated(self.rules, self.keyed, data, candidate) == received
        ):
            assert candidate > self.latest
            self.latest = candidate
            self.accepted += 1
            self.synced = True
            return True
        self.refused = True
        return False


def wheel_speed_rules() -> MessageRules:
    return MessageRules.from_dbc("WHEEL_SPEED", ("WheelSpeedValid", "VehicleSpeedValid"))


def estimated_wheel_speed_rules() -> MessageRules:
    """WHEEL_SPEED as an ECU that estimates the vehicle speed supervises it: VehicleSpeed is
    never read, so only WheelSpeedValid must be 1."""
    return MessageRules.from_dbc("WHEEL_SPEED", ("WheelSpeedValid",))


def long_accel_rules() -> MessageRules:
    """LONG_ACCEL, consumed by an ECU that estimates the vehicle speed."""
    return MessageRules.from_dbc("LONG_ACCEL", ("LongAccelValid",))


def brake_demand_rules() -> MessageRules:
    return MessageRules.from_dbc("BRAKE_DEMAND")


def pressure_cmd_rules() -> MessageRules:
    return MessageRules.from_dbc("BRAKE_PRESSURE_CMD")


@dataclass
class CounterReference:
    """The alive-counter rule alone (both nodes): reference, delta, resync on every frame."""

    modulus: int
    max_delta: int = 3
    reference: int | None = None
    #: The bytes of the frame that set the reference.
    reference_data: bytes = b""

    def judge(self, counter: int, data: bytes | None = None) -> tuple[str | None, int | None]:
        """(REPEATED, CONFLICT, COUNTER or None, the delta or None for the first frame);
        resyncs. ``data``: the frame's bytes (a repeat of other bytes is a CONFLICT); None:
        every repeat is REPEATED."""
        last, self.reference = self.reference, counter
        previous, self.reference_data = self.reference_data, data or b""
        if last is None:
            return None, None
        delta = (counter - last) % self.modulus
        if delta == 0:
            return (CONFLICT if data is not None and data != previous else REPEATED), 0
        if delta > self.max_delta:
            return COUNTER, delta
        return None, delta


@dataclass
class MessageReference:
    """Receive supervision of one ECU message, as documented (defaults: the ECU's).

    ``failure`` is the set of reasons of the current failure (empty: not failed). A timeout is
    registered once per last valid frame: when ``now - last_valid >= timeout`` and it has not
    been registered for that frame yet; while failed it restarts the recovery count, as an
    error does (a message that times out again has not had consecutive valid frames).
    """

    rules: MessageRules
    period_ns: int | None = None
    timeout_factor: int = 4
    max_delta: int = 3
    window_frames: int = 10
    max_errors: int = 2
    recovery_frames: int = 5
    counter: CounterReference = field(init=False)
    last_valid_ns: int | None = None
    timed_out_of: int | None = None
    #: The last valid frame's time whose timeout re-armed the SecOC resynchronisation.
    resynced_of: int | None = None
    recent: deque[str | None] = field(init=False)
    failure: set[str] = field(default_factory=set)
    streak: int = 0
    since_valid: set[str] = field(default_factory=set)
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(FRAME_REASONS, 0))
    #: Raw signal values of the last accepted frame, None before the first.
    values: dict[str, int] | None = None
    #: Events, for coverage: failures entered by kind, recoveries, deltas seen.
    failures_by_window: int = 0
    failures_by_timeout: int = 0
    recoveries: int = 0
    deltas: set[int] = field(default_factory=set)
    #: SecOC on for this message (secured, a key given), else None.
    secoc: FreshnessReference | None = None

    def __post_init__(self) -> None:
        self.counter = CounterReference(self.rules.counter_modulus, self.max_delta)
        self.recent = deque(maxlen=self.window_frames)
        if self.period_ns is None:
            self.period_ns = self.rules.period_ns

    @property
    def timeout_ns(self) -> int:
        assert self.period_ns is not None
        return self.timeout_factor * self.period_ns

    def advance(self, now_ns: int) -> None:
        """Time passes to ``now_ns``: register a timeout reached (threshold included)."""
        last = self.last_valid_ns
        if last is not None and now_ns >= last + self.timeout_ns and self.timed_out_of != last:
            self.timed_out_of = last
            if not self.failure:
                self.failures_by_timeout += 1
            self.failure |= {TIMEOUT} | self.since_valid
            self.streak = 0

    def _compared(self, data: bytes) -> bytes:
        """What a repeat is compared by: the bytes, a secured frame's authentic PDU."""
        return data if self.secoc is None else data[: self.secoc.rules.authentic_length]

    def judge(self, data: bytes, now_ns: int) -> tuple[str | None, dict[str, int]]:
        """Why the frame is rejected (None: valid) and its raw values; moves the counter.

        Length, E2E, then (SecOC on) authentication, then range, counter, validity.
        """
        reason, counter, raws = self.rules.decode(data)
        if reason in (LENGTH, CRC):
            return reason, raws
        if self.secoc is not None and not self.secoc.accept(data, now_ns):
            return RESYNC if self.secoc.refused else AUTH, {}
        if reason is not None:
            return reason, raws
        assert counter is not None
        reason, delta = self.counter.judge(counter, self._compared(data))
        if delta is not None:
            self.deltas.add(delta)
        if reason is not None:
            return reason, raws
        if any(raws[name] != 1 for name in self.rules.validity):
            return INVALID, raws
        return None, raws

    def receive(self, data: bytes, now_ns: int) -> str | None:
        """One frame at ``now_ns`` (time first, then the frame); the reason or None."""
        self.advance(now_ns)
        secoc = self.secoc
        last = self.last_valid_ns
        if (
            secoc is not None
            and last is not None
            and now_ns >= last + self.timeout_ns
            and self.resynced_of != last
        ):
            # Timed out: the receiver tries the extra upper parts again (dbc.secoc), once per
            # timeout (a frame after it that fails does not re-arm it).
            secoc.synced = False
            self.resynced_of = last
        reason, raws = self.judge(data, now_ns)
        if reason is None:
            self.recent.append(None)
            self.since_valid.clear()
            self.last_valid_ns = now_ns
            self.values = raws
            if self.failure:
                self.streak += 1
                if self.streak >= self.recovery_frames:
                    self.failure.clear()
                    self.streak = 0
                    self.recent.clear()
                    self.recoveries += 1
            return None
        self.counts[reason] += 1
        self.since_valid.add(reason)
        if secoc is not None and reason in INTEGRITY:
            return reason  # a hostile bus: counted, no window slot, no recovery restart
        self.recent.append(reason)
        if reason in ERRORS:
            if self.failure:
                self.failure.add(reason)
                self.streak = 0
            elif sum(1 for r in self.recent if r in ERRORS) > self.max_errors:
                self.failure = {r for r in self.recent if r is not None and r in ERRORS}
                self.streak = 0
                self.failures_by_window += 1
        return reason

    @property
    def missing(self) -> bool:
        return self.last_valid_ns is None


@dataclass
class EcuReference:
    """The ECU's two consumed messages and its state, as documented.

    States: FAULT while a message is failed; else INIT while one has never been valid; else
    STANDBY or ACTIVE (the controller decides: ``HEALTHY`` here).
    """

    ws: MessageReference
    bd: MessageReference

    HEALTHY = "HEALTHY"

    @classmethod
    def default(cls, key: bytes | None = None, **overrides: int) -> EcuReference:
        """The documented defaults; ``key``: SecOC on for the secured messages."""
        ws, bd = wheel_speed_rules(), brake_demand_rules()
        return cls(
            MessageReference(ws, secoc=freshness_reference(ws.name, key), **overrides),
            MessageReference(bd, secoc=freshness_reference(bd.name, key), **overrides),
        )

    def __post_init__(self) -> None:
        self.by_key = {(m.rules.frame_id, m.rules.extended): m for m in (self.ws, self.bd)}

    def message_of(self, frame: dbc.Frame) -> MessageReference | None:
        return self.by_key.get((frame.arbitration_id, frame.is_extended_id))

    def advance(self, now_ns: int) -> None:
        self.ws.advance(now_ns)
        self.bd.advance(now_ns)

    def state(self) -> str:
        if self.ws.failure or self.bd.failure:
            return "FAULT"
        if self.ws.missing or self.bd.missing:
            return "INIT"
        return self.HEALTHY

    def fault_bits(self) -> frozenset[str]:
        return frozenset(FAULT_BIT[r] for r in self.ws.failure | self.bd.failure)

    def rejected_total(self) -> int:
        return sum(self.ws.counts.values()) + sum(self.bd.counts.values())

    def auth_total(self) -> int:
        return sum(m.counts.get(AUTH, 0) + m.counts.get(RESYNC, 0) for m in (self.ws, self.bd))


def freshness_reference(name: str, key: bytes | None) -> FreshnessReference | None:
    """A SecOC receiver of ``name`` if it is secured and a key is given, else None."""
    rules = SecOcRules.from_dbc(name)
    if rules is None or key is None:
        return None
    return FreshnessReference(rules, key)


@dataclass
class PlantReference:
    """The plant's command supervision: length, E2E, (SecOC on: authentication), range,
    counter; no window, no validity.

    With SecOC on the receiver re-arms its resynchronisation (:class:`FreshnessReference`)
    when a command arrives at or after the command timeout (``timeout_factor`` DBC periods
    after the last accepted command).
    """

    rules: MessageRules = field(default_factory=pressure_cmd_rules)
    max_delta: int = 3
    key: bytes | None = None
    timeout_factor: int = 4
    counter: CounterReference = field(init=False)
    counts: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(
            (CRC, LENGTH, RANGE, REPEATED, CONFLICT, COUNTER, AUTH, RESYNC), 0
        )
    )
    values: dict[str, int] | None = None
    accepted: int = 0
    deltas: set[int] = field(default_factory=set)
    last_accepted_ns: int | None = None
    secoc: FreshnessReference | None = field(init=False)

    def __post_init__(self) -> None:
        self.counter = CounterReference(self.rules.counter_modulus, self.max_delta)
        self.secoc = freshness_reference(self.rules.name, self.key)

    def consumes(self, frame: dbc.Frame) -> bool:
        return (frame.arbitration_id, frame.is_extended_id) == (
            self.rules.frame_id,
            self.rules.extended,
        )

    def receive(self, data: bytes, now_ns: int = 0) -> str | None:
        reason, counter, raws = self.rules.decode(data)
        secoc = self.secoc
        if secoc is not None and reason not in (LENGTH, CRC):
            last = self.last_accepted_ns
            if last is not None and now_ns >= last + self.timeout_factor * self.rules.period_ns:
                secoc.synced = False
            if not secoc.accept(data, now_ns):
                reason = RESYNC if secoc.refused else AUTH
        if reason is None:
            assert counter is not None
            compared = data if secoc is None else data[: secoc.rules.authentic_length]
            reason, delta = self.counter.judge(counter, compared)
            if delta is not None:
                self.deltas.add(delta)
        if reason is not None:
            self.counts[reason] += 1
            return reason
        self.values = raws
        self.accepted += 1
        self.last_accepted_ns = now_ns
        return None


def reasons_of(counts: Iterable[tuple[object, int]]) -> dict[str, int]:
    """A count dict keyed by :class:`~ecu.supervision.Reason` (or str) as ``{value: n}``."""
    return {getattr(k, "value", k): n for k, n in counts}
