"""Whether the ECU on the bus is ready for a stop, judged from what it sends.

``brake-plant`` waits for a ready ECU before its first stop (``--wait-ecu-s``). A stranger on
the bus can send frames too, so one frame never makes the ECU ready:

- ``ECU_STATUS`` must form an E2E-consistent stream: :data:`READY_STATUS_FRAMES` frames in a
  row, each with a valid CRC, length and range, its alive counter 1..``max_delta_counter``
  above the previous one's (:func:`dbc.e2e.counter_status`), each saying STANDBY or ACTIVE
  and no FAULT since the previous one (``FaultSinceLastStatus`` 0: a FAULT too short for the
  state to show). A frame that fails a check is rejected (counted in
  :attr:`EcuReadiness.status_rejected` by reason) and the run starts again; so does a frame
  saying INIT or FAULT, or a FAULT since the previous frame (not a rejection).
  The run has to keep the ECU's pace: a frame less than half ``ECU_STATUS``'s DBC period after
  the previous one of the run is rejected (``early``) and ends it, so a forger cannot make a run
  of its own in a burst between two of the ECU's frames (a FAULT or INIT ECU's next frame is
  then out of sequence, and the stop would already run). The run also has to be current: an
  ECU whose last status is older than the status timeout
  (``command_timeout_factor`` times ``ECU_STATUS``'s DBC period, the rule the plant applies to
  commands) is not ready, whatever it said before it went silent, and after such a silence a
  new run starts.
  E2E is not authentication: it stops a one-off injected or replayed frame, and a replayed
  pair, but a forger who sends its own consistent stream (or replays a recorded run of
  frames) cannot be told from the ECU. ``ECU_STATUS`` carries no MAC (its 8 bytes are full),
  so without SecOC the ECU's identity cannot be proven.
- With SecOC, readiness also rests on an authenticated frame: a ``BRAKE_PRESSURE_CMD`` that
  verified (freshness and MAC) less than the plant's command timeout ago, the same test that
  makes the plant's hydraulics follow the ECU's command. A real ECU in STANDBY sends one per
  control step (per ``WHEEL_SPEED``, which the parked plant keeps sending); a forged status
  stream alone never makes the ECU ready.

Between stops no :class:`plant.node.PlantNode` runs, so the commands are verified here, with
the receiver of the plant's :class:`dbc.secoc.SecOcContext`: the one every stop's node verifies
with. An authentic command moves its freshness value on as a stop's node would, so the first
command of the next stop verifies as the next one of the stream; one that fails changes
nothing (:meth:`dbc.secoc.FreshnessReceiver.accept`). While a stop runs, its node verifies and
the series reports each command that verified (:meth:`EcuReadiness.authenticated`).

Why three status frames: two is the least that has a counter to check; with three, neither a
one-off frame nor a replayed pair of recorded ones is enough, and a frame injected into the
ECU's own stream (a STANDBY among its INIT frames) ends the run rather than completes it: the
ECU's next frame says INIT, or is out of sequence after the injected one. More would only delay
the start: the status comes every 100 ms (the DBC's cycle time), so three take 0.2 s after the
first of them, against ``--wait-ecu-s``' 10 s.
"""

from __future__ import annotations

from dbc.codec import Codec
from dbc.e2e import CounterStatus, counter_status
from dbc.errors import CrcError, FrameError, LengthError, RangeError
from dbc.frame import Decoded, Frame
from dbc.schedule import cycle_time_ns
from dbc.secoc import FreshnessReceiver
from plant.config import PlantConfig
from plant.node import command_timeout_ns

#: ``ECU_STATUS`` frames in a row, E2E-consistent and ready, before the ECU counts as ready.
READY_STATUS_FRAMES = 3

#: The ``EcuState`` values of an ECU that supervises the plant healthily.
READY_STATES = ("STANDBY", "ACTIVE")

#: Why a command verified between stops was rejected (:attr:`EcuReadiness.commands_rejected`).
COMMAND_REJECTIONS = ("crc", "length", "auth", "resync")

#: Why a status frame was rejected: its checks (:meth:`dbc.codec.Codec.decode`) and counter.
STATUS_REJECTIONS = ("crc", "length", "range", "repeated", "counter", "early")


