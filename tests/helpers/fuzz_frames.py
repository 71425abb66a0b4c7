"""Frame generators for the fuzz and property tests: genuine senders and an attacker.

Plain functions of a seeded :class:`random.Random`, the DBC's rules
(:class:`tests.helpers.rx_reference.MessageRules`) and a protection function, so that a test can
swap the protection (E2E alone today; E2E + an authenticator later) without touching the rest.

Payloads are packed here from raw signal values (the DBC's bit fields), not through the codec
under test, and protected with the project's E2E protection (``dbc.e2e.protect``), which the
reference model checks independently. Kinds of frame:

- ``genuine``: what the real sender sends (its counter steps by one per frame; a frame the bus
  loses still steps it);
- ``junk``: a random standard or extended id, a random length among 0..8 and the CAN FD
  lengths 12..64, random bytes;
- ``twin``: a genuine-looking frame on a consumed id number with the other id format
  (extended): another frame, never consumed;
- ``length``: a consumed id with a length other than the DBC's (0..7, FD lengths);
- ``random_e2e``: random payload with a correct CRC (any counter nibble, 15 included);
- ``bad_crc``: a genuine frame with bits flipped and the CRC left as it was;
- ``mutated``: a genuine frame with signal bits flipped, then re-protected;
- ``forged``: in-range values (boundaries favoured, validity bits sometimes 0) with the counter
  ``last + delta`` for a random ``delta`` in 0..14;
- ``range``: a correctly protected frame with a value outside its DBC range;
- ``replay``: a genuine frame sent ``age`` genuine frames before the latest one (age 0 is a
  duplicate of the latest), unchanged;
- ``race``: the counter the genuine sender will use next, with forged values, sent just before
  that genuine frame.

With SecOC (a sender given a :class:`dbc.secoc.FreshnessTransmitter`, the transmit side the
nodes use), genuine frames are secured; the attacker has the DBC, not the key: its frames
carry SecOC fields it chose (:func:`attacker_fields`: the freshness the sender uses next with a
MAC made under another key, random bytes, or the latest genuine frame's fields), ``forged``
frames start from the latest genuine frame's values with some changed, and two more kinds:

- ``bad_mac``: the next counter and freshness with the genuine values, a MAC from another key;
  or the latest genuine frame with bits of its MAC flipped;
- replays reach back :data:`MAX_SECOC_REPLAY_AGE` frames, every age in turn.

A silenced secured sender that restarts keeps its freshness (it never repeats for a key) and,
half of the time, resumes with a margin above it (as after a restart from a stored value), of
at most :data:`MAX_RESTART_MARGIN`: genuine frames then always lie within the 256 values the
receiver's reconstruction bridges, and its resynchronisation attempts never decide a genuine
frame's fate (they still run, at start and after every timeout).
"""

from __future__ import annotations

import random
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from dbc import e2e
from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import FreshnessTransmitter
from tests.helpers.rx_reference import (
    MessageRules,
    SecOcRules,
    cmac_truncated,
    keyed_cmac,
)

MS = 1_000_000
US = 1_000
CLASSIC_LENGTHS = tuple(range(9))
FD_LENGTHS = (12, 16, 20, 24, 32, 48, 64)
ALL_LENGTHS = CLASSIC_LENGTHS + FD_LENGTHS
MAX_REPLAY_AGE = 20
MAX_SECOC_REPLAY_AGE = 300
HISTORY_FRAMES = MAX_SECOC_REPLAY_AGE + 1  # what a sender keeps of its own frames
#: The attacker's own key: a MAC made with it is well formed and wrong.
ATTACKER_KEY = bytes(range(16))
_ATTACKER_CMAC = keyed_cmac(ATTACKER_KEY)
#: A restarted secured sender resumes up to this far above its last freshness value: less
#: than the 256 values an 8-bit truncated freshness bridges, so that no genuine frame is ever
#: refused (a larger jump is refused until the message times out: a test of its own).
MAX_RESTART_MARGIN = 200

Protect = Callable[[MessageRules, bytearray], None]
"""Writes a message's protection into a packed payload (E2E today)."""

_CODEC = Codec()


def e2e_protect(rules: MessageRules, data: bytearray) -> None:
    """The project's E2E Profile 1 protection of ``rules``' message (the counter is set)."""
    spec = _CODEC.e2e_spec(rules.name)
    assert spec is not None
    e2e.protect(spec, data)


