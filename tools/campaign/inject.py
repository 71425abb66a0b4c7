"""Perturbations on the sending side: content faults, timing impairments, random frames.

Everything here is a node (docs/INTERFACES.md, "Nodes") or wraps one, so the same code runs on
the simulated bus and, under the wall clock, on a real bus against any ECU:

- :class:`ContentFault` rewrites the frames of one message inside a time window: a frozen alive
  counter, a corrupted CRC, a sensor that stops (frames suppressed), replayed old frames. Frames
  are rewritten through the DBC (raw signal values), never by byte offset.
- :class:`tools.campaign.send_impairment.SendImpairment` (its own module) applies a
  :class:`vbus.timing.MessageProfile` (loss, bursts, duplicates, latency, jitter) with the
  simulated bus's own model, where the bus is real and cannot do it for us.
- :class:`FaultInjector` hosts the plant behind those two and records what a test bench sees of
  the ECU (its ``ECU_STATUS`` frames, each believed only if it passes brake-plant's checks of
  the stream, :class:`tools.common.ecu_readiness.StatusStream`) and of the vehicle (the plant
  trace).
- :class:`FuzzNode` sends random frames (random ids, lengths, payloads; bad CRCs; E2E-valid
  frames with out-of-range values; replays), up to a flood at full bus rate.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol, cast

from dbc import e2e
from dbc.codec import Codec
from dbc.errors import FrameError
from dbc.frame import Frame
from plant.config import PlantConfig
from plant.node import TraceSample
from tools.campaign.send_impairment import SendImpairment
from tools.common.ecu_readiness import StatusStream

FaultKind = Literal["none", "frozen-counter", "crc", "sensor-stop", "replay"]
FAULT_KINDS: tuple[FaultKind, ...] = ("none", "frozen-counter", "crc", "sensor-stop", "replay")


def _raw(codec: Codec, frame: Frame) -> tuple[str, dict[str, int]]:
    name = codec.message_name(frame.arbitration_id)
    if name is None:
        raise FrameError(f"unknown id 0x{frame.arbitration_id:x}")
    message = codec.database.get_message_by_name(name)
    values = message.decode(frame.data, decode_choices=False, scaling=False)
    assert isinstance(values, dict)  # not a container message
    return name, {k: int(cast("int", v)) for k, v in values.items()}


def _rebuild(codec: Codec, name: str, raw: dict[str, int], *, protect: bool) -> Frame:
    message = codec.database.get_message_by_name(name)
    data = bytearray(message.encode(raw, scaling=False, strict=False))
    spec = codec.e2e_spec(name)
    if protect and spec is not None:
        e2e.protect(spec, data)
    return Frame(message.frame_id, bytes(data), bool(message.is_extended_frame))


def with_counter(codec: Codec, frame: Frame, counter: int) -> Frame:
    """``frame`` with its alive counter set to ``counter`` and a valid CRC."""
    name, raw = _raw(codec, frame)
    spec = codec.e2e_spec(name)
    if spec is None:
        return frame
    raw[spec.counter_signal] = counter
    return _rebuild(codec, name, raw, protect=True)


def bad_crc(codec: Codec, frame: Frame) -> Frame:
    """``frame`` with a CRC that does not match (every other bit unchanged)."""
    name, raw = _raw(codec, frame)
    spec = codec.e2e_spec(name)
    if spec is None:
        return frame
    raw[spec.crc_signal] = (raw[spec.crc_signal] + 1) % 256
    return _rebuild(codec, name, raw, protect=False)


def out_of_range(codec: Codec, name: str, rng: random.Random, counter: int) -> Frame:
    """An E2E-valid frame of ``name`` whose signals decode outside their DBC ranges.

    Every signal whose raw range extends beyond its DBC range gets a raw value out there; the
    CRC and counter are valid, so only the receiver's range check can catch it.
    """
    message = codec.database.get_message_by_name(name)
    spec = codec.e2e_spec(name)
    raw: dict[str, int] = {}
    for sig in message.signals:
        top = (1 << (sig.length - 1)) - 1 if sig.is_signed else (1 << sig.length) - 1
        high = None if sig.maximum is None else round((sig.maximum - sig.offset) / sig.scale)
        low = 0 if sig.minimum is None else round((sig.minimum - sig.offset) / sig.scale)
        in_range = min(max(low, 0), top)
        raw[sig.name] = rng.randint(high + 1, top) if high is not None and high < top else in_range
    if spec is not None:
        raw[spec.counter_signal] = counter % spec.counter_modulus
    return _rebuild(codec, name, raw, protect=True)


@dataclass(frozen=True, slots=True)
class ContentFault:
    """A fault of one message's content inside ``[start_ns, end_ns)``.

    Parameters
    ----------
    kind
        ``frozen-counter``: the alive counter stays at its value before the window;
        ``crc``: the CRC is wrong; ``sensor-stop``: the frames are not sent;
        ``replay``: the frame sent ``replay_age`` frames earlier is sent instead.
    message
        The affected message (``WHEEL_SPEED``: the ECU's input).
    start_ns, end_ns
        The window (plant time).
    rate
        Probability that a frame in the window is affected (1: all of them).
    replay_age
        How many frames back a replayed frame is (``replay`` only).
    """

    kind: FaultKind = "none"
    message: str = "WHEEL_SPEED"
    start_ns: int = 0
    end_ns: int = 0
    rate: float = 1.0
    replay_age: int = 7


class _Faulter:
    """Applies one :class:`ContentFault`; counts what it did to frames."""

    def __init__(self, fault: ContentFault, codec: Codec, rng: random.Random) -> None:
        self.fault = fault
        self._codec = codec
        self._rng = rng
        self._id = codec.frame_id(fault.message)
        self._history: list[Frame] = []
        self._frozen: int | None = None
        self.affected: list[int] = []  # times of frames faulted (suppressed ones included)
        #: (output time, frame) of every bad frame sent (a suppressed one is none): which of
        #: them were lost before the bus is then known by time and identity.
        self.sent_bad: list[tuple[int, Frame]] = []

    def apply(self, frame: Frame, now_ns: int) -> Frame | None:
        affected = len(self.affected)
        out = self._apply(frame, now_ns)
        if out is not None and len(self.affected) > affected:
            self.sent_bad.append((now_ns, out))
        return out

    def _apply(self, frame: Frame, now_ns: int) -> Frame | None:
        f = self.fault
        if f.kind == "none" or frame.arbitration_id != self._id:
            return frame
        history = self._history
        inside = f.start_ns <= now_ns < f.end_ns
        if not inside or (f.rate < 1.0 and self._rng.random() >= f.rate):
            history.append(frame)
            del history[: -f.replay_age - 1]
            if not inside:
                self._frozen = None
            return frame
        self.affected.append(now_ns)
        if f.kind == "sensor-stop":
            return None
        if f.kind == "crc":
            return bad_crc(self._codec, frame)
        if f.kind == "replay":
            return history[0] if history else bad_crc(self._codec, frame)
        if self._frozen is None:
            last = history[-1] if history else frame
            decoded = self._codec.decode(last)
            self._frozen = int(decoded.counter or 0)
        return with_counter(self._codec, frame, self._frozen)


#: ``ECU_STATUS`` frames a :class:`Recording` keeps at most (some 150 bytes each: 10 MB), 1.8
#: hours of the DBC's status every 100 ms, and 11 minutes even at 10 ms, against a simulated
#: stop's 30 s at most (the plant's ``MAX_RUN_S``) and a bus case's ``--max-s`` (30 s by
#: default). Past it a status that passes the stream's checks is refused, counted in
#: :attr:`Recording.status_beyond_limit`: a stranger flooding a consistent stream (E2E is no
#: authentication, ``ECU_STATUS`` carries no MAC) cannot grow it, and the case is one judged
#: on refused statuses.
STATUS_RECORDS_MAX = 65_536


@dataclass
class StatusRecord:
    """One ``ECU_STATUS`` frame as the injector received it."""

    t_ns: int
    state: str
    rejected: int
    faults: tuple[str, ...]


@dataclass
class Recording:
    """What the injector saw of a run (plain data: it goes into the case's JSON)."""

    #: The ``ECU_STATUS`` frames believed: each decoded and its alive counter followed the
    #: stream's (:class:`tools.common.ecu_readiness.StatusStream`). The criteria read these.
    status: list[StatusRecord] = field(default_factory=list)
    #: ``ECU_STATUS`` frames that did not decode (a bad CRC, length or range), not recorded.
    bad_status: int = 0
    #: ``ECU_STATUS`` frames that decoded but whose alive counter repeated the previous one's
    #: or jumped beyond the largest step (a replayed or forged frame with a stale counter, or
    #: the ECU's own next frame after one), not recorded.
    status_out_of_sequence: int = 0
    #: ``ECU_STATUS`` frames that passed the checks once :attr:`status` held
    #: :data:`STATUS_RECORDS_MAX`: not recorded.
    status_beyond_limit: int = 0
    commands: int = 0
    wheel_speed_sent: list[int] = field(default_factory=list)

    @property
    def status_refused(self) -> int:
        """Every ``ECU_STATUS`` received and not recorded (not believed, or beyond the
        limit)."""
        return self.bad_status + self.status_out_of_sequence + self.status_beyond_limit


class Plant(Protocol):
    """What :class:`FaultInjector` needs of the plant it hosts: a node that finishes (a
    :class:`plant.node.PlantNode`, or one wrapped, e.g. onto running alive counters)."""

    @property
    def finished(self) -> bool:
        """The stop is over."""
        ...

    def next_deadline_ns(self) -> int | None:
        """When the plant next wants a tick."""
        ...

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Frames to send at ``now_ns``."""
        ...

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Frames to send in answer to ``frame``."""
        ...


class FaultInjector:
    """The plant node behind content faults and (optionally) send-side impairments.

    A node: host it instead of the plant. It records every ``ECU_STATUS`` it receives that
    passes the checks of the stream (:class:`tools.common.ecu_readiness.StatusStream`: E2E and
    the alive counter, the rule brake-plant's readiness applies) and counts the others; and the
    send time of every ``WHEEL_SPEED`` that left it.

    Parameters
    ----------
    plant
        The plant (its trace sink is the caller's business): its frames are faulted as it
        sends them.
    codec
        Shared codec.
    fault
        The content fault.
    impairment
        Send-side impairments (None on the simulated bus, which impairs frames itself).
    seed
        Seed of the fault's random stream.
    max_delta_counter
        Largest alive-counter step of an ``ECU_STATUS`` believed (the plant's
        :attr:`plant.config.PlantConfig.max_delta_counter`; None: the default plant's).

    Raises
    ------
    ValueError
        ``max_delta_counter`` outside the counter's range.
    """

    def __init__(
        self,
        plant: Plant,
        codec: Codec,
        fault: ContentFault | None = None,
        impairment: SendImpairment | None = None,
        seed: int = 0,
        max_delta_counter: int | None = None,
    ) -> None:
        self.plant = plant
        self._codec = codec
        self._faulter = _Faulter(fault or ContentFault(), codec, random.Random(f"fault:{seed}"))
        self._impair = impairment
        self._status_id = codec.frame_id("ECU_STATUS")
        if max_delta_counter is None:
            max_delta_counter = PlantConfig().max_delta_counter
        self._status_stream = StatusStream(codec, max_delta_counter)
        self._cmd_id = codec.frame_id("BRAKE_PRESSURE_CMD")
        self._ws_id = codec.frame_id("WHEEL_SPEED")
        self.recording = Recording()

    def follow_status(self, stream: StatusStream) -> None:
        """Judge the next ``ECU_STATUS`` against ``stream``'s alive-counter reference (a bus
        case's readiness, which heard the ECU before the stop: :meth:`StatusStream.follow`)."""
        self._status_stream.follow(stream)

    @property
    def finished(self) -> bool:
        """The plant's stop."""
        return self.plant.finished

    @property
    def fault_times_ns(self) -> list[int]:
        """Send times of the frames the content fault affected."""
        return self._faulter.affected

    def lost_fault_times_ns(self, lost: Iterable[tuple[int, Frame]]) -> list[int]:
        """Send times of the bad frames among ``lost``: frames lost before the bus, each with
        its output time (:attr:`vbus.result.SimResult.lost`,
        :attr:`tools.campaign.send_impairment.SendImpairment.lost`).
        A bad frame is known by that time and by identity: a replayed frame is an earlier
        frame's object, sent (or lost) again at another time."""
        bad = {(t, id(frame)) for t, frame in self._faulter.sent_bad}
        return [t for t, frame in lost if (t, id(frame)) in bad]

    def next_deadline_ns(self) -> int | None:
        """The plant's deadline or the next delayed frame, whichever is first."""
        times = [self.plant.next_deadline_ns()]
        if self._impair is not None:
            times.append(self._impair.next_release_ns())
        present = [t for t in times if t is not None]
        return min(present) if present else None

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Tick the plant if due; release delayed frames."""
        out: list[Frame] = []
        due = self.plant.next_deadline_ns()
        if due is not None and due <= now_ns:
            out = self.plant.on_tick(now_ns)
        return self._send(out, now_ns)

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Record ``ECU_STATUS`` frames; give the plant every frame."""
        if not frame.is_extended_id and frame.arbitration_id == self._status_id:
            self._record_status(frame, now_ns)
        elif not frame.is_extended_id and frame.arbitration_id == self._cmd_id:
            self.recording.commands += 1
        return self._send(self.plant.on_frame(frame, now_ns), now_ns)

    def _send(self, frames: list[Frame], now_ns: int) -> list[Frame]:
        faulted = [g for f in frames if (g := self._faulter.apply(f, now_ns)) is not None]
        if self._impair is not None:
            self._impair.submit(faulted, now_ns)
            faulted = self._impair.release(now_ns)
        sent = self.recording.wheel_speed_sent
        sent.extend(now_ns for f in faulted if f.arbitration_id == self._ws_id)
        return faulted

    def _record_status(self, frame: Frame, now_ns: int) -> None:
        decoded = self._status_stream.check(frame)
        if isinstance(decoded, str):
            if decoded in ("repeated", "counter"):
                self.recording.status_out_of_sequence += 1
            else:
                self.recording.bad_status += 1
            return
        if len(self.recording.status) >= STATUS_RECORDS_MAX:
            self.recording.status_beyond_limit += 1
            return
        signals = decoded.signals
        faults = tuple(k for k in sorted(signals) if k.startswith("Fault") and signals[k] == 1)
        self.recording.status.append(
            StatusRecord(now_ns, str(signals["EcuState"]), int(signals["RejectedFrames"]), faults)
        )


TraceSink = Callable[[TraceSample], None]


class FuzzNode:
    """A node that sends random frames from ``start_ns`` to ``end_ns``, one every ``gap_ns``.

    Kinds, drawn per frame (weights in ``mix``): ``random`` (a random id among ``ids``, random
    length 0..8 and payload; on an E2E-protected id the CRC is made wrong), ``range`` (an
    E2E-valid frame with out-of-range values), ``replay`` (a frame recorded from the bus
    earlier, unchanged), ``length`` (a protected id with a wrong length). ``gap_ns`` at or
    below one frame time is a flood at full bus rate. Every frame sent is counted per id and kind
    in :attr:`sent`, so a test knows what each receiver must reject.
    """

    def __init__(
        self,
        codec: Codec,
        ids: Sequence[int],
        seed: int,
        *,
        gap_ns: int = 1_000_000,
        start_ns: int = 0,
        end_ns: int = 2**62,
        mix: dict[str, float] | None = None,
    ) -> None:
        self._codec = codec
        self._ids = list(ids)
        self._rng = random.Random(f"fuzz:{seed}")
        self._gap = max(1, gap_ns)
        self._next = start_ns
        self._end = end_ns
        self._mix = mix or {"random": 0.7, "range": 0.1, "replay": 0.1, "length": 0.1}
        self._seen: list[Frame] = []
        self._protected = [
            m.name for m in codec.database.messages if codec.e2e_spec(m.name) is not None
        ]
        self.sent: dict[tuple[int, str], int] = {}

    def next_deadline_ns(self) -> int | None:
        """The next random frame, None after ``end_ns``."""
        return self._next if self._next < self._end else None

    def on_tick(self, now_ns: int) -> list[Frame]:
        """One random frame; back on the ``gap_ns`` grid (never a catch-up burst)."""
        self._next += ((now_ns - self._next) // self._gap + 1) * self._gap
        kinds = list(self._mix)
        kind = self._rng.choices(kinds, weights=[self._mix[k] for k in kinds])[0]
        frame = self._make(kind)
        key = (frame.arbitration_id, kind)
        self.sent[key] = self.sent.get(key, 0) + 1
        return [frame]

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Keep a few recent real frames to replay."""
        if len(self._seen) < 256:
            self._seen.append(frame)
        else:
            self._seen[self._rng.randrange(256)] = frame
        return []

    def _make(self, kind: str) -> Frame:
        rng, codec = self._rng, self._codec
        if kind == "replay" and self._seen:
            return rng.choice(self._seen)
        if kind == "range":
            name = rng.choice(self._protected)
            return out_of_range(codec, name, rng, rng.randrange(16))
        if kind == "length":
            name = rng.choice(self._protected)
            message = codec.database.get_message_by_name(name)
            n = rng.choice([k for k in range(9) if k != message.length])
            return Frame(message.frame_id, rng.randbytes(n))
        ident = rng.choice(self._ids)
        data = rng.randbytes(rng.randint(0, 8))
        known = codec.message_name(ident)
        if known is not None and codec.e2e_spec(known) is not None:
            data = self._wrong_crc(known, data)
        return Frame(ident, data)

    def _wrong_crc(self, name: str, data: bytes) -> bytes:
        spec = self._codec.e2e_spec(name)
        assert spec is not None
        if len(data) != spec.length or not e2e.check(spec, data):
            return data
        # A random payload with a matching CRC (1 in 256) is indistinguishable from a real
        # frame; make it wrong so the receiver's count is exactly predictable.
        buffer = bytearray(data)
        buffer[spec.offset] ^= 0xFF
        return bytes(buffer)
