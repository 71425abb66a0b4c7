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
"""

from __future__ import annotations

import random
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from dbc import e2e
from dbc.codec import Codec
from dbc.frame import Frame
from tests.helpers.rx_reference import MessageRules

MS = 1_000_000
US = 1_000
CLASSIC_LENGTHS = tuple(range(9))
FD_LENGTHS = (12, 16, 20, 24, 32, 48, 64)
ALL_LENGTHS = CLASSIC_LENGTHS + FD_LENGTHS
MAX_REPLAY_AGE = 20
HISTORY_FRAMES = 64  # what a sender keeps of its own frames (replays up to this age)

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
    outside = [r for r in (low - 1, high + 1, f.mask) if 0 <= r <= f.mask and not low <= r <= high]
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


@dataclass
class GenuineSender:
    """The real sender of one message: counter +1 per frame (sent or lost), recent history."""

    rules: MessageRules
    protect: Protect = e2e_protect
    counter: int = 0
    #: Frames that reached the bus, the latest last (what an attacker can record).
    history: deque[Frame] = field(default_factory=lambda: deque(maxlen=HISTORY_FRAMES))
    invalid_p: float = 0.0

    @property
    def last_counter(self) -> int:
        return (self.counter - 1) % self.rules.counter_modulus

    def send(self, rng: random.Random) -> Frame:
        """The next frame, with random in-range values."""
        return self.send_raws(random_raws(rng, self.rules, self.invalid_p))

    def send_raws(self, raws: dict[str, int]) -> Frame:
        """The next frame, with these raw values."""
        frame = Frame(
            self.rules.frame_id,
            pack(self.rules, raws, self.counter, self.protect),
            self.rules.extended,
        )
        self.counter += 1
        self.history.append(frame)
        return frame

    def lose(self) -> None:
        """A frame sent and lost on the bus: the counter steps, nothing to record."""
        self.counter += 1

    def restart(self) -> None:
        """The sender restarts from counter 0 (an ECU reset)."""
        self.counter = 0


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


def attack_frame(
    rng: random.Random, kind: str, sender: GenuineSender, protect: Protect
) -> tuple[Frame, int | None]:
    """One attacker frame of ``kind`` against ``sender``'s message, and its replay age."""
    rules = sender.rules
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


@dataclass
class Traffic:
    """What the generator sent, for coverage assertions."""

    kinds: dict[str, int] = field(default_factory=dict)
    replay_ages: set[int] = field(default_factory=set)
    phases: dict[str, int] = field(default_factory=dict)

    def count(self, kind: str) -> None:
        self.kinds[kind] = self.kinds.get(kind, 0) + 1


def receiver_traffic(
    seed: int,
    senders: list[GenuineSender],
    n_frames: int,
    stats: Traffic,
    protect: Protect = e2e_protect,
    jitter: float = 0.1,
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
    phase, phase_end, target = PHASES[0][0], 0, 0
    phases, weights = zip(*PHASES, strict=True)
    while sent < n_frames:
        if t >= phase_end:
            if phase.silent and rng.random() < 1 / 3:
                senders[target].restart()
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
                frame, age = attack_frame(rng, kind, victim, protect)
                if age is not None:
                    stats.replay_ages.add(age)
                stats.count(kind)
                yield ti, frame
                sent += 1
        if phase.race and i == target:
            # The counter the real sender uses next, just before it.
            stats.count("race")
            yield at, forged_frame(rng, sender.rules, sender.counter, protect, invalid_p=0.0)
            sent += 1
        if phase.silent and i == target:
            pass
        elif rng.random() < phase.loss_p:
            sender.lose()
        else:
            stats.count("genuine")
            yield at, sender.send(rng)
            sent += 1
        t = at
        period = periods[i]
        due[i] = at + period + rng.randint(-int(period * jitter), int(period * jitter))