def pack(rules: MessageRules, raws: dict[str, int], counter: int, protect: Protect) -> bytes:
    """A payload from raw signal values and an alive counter (``counter mod 15``), protected."""
    word = 0
    for f in rules.signals:
        word |= (raws[f.name] & f.mask) << f.start
    word |= (counter % rules.counter_modulus) << rules.counter.start
    data = bytearray(word.to_bytes(rules.length, "little"))
    protect(rules, data)
    return bytes(data)


def random_raws(rng: random.Random, rules: MessageRules, invalid_p: float = 0.0) -> dict[str, int]:
    """In-range raw values, range boundaries one time in five; validity bits 0 w.p. invalid_p."""
    raws: dict[str, int] = {}
    for f in rules.signals:
        low, high = f.raw_range()
        if f.name in rules.validity:
            raws[f.name] = 0 if rng.random() < invalid_p else 1
        elif rng.random() < 0.2:
            raws[f.name] = rng.choice((low, high))
        else:
            raws[f.name] = rng.randint(low, high)
    return raws


def out_of_range_raws(rng: random.Random, rules: MessageRules) -> dict[str, int]:
    """In-range values but one signal that has raw values outside its range: outside."""
    raws = random_raws(rng, rules)
    candidates = [f for f in rules.signals if f.raw_range() != (0, f.mask)]
    f = rng.choice(candidates)
    low, high = f.raw_range()
    first, last = f.raw_domain()
    tries = (low - 1, high + 1, first, last) if f.signed else (low - 1, high + 1, f.mask)
    outside = [r for r in tries if first <= r <= last and not low <= r <= high]
    raws[f.name] = rng.choice(outside)
    return raws


def junk_frame(rng: random.Random) -> Frame:
    extended = rng.random() < 0.5
    ident = rng.getrandbits(29) if extended else rng.getrandbits(11)
    return Frame(ident, rng.randbytes(rng.choice(ALL_LENGTHS)), extended)


def twin_frame(frame: Frame) -> Frame:
    """The same id number and payload in the other id format."""
    return Frame(frame.arbitration_id, frame.data, not frame.is_extended_id)


def wrong_length_frame(rng: random.Random, rules: MessageRules) -> Frame:
    n = rng.choice([k for k in ALL_LENGTHS if k != rules.length])
    return Frame(rules.frame_id, rng.randbytes(n), rules.extended)


def random_e2e_frame(rng: random.Random, rules: MessageRules, protect: Protect) -> Frame:
    """Random bytes with a correct CRC: the counter nibble is whatever the bytes say."""
    data = bytearray(rng.randbytes(rules.length))
    protect(rules, data)
    return Frame(rules.frame_id, bytes(data), rules.extended)