class StatusStream:
    """The checks of an ``ECU_STATUS`` stream that do not depend on what a frame says: it
    decodes (CRC, length and range: :meth:`dbc.codec.Codec.decode`) and its alive counter is
    1..``max_delta_counter`` above the previous frame's (:func:`dbc.e2e.counter_status`). As in
    Profile 1 a frame that decoded is the new reference whatever its counter; one that did not
    leaves the reference as it was (its counter is not to be trusted).

    One rule for every reader of the ECU's status (:class:`EcuReadiness`, the jitter suite's
    injector): a frame that a forger forges with a valid CRC but a stale, repeated or frozen
    counter is refused by all of them alike. It is not authentication: a replay 12 to 14
    frames old steps 1 to 3 on the counter and passes, as does a forger's next counter.

    Parameters
    ----------
    codec
        The shared codec (``ECU_STATUS`` must be E2E protected in its DBC).
    max_delta_counter
        Largest accepted alive-counter step (the plant's, :class:`plant.config.PlantConfig`).

    Raises
    ------
    ValueError
        ``ECU_STATUS`` not E2E protected, ``max_delta_counter`` outside the counter's range.
    """

    def __init__(self, codec: Codec, max_delta_counter: int) -> None:
        spec = codec.e2e_spec("ECU_STATUS")
        if spec is None:
            raise ValueError("ECU_STATUS must be E2E protected in the DBC")
        if not 1 <= max_delta_counter < spec.counter_modulus:
            raise ValueError(f"max_delta_counter must be 1..{spec.counter_modulus - 1}")
        self._codec = codec
        self._modulus = spec.counter_modulus
        self._max_delta = max_delta_counter
        self._last_counter: int | None = None

    def follow(self, other: StatusStream) -> None:
        """Take ``other``'s reference counter: a reader that starts listening part way (the
        injector at a stop's start) judges the next frame against the stream as ``other`` saw
        it, not as a first frame, which any counter would pass."""
        self._last_counter = other._last_counter

    def check(self, frame: Frame) -> Decoded | str:
        """``frame`` decoded if it passes, else why it was refused: ``crc``, ``range``,
        ``length`` (it did not decode), ``repeated`` or ``counter`` (its alive counter: the same
        as the previous frame's, or more than ``max_delta_counter`` above it)."""
        try:
            decoded = self._codec.decode(frame)
        except CrcError:
            return "crc"  # its counter is not to be trusted: the reference stays
        except RangeError:
            return "range"
        except (LengthError, FrameError):
            return "length"
        counter = decoded.counter
        assert counter is not None  # a protected message (checked in __init__)
        status = counter_status(self._last_counter, counter, self._modulus, self._max_delta)
        self._last_counter = counter  # Profile 1: the new reference whatever the result
        if status is CounterStatus.REPEATED:
            return "repeated"
        if status is CounterStatus.WRONG_SEQUENCE:
            return "counter"
        return decoded


def status_timeout_ns(config: PlantConfig, codec: Codec) -> int:
    """How long a ready status holds: ``command_timeout_factor`` times ``ECU_STATUS``'s nominal
    period (the DBC's ``GenMsgCycleTime``), as :func:`plant.node.command_timeout_ns` for the
    commands."""
    return config.command_timeout_factor * cycle_time_ns(codec, "ECU_STATUS", None)


