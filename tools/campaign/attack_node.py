"""The attacker of :mod:`tools.campaign.attacks` as a node, and the watch on its receiver.

:class:`Attacker` sees every frame on the bus and sends what its :class:`Attack` says (the
attacks are described in :mod:`tools.campaign.attacks`); it knows the DBC (E2E Profile 1's CRC and
counter are public) and not the SecOC key. :class:`Watch` wraps the receiver and tells, frame
by frame, whether it accepted a frame of the attacker: by identity, as the simulated bus
delivers the very object a node sent (a replay is a new object with an old frame's bytes).
"""

from __future__ import annotations

import heapq
import math
import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, get_args

from dbc.codec import Codec
from dbc.errors import FrameError
from dbc.frame import Frame
from tools.campaign.inject import bad_crc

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
ATTACK_KINDS: tuple[AttackKind, ...] = tuple(k for k in get_args(AttackKind) if k != "none")
"""Every attack, in the order of :data:`AttackKind` (``none`` is no attack)."""
SECURED = frozenset({"BRAKE_PRESSURE_CMD", "BRAKE_DEMAND"})
"""The messages SecOC protects (the DBC's; the attacks on the others are not judged)."""
REPLAY_AGES = tuple(range(1, 15))
"""Every alive-counter distance of E2E Profile 1 (counter 0..14, modulus 15)."""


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
        The receiver (or the fault injector around the plant).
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
        """The receiver's (the injector's: the plant's stop)."""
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