def bad_crc_frame(rng: random.Random, frame: Frame) -> Frame:
    data = bytearray(frame.data)
    for _ in range(rng.randint(1, 3)):
        bit = rng.randrange(8 * len(data))
        data[bit // 8] ^= 1 << (bit % 8)
    if bytes(data) == frame.data:
        data[0] ^= 0x01
    return Frame(frame.arbitration_id, bytes(data), frame.is_extended_id)


def mutated_frame(rng: random.Random, rules: MessageRules, frame: Frame, protect: Protect) -> Frame:
    """Signal bits flipped (never the CRC byte), then protected again."""
    data = bytearray(frame.data)
    for _ in range(rng.randint(1, 3)):
        bit = rng.randrange(8, 8 * len(data))
        data[bit // 8] ^= 1 << (bit % 8)
    protect(rules, data)
    return Frame(frame.arbitration_id, bytes(data), frame.is_extended_id)


def forged_frame(
    rng: random.Random,
    rules: MessageRules,
    counter: int,
    protect: Protect,
    invalid_p: float = 0.1,
) -> Frame:
    raws = random_raws(rng, rules, invalid_p)
    return Frame(rules.frame_id, pack(rules, raws, counter, protect), rules.extended)


def range_frame(rng: random.Random, rules: MessageRules, counter: int, protect: Protect) -> Frame:
    raws = out_of_range_raws(rng, rules)
    return Frame(rules.frame_id, pack(rules, raws, counter, protect), rules.extended)


def attacker_fields(
    rng: random.Random, secoc: SecOcRules, data: bytearray, next_freshness: int, latest: bytes
) -> None:
    """SecOC fields an attacker without the key writes into ``data`` (after the authentic PDU).

    Half of the time the best guess: the truncated freshness the sender uses next and a CMAC
    over it under :data:`ATTACKER_KEY`; else random bytes or the latest genuine frame's fields.
    """
    start, end = secoc.authentic_length, secoc.mac_offset + secoc.mac_bytes
    pick = rng.random()
    if pick < 0.5:
        data[start] = next_freshness & secoc.freshness_mask
        data[secoc.mac_offset : end] = cmac_truncated(secoc, _ATTACKER_CMAC, data, next_freshness)
    elif pick < 0.75:
        data[start:end] = rng.randbytes(end - start)
    else:
        data[start:end] = latest[start:end]


@dataclass
class GenuineSender:
    """The real sender of one message: counter +1 per frame (sent or lost), recent history.

    ``tx`` (SecOC on): every frame is secured with the next freshness value, a lost one too.
    """

    rules: MessageRules
    protect: Protect = e2e_protect
    counter: int = 0
    #: Frames that reached the bus, the latest last (what an attacker can record).
    history: deque[Frame] = field(default_factory=lambda: deque(maxlen=HISTORY_FRAMES))
    invalid_p: float = 0.0
    tx: FreshnessTransmitter | None = None
    #: The message's SecOC layout (read from the DBC) when ``tx`` is given.
    secoc: SecOcRules | None = field(init=False, default=None)
    #: Replays made so far (their ages cycle through 0..MAX_SECOC_REPLAY_AGE with SecOC).
    replays: int = 0
    #: With SecOC: the chance that a frame carries an out-of-range value (a faulty sender:
    #: authentic, so judged on its range after authentication).
    range_p: float = 0.0

    def __post_init__(self) -> None:
        if self.tx is not None:
            self.secoc = SecOcRules.from_dbc(self.rules.name)
            assert self.secoc is not None, f"{self.rules.name} is not secured"

    @property
    def freshness(self) -> int:
        """The freshness value of the last frame made (0 without SecOC)."""
        return 0 if self.tx is None else self.tx.latest

    @property
    def last_counter(self) -> int:
        return (self.counter - 1) % self.rules.counter_modulus

    def send(self, rng: random.Random) -> Frame:
        """The next frame, with random in-range values (with SecOC, out of range w.p.
        ``range_p``)."""
        if self.tx is not None and self.range_p and rng.random() < self.range_p:
            return self.send_raws(out_of_range_raws(rng, self.rules))
        return self.send_raws(random_raws(rng, self.rules, self.invalid_p))

    def send_raws(self, raws: dict[str, int]) -> Frame:
        """The next frame, with these raw values."""
        frame = Frame(
            self.rules.frame_id,
            pack(self.rules, raws, self.counter, self.protect),
            self.rules.extended,
        )
        if self.tx is not None:
            secured = self.tx.secure(frame)
            assert secured is not None
            frame = secured
        self.counter += 1
        self.history.append(frame)
        return frame

    def lose(self) -> None:
        """A frame sent and lost on the bus: the counter (and freshness) steps, nothing to
        record."""
        self.counter += 1
        if self.tx is not None:
            self.tx.latest += 1

    def restart(self, freshness_margin: int = 0) -> None:
        """The sender restarts from counter 0 (an ECU reset); its freshness goes on, from
        ``freshness_margin`` above the last value."""
        self.counter = 0
        if self.tx is not None:
            self.tx.latest += freshness_margin


ATTACK_KINDS = (
    "junk",
    "twin",
    "length",
    "random_e2e",
    "bad_crc",
    "mutated",
    "forged",
    "range",
    "replay",
)
SECOC_ATTACK_KINDS = (*ATTACK_KINDS, "bad_mac")


def _secoc_attack(
    rng: random.Random, kind: str, sender: GenuineSender, protect: Protect, stats: Traffic
) -> tuple[Frame, int | None] | None:
    """The SecOC variants of ``attack_frame`` (None: the kind is built as without SecOC)."""
    rules, secoc = sender.rules, sender.secoc
    assert secoc is not None
    if not sender.history:
        return None
    latest = sender.history[-1]
    next_freshness = sender.freshness + 1
    if kind == "replay":
        age = sender.replays % (MAX_SECOC_REPLAY_AGE + 1)
        sender.replays += 1
        age = min(age, len(sender.history) - 1)
        return sender.history[-1 - age], age
    if kind in ("forged", "range", "bad_mac", "race"):
        if kind == "range":
            raws = out_of_range_raws(rng, rules)
            counter = sender.counter
        else:
            # The latest genuine values, some of them changed (never for bad_mac).
            word = int.from_bytes(latest.data, "little")
            raws = {f.name: f.raw(word) for f in rules.signals}
            if kind != "bad_mac":
                drawn = random_raws(rng, rules, 0.1 if kind == "forged" else 0.0)
                for name in rng.sample(sorted(raws), rng.randint(1, len(raws))):
                    raws[name] = drawn[name]
            delta = rng.randrange(rules.counter_modulus) if kind == "forged" else 1
            if kind == "forged":
                stats.forged_deltas.add(delta)
            counter = sender.last_counter + delta
        data = bytearray(pack(rules, raws, counter, protect))
        if kind == "bad_mac" and rng.random() < 0.5:
            data = bytearray(latest.data)
            for _ in range(rng.randint(1, 3)):
                bit = rng.randrange(8 * secoc.mac_bytes)
                data[secoc.mac_offset + bit // 8] ^= 1 << (bit % 8)
        elif kind == "bad_mac":
            data[secoc.authentic_length] = next_freshness & secoc.freshness_mask
            end = secoc.mac_offset + secoc.mac_bytes
            data[secoc.mac_offset : end] = cmac_truncated(
                secoc, _ATTACKER_CMAC, data, next_freshness
            )
        else:
            attacker_fields(rng, secoc, data, next_freshness, latest.data)
        return Frame(rules.frame_id, bytes(data), rules.extended), None
    return None


def attack_frame(
    rng: random.Random,
    kind: str,
    sender: GenuineSender,
    protect: Protect,
    stats: Traffic | None = None,
) -> tuple[Frame, int | None]:
    """One attacker frame of ``kind`` against ``sender``'s message, and its replay age."""
    rules = sender.rules
    if sender.secoc is not None:
        made = _secoc_attack(rng, kind, sender, protect, stats or Traffic())
        if made is not None:
            return made
        if kind == "bad_mac":
            return junk_frame(rng), None
    elif kind == "bad_mac":
        kind = "mutated"  # an unsecured message has no MAC: its bits changed, re-protected
    latest = sender.history[-1] if sender.history else None
    if kind == "junk":
        return junk_frame(rng), None
    if kind == "length":
        return wrong_length_frame(rng, rules), None
    if kind == "random_e2e":
        return random_e2e_frame(rng, rules, protect), None
    if kind == "forged":
        delta = rng.randrange(rules.counter_modulus)
        return forged_frame(rng, rules, sender.last_counter + delta, protect), None
    if kind == "range":
        return range_frame(rng, rules, sender.counter, protect), None
    if latest is None:
        return junk_frame(rng), None
    if kind == "twin":
        return twin_frame(latest), None
    if kind == "bad_crc":
        return bad_crc_frame(rng, latest), None
    if kind == "mutated":
        return mutated_frame(rng, rules, latest, protect), None
    if kind == "replay":
        age = rng.randrange(min(len(sender.history), MAX_REPLAY_AGE + 1))
        return sender.history[-1 - age], age
    raise ValueError(kind)


@dataclass(frozen=True)
class Phase:
    """A stretch of traffic: attack rate (frames per ms) and mix, losses, silence, race."""

    name: str
    attack_per_ms: float = 0.0
    mix: tuple[tuple[str, float], ...] = tuple((k, 1.0) for k in ATTACK_KINDS)
    loss_p: float = 0.0
    silent: bool = False  # one sender (drawn) stops
    race: bool = False  # race-ahead before each genuine frame of one sender (drawn)


PHASES: tuple[tuple[Phase, float], ...] = (
    (Phase("clean"), 2.0),
    (Phase("lossy", loss_p=0.3), 1.5),
    (Phase("light", attack_per_ms=0.05, loss_p=0.02), 2.0),
    (Phase("errors", attack_per_ms=0.2, mix=(("bad_crc", 1), ("range", 1), ("length", 1))), 1.0),
    (Phase("heavy", attack_per_ms=8.0, mix=(("junk", 6), *((k, 0.5) for k in ATTACK_KINDS))), 1.0),
    (Phase("silence", attack_per_ms=0.02, silent=True), 1.0),
    (Phase("race", race=True), 1.0),
    (Phase("replay", attack_per_ms=0.15, mix=(("replay", 1.0),)), 1.5),
    (Phase("forged", attack_per_ms=0.15, mix=(("forged", 1.0),)), 1.5),
)


SECOC_PHASES: tuple[tuple[Phase, float], ...] = (
    *PHASES,
    (Phase("bad_mac", attack_per_ms=0.2, mix=(("bad_mac", 1.0),)), 1.0),
    # Garbage on the secured messages at 25x the rate that kept an E2E-only ECU in FAULT.
    (
        Phase(
            "flood",
            attack_per_ms=0.6,
            mix=tuple((k, 1.0) for k in ("random_e2e", "bad_crc", "length", "bad_mac", "forged")),
        ),
        1.0,
    ),
)
"""Phases with SecOC: the same, a bad-MAC phase and a garbage flood."""


@dataclass
class Traffic:
    """What the generator sent, for coverage assertions.

    ``current``: the kind of the frame yielded last ("genuine" or an attack kind; the
    generator is lazy, so a consumer reads it right after each frame), and ``freshness``: the
    full freshness value of that frame if it is a genuine secured one.
    """

    kinds: dict[str, int] = field(default_factory=dict)
    replay_ages: set[int] = field(default_factory=set)
    phases: dict[str, int] = field(default_factory=dict)
    forged_deltas: set[int] = field(default_factory=set)
    restart_margins: int = 0
    current: str = ""
    freshness: int = 0

    def count(self, kind: str) -> None:
        self.kinds[kind] = self.kinds.get(kind, 0) + 1
        self.current = kind


def receiver_traffic(
    seed: int,
    senders: list[GenuineSender],
    n_frames: int,
    stats: Traffic,
    protect: Protect = e2e_protect,
    jitter: float = 0.1,
    phases_table: tuple[tuple[Phase, float], ...] = PHASES,
) -> Iterator[tuple[int, Frame]]:
    """``n_frames`` (time ns, frame) of genuine senders under attack, in time order.

    Each sender sends at its DBC period with ``jitter`` (a fraction of the period); phases of
    50-400 ms change the attack (:data:`PHASES`). A silenced sender resumes with its counter
    continued or, one time in three, restarted at 0.
    """
    rng = random.Random(f"traffic:{seed}")
    periods = [s.rules.period_ns for s in senders]
    due = [rng.randrange(p) for p in periods]
    t = 0
    sent = 0
    phase, phase_end, target = phases_table[0][0], 0, 0
    phases, weights = zip(*phases_table, strict=True)
    while sent < n_frames:
        if t >= phase_end:
            if phase.silent and rng.random() < 1 / 3:
                margin = 0
                if senders[target].tx is not None and rng.random() < 0.5:
                    margin = rng.randint(1, MAX_RESTART_MARGIN)
                    stats.restart_margins += 1
                senders[target].restart(margin)
            phase = rng.choices(phases, weights)[0]
            phase_end = t + rng.randint(50, 400) * MS
            target = rng.randrange(len(senders))
            stats.phases[phase.name] = stats.phases.get(phase.name, 0) + 1
        i = min(range(len(senders)), key=due.__getitem__)
        sender, at = senders[i], due[i]
        # Attack frames in [t, at): their number has the phase's mean rate.
        if phase.attack_per_ms:
            mean = phase.attack_per_ms * (at - t) / MS
            n = int(mean) + (rng.random() < mean - int(mean))
            kinds, kind_weights = zip(*phase.mix, strict=True)
            for ti in sorted(rng.randrange(t, at) for _ in range(n)) if at > t else ():
                kind = rng.choices(kinds, kind_weights)[0]
                victim = rng.choice(senders)
                frame, age = attack_frame(rng, kind, victim, protect, stats)
                if age is not None:
                    stats.replay_ages.add(age)
                stats.count(kind)
                yield ti, frame
                sent += 1
        if phase.race and i == target:
            # The counter the real sender uses next, just before it.
            stats.count("race")
            if sender.secoc is not None and sender.history:
                yield at, attack_frame(rng, "race", sender, protect, stats)[0]
            else:
                yield at, forged_frame(rng, sender.rules, sender.counter, protect, invalid_p=0.0)
            sent += 1
        if phase.silent and i == target:
            pass
        elif rng.random() < phase.loss_p:
            sender.lose()
        else:
            frame = sender.send(rng)
            stats.count("genuine")
            stats.freshness = sender.freshness
            yield at, frame
            sent += 1
        t = at
        period = periods[i]
        due[i] = at + period + rng.randint(-int(period * jitter), int(period * jitter))