class EcuReadiness:
    """The ECU's readiness from its ``ECU_STATUS`` and, with SecOC, its commands (module
    docstring). Pure: frames and their receive times in, nothing out.

    Parameters
    ----------
    codec
        The shared codec (``ECU_STATUS`` must be E2E protected in its DBC).
    max_delta_counter
        Largest accepted alive-counter step (the plant's, :class:`plant.config.PlantConfig`).
    command_timeout_ns
        An authenticated command older than this no longer makes the ECU ready (the plant's
        command timeout, :func:`plant.node.command_timeout_ns`).
    status_timeout_ns
        A run of status frames whose last one is older than this no longer makes the ECU
        ready (:func:`status_timeout_ns`).
    command_receiver
        SecOC on: the plant's ``BRAKE_PRESSURE_CMD`` receiver (None: SecOC off, the status
        alone decides).
    status_frames
        :data:`READY_STATUS_FRAMES` by default.

    Raises
    ------
    ValueError
        ``ECU_STATUS`` not E2E protected, ``max_delta_counter`` outside the counter's range,
        ``status_frames`` below 1, ``status_timeout_ns`` not positive.
    """

    def __init__(
        self,
        codec: Codec,
        max_delta_counter: int,
        command_timeout_ns: int,
        status_timeout_ns: int,
        command_receiver: FreshnessReceiver | None = None,
        status_frames: int = READY_STATUS_FRAMES,
    ) -> None:
        #: The checks of the status frames (their alive-counter reference included).
        self.status_stream = StatusStream(codec, max_delta_counter)
        if status_frames < 1:
            raise ValueError("status_frames must be at least 1")
        if status_timeout_ns <= 0:
            raise ValueError("status_timeout_ns must be positive")
        self._codec = codec
        self._timeout_ns = command_timeout_ns
        self._status_timeout_ns = status_timeout_ns
        # The least spacing of a run's frames: half the DBC period (a real ECU's jitter is far
        # less; a burst is far closer).
        self._min_spacing_ns = cycle_time_ns(codec, "ECU_STATUS", None) // 2
        self._receiver = command_receiver
        self._needed = status_frames
        self.status_id = (codec.frame_id("ECU_STATUS"), False)
        self.command_id = (codec.frame_id("BRAKE_PRESSURE_CMD"), False)
        #: Ready status frames in a row, the last one included.
        self._run = 0
        #: Receive time of the last status frame of the run (None: none yet).
        self._last_status_ns: int | None = None
        #: Receive time of the last authenticated command (None: none yet).
        self._authenticated_ns: int | None = None
        # The authenticated command whose timeout re-armed the receiver's resynchronisation.
        self._resynced_for: int | None = None
        #: Status frames rejected, by reason (:data:`STATUS_REJECTIONS`).
        self.status_rejected: dict[str, int] = dict.fromkeys(STATUS_REJECTIONS, 0)
        #: Commands verified here (between stops) and rejected, by reason: ``crc`` and
        #: ``length`` (checked first, as the plant's node does, so that junk costs no MAC) and
        #: ``auth`` (freshness or MAC).
        self.commands_rejected: dict[str, int] = dict.fromkeys(COMMAND_REJECTIONS, 0)

    @classmethod
    def of_plant(
        cls,
        config: PlantConfig,
        codec: Codec,
        command_receiver: FreshnessReceiver | None = None,
    ) -> EcuReadiness:
        """The readiness the plant of ``config`` waits for: its ``max_delta_counter``, its
        command timeout (:func:`plant.node.command_timeout_ns`) and the status timeout of the
        same rule (:func:`status_timeout_ns`); ``command_receiver`` as in the class."""
        return cls(
            codec,
            config.max_delta_counter,
            command_timeout_ns(config, codec),
            status_timeout_ns(config, codec),
            command_receiver,
        )

    def ready(self, now_ns: int) -> bool:
        """True if the ECU counts as ready at ``now_ns`` (module docstring)."""
        if self._run < self._needed:
            return False
        last = self._last_status_ns
        if last is None or now_ns >= last + self._status_timeout_ns:
            return False  # gone silent: what it said last no longer holds
        if self._receiver is None:
            return True
        at = self._authenticated_ns
        return at is not None and now_ns < at + self._timeout_ns

    def on_frame(self, frame: Frame, now_ns: int, parked: bool) -> None:
        """Take any frame received at ``now_ns``: an ``ECU_STATUS`` always
        (:meth:`on_status`), a ``BRAKE_PRESSURE_CMD`` while ``parked``, no stop running
        (:meth:`on_idle_command`); nothing else."""
        key = (frame.arbitration_id, frame.is_extended_id)
        if key == self.status_id:
            self.on_status(frame, now_ns)
        elif parked and key == self.command_id:
            self.on_idle_command(frame, now_ns)

    def on_status(self, frame: Frame, now_ns: int) -> None:
        """Take an ``ECU_STATUS`` frame received at ``now_ns``: extend the run of ready frames,
        or end it."""
        decoded = self.status_stream.check(frame)
        if isinstance(decoded, str):
            self._reject(decoded)
        elif (
            self._run
            and self._last_status_ns is not None
            and now_ns - self._last_status_ns < self._min_spacing_ns
        ):
            self._reject("early")
        elif (
            decoded.signals.get("EcuState") in READY_STATES
            and decoded.signals.get("FaultSinceLastStatus") == 0
        ):
            last = self._last_status_ns
            if last is not None and now_ns - last >= self._status_timeout_ns:
                self._run = 0  # after a silence: a new run, of frames that are all current
            self._run += 1
            self._last_status_ns = now_ns
        else:
            self._run = 0  # INIT, FAULT or a FAULT since the last: consistent, not ready

    def on_idle_command(self, frame: Frame, now_ns: int) -> None:
        """A ``BRAKE_PRESSURE_CMD`` while no stop runs: verified with the plant's receiver
        (SecOC on; without SecOC nothing is done, a command proves nothing)."""
        receiver = self._receiver
        if receiver is None:
            return
        last = self._authenticated_ns
        if last is not None and now_ns >= last + self._timeout_ns and self._resynced_for != last:
            # As a stop's node does once its commands timed out: the ECU may have run on
            # further than the truncated freshness value bridges. Once per gap.
            receiver.resynchronise()
            self._resynced_for = last
        try:
            self._codec.decode(frame)
        except CrcError:
            self.commands_rejected["crc"] += 1
            return
        except RangeError:
            pass  # authenticated first, as the plant's node does (a forged one is an auth failure)
        except FrameError:
            self.commands_rejected["length"] += 1
            return
        if receiver.accept(frame.data, now_ns):
            self._authenticated_ns = now_ns
        else:
            self.commands_rejected["resync" if receiver.search_refused else "auth"] += 1

    def authenticated(self, now_ns: int) -> None:
        """A stop's node accepted an authenticated command at ``now_ns``."""
        self._authenticated_ns = now_ns

    def rejections(self) -> str | None:
        """What the checks rejected, by message and reason, in one line
        (``"ECU_STATUS rejected: counter 2, crc 1"``); None: nothing was."""
        said = [
            f"{what} rejected: " + ", ".join(f"{reason} {n}" for reason, n in counts.items() if n)
            for what, counts in (
                ("ECU_STATUS", self.status_rejected),
                ("BRAKE_PRESSURE_CMD between stops", self.commands_rejected),
            )
            if sum(counts.values())
        ]
        return "; ".join(said) if said else None

    def _reject(self, reason: str) -> None:
        self.status_rejected[reason] += 1
        self._run = 0
