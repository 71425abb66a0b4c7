"""Receive supervision of one consumed message: E2E, alive counter, timeout, range, validity.

Pure: the receive time is an argument, nothing here reads a clock. One :class:`RxSupervisor`
per consumed message. The checks, in order, for each received frame:

1. length, CRC, range: the codec raises :class:`~dbc.errors.LengthError`,
   :class:`~dbc.errors.CrcError`, :class:`~dbc.errors.RangeError`; for a SecOC-secured
   message the node verifies freshness and MAC (:mod:`dbc.secoc`) after length and CRC and
   before anything else (a frame failing it is an ``AUTH`` rejection);
2. alive counter (AUTOSAR E2E Profile 1 semantics; the modulus is the DBC counter maximum + 1,
   15 for Profile 1's 0..14): ``delta = (received - last) mod modulus``; ``delta == 0`` is a
   repeated (stale or duplicated) frame; ``1 <= delta <= max_delta_counter`` is accepted
   (``delta > 1``: frames were lost);
   ``delta > max_delta_counter`` is a counter error (a replayed old frame lands here too).
   A frame with ``delta == 0`` whose bytes differ from the frame that set the reference is no
   duplicate but a *conflict*: two senders on one id, as when a spoofer sends the next counter
   just before the genuine frame, which then arrives repeated (dropped as a duplicate, every
   genuine frame would be, and the spoofer's values used unnoticed);
   As in Profile 1 the reference is resynchronised to the received counter after a counter
   error, otherwise one lost burst would fail every later frame; the first frame after start
   is accepted with any counter;
3. validity: a signal declared invalid by its sender (``WheelSpeedValid = 0``...) is rejected.

Every rejected frame is counted (:attr:`RxSupervisor.rejected`) and updates no signal and no
receive time (so it cannot feed the timeout); only the E2E counter reference follows Profile 1
as stated above (a frame that passed CRC and counter but is invalid still advances it: the E2E
layer accepted it).

Qualification: one rejected frame does not fail the message. A single lost pair, duplicate or
corrupted frame is a bus event a production ECU rides through on its last good data; failing
on it hands a locked wheel to the driver for ``recovery_frames`` frames (the study measured
metres of stopping distance at 1 % loss). A message is *failed* when

- (a) it *times out*: ``now - last_valid >= timeout_ns`` (threshold included). A sensor that
  stops lands here, and one that repeats its last frame byte for byte (a repeated frame is not
  valid); the failure also reports the reasons of the frames rejected since the last valid one
  (such a frozen sender shows as timeout + counter). A counter that freezes while the values
  change is a conflict at every frame, and trips the error window (b) first. Time comes first: a
  frame received at or after the timeout instant is judged once the timeout is registered, as an
  error of the failure if it is one (on a hostile bus, below, a garbage frame then adds
  nothing), or
- (b) the *error window* trips: more than ``max_errors_in_window`` of the last
  ``error_window_frames`` received frames of the message were errors. Errors are CRC, LENGTH,
  RANGE, INVALID, COUNTER and CONFLICT rejections. A REPEATED frame (delta 0, the same bytes;
  a secured frame's authentic PDU the same) is a duplicate: counted, dropped, and it takes a
  window slot, but it is not an error (a bus-level repeat says nothing bad about the sender; a
  sender that only repeats is caught by the timeout). The failure reports the error reasons in
  the window.

Hostile bus (``integrity_errors_qualify`` False, what the ECU sets for a SecOC-secured
message when SecOC is on): CRC, LENGTH and AUTH rejections are counted (and reported as a
timeout's context) but take no window slot and never restart a recovery. Anyone on the bus can
make such frames at will, and a frame that fails them cannot be the sender's (a CAN controller
drops a corrupted frame before software sees it): with them in the window, about 25 garbage
frames a second kept the ECU in FAULT although every genuine frame arrived on time. A message
that really stops arriving valid still fails by its timeout.

This is AUTOSAR's E2E state machine (E2E_SM) reduced to its error criterion: the window is
``WindowSize``, ``max_errors_in_window`` is ``MaxErrorStateValid``, every Profile 1 status
takes a window slot and only E2E_P_ERROR-like results (here also a wrong sequence) count as
errors; E2E_SM's ``MinOkState*`` counts are replaced by the timeout, and its INVALID -> VALID
transition by ``recovery_frames`` consecutive valid frames (``MinOkStateInit``): an error
or a new timeout (registered once per last valid frame) during recovery restarts the count, a
duplicate neither advances nor restarts it. On recovery
the window is cleared, as E2E_SM clears its status on re-initialisation. Before its first
valid frame a message is *missing* (not failed: the ECU is still initialising).

The timeout and the counter rule together set what a message rides through. The defaults
(``max_delta_counter`` 3, ``timeout_factor`` 4) tolerate two consecutive lost frames: the frame
after them steps the counter by 3 and is accepted, three periods after the last valid one,
before the timeout at four; three lost frames are a timeout. (With Profile 1's customary
``MaxDeltaCounter`` 2 the frame after a lost pair would be a wrong sequence, and at a 3-period
timeout a 2 % independent loss alone would fault the ECU about once per 10 s stop.)
"""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field

from dbc.codec import Decoded
from dbc.e2e import CounterStatus, counter_status
from ecu.errors import require

COUNTER_MODULUS = 15
"""Default alive-counter modulus: E2E Profile 1 counts 0..14 (the DBC's ``*_Counter`` range)."""


class Reason(enum.Enum):
    """Why a frame was rejected, or a message failed."""

    CRC = "crc"
    LENGTH = "length"
    RANGE = "range"
    INVALID = "invalid"  # validity bit 0
    REPEATED = "repeated"  # counter delta 0, the same bytes: a duplicate
    # counter delta 0 with other bytes: a second sender on the id (a spoofer that sent the next
    # counter before the genuine frame)
    CONFLICT = "conflict"
    COUNTER = "counter"  # counter jump > max_delta_counter
    TIMEOUT = "timeout"
    AUTH = "auth"  # SecOC: MAC or freshness verification failed
    # SecOC, unsynchronised: the reconstructed freshness value failed and the resynchronisation
    # budget was short, so no further value was tried (dbc.secoc.FreshnessReceiver)
    RESYNC = "resync"


ERROR_REASONS: frozenset[Reason] = frozenset(
    {
        Reason.CRC,
        Reason.LENGTH,
        Reason.RANGE,
        Reason.INVALID,
        Reason.COUNTER,
        Reason.CONFLICT,
        Reason.AUTH,
        Reason.RESYNC,
    }
)
"""Rejections that count against the error window (a REPEATED duplicate does not)."""

INTEGRITY_REASONS: frozenset[Reason] = frozenset(
    {Reason.CRC, Reason.LENGTH, Reason.AUTH, Reason.RESYNC}
)
"""Rejections anyone on the bus can cause: outside the window on a hostile bus (module doc)."""

FAULT_BIT: Mapping[Reason, str] = {
    Reason.CRC: "FaultCrc",
    # A frame of the wrong length cannot be E2E-checked over its declared payload: integrity.
    Reason.LENGTH: "FaultCrc",
    Reason.RANGE: "FaultRange",
    # An invalid measurement is a value the ECU cannot use, like one outside its range.
    Reason.INVALID: "FaultRange",
    Reason.REPEATED: "FaultCounter",
    Reason.COUNTER: "FaultCounter",
    Reason.CONFLICT: "FaultCounter",
    Reason.TIMEOUT: "FaultRxTimeout",
    # An unauthentic frame is an integrity failure, as a bad CRC (it also has its own count,
    # ECU_STATUS.AuthFailures).
    Reason.AUTH: "FaultCrc",
    Reason.RESYNC: "FaultCrc",  # a frame that did not authenticate, as AUTH
}
"""Which ``ECU_STATUS`` fault bit reports each reason."""


@dataclass(frozen=True, slots=True)
class SupervisionConfig:
    """Supervision parameters of one message.

    Parameters
    ----------
    period_ns
        Expected receive period.
    timeout_factor
        Timeout = ``timeout_factor * period_ns`` (default 4; threshold included, so a frame
        due exactly four periods after the last valid one is already late).
    max_delta_counter
        Largest accepted counter step (default 3: two lost frames are tolerated).
    recovery_frames
        Consecutive valid frames that end a failure (default 5).
    validity_signals
        Signals that must be 1 for the frame to be valid.
    counter_modulus
        Alive-counter modulus (the codec's, from the DBC counter range).
    error_window_frames
        Received frames the error window looks back on (default 10, E2E_SM ``WindowSize``).
    max_errors_in_window
        Errors tolerated in the window (default 2, E2E_SM ``MaxErrorStateValid``); one more
        fails the message. 0 fails on the first error (no qualification).
    integrity_errors_qualify
        True (default): CRC, LENGTH and AUTH rejections are window errors. False (a hostile
        bus, SecOC on): they are counted only (module docstring).
    """

    period_ns: int
    timeout_factor: int = 4
    max_delta_counter: int = 3
    recovery_frames: int = 5
    validity_signals: tuple[str, ...] = ()
    counter_modulus: int = COUNTER_MODULUS
    error_window_frames: int = 10
    max_errors_in_window: int = 2
    integrity_errors_qualify: bool = True

    def __post_init__(self) -> None:
        require(self.period_ns > 0, "period_ns must be positive")
        require(self.timeout_factor >= 1, "timeout_factor must be at least 1")
        require(
            1 <= self.max_delta_counter < self.counter_modulus,
            "max_delta_counter must be in [1, counter_modulus - 1]",
        )
        require(self.recovery_frames >= 1, "recovery_frames must be at least 1")
        require(self.error_window_frames >= 1, "error_window_frames must be at least 1")
        require(
            0 <= self.max_errors_in_window < self.error_window_frames,
            "max_errors_in_window must be in [0, error_window_frames - 1]",
        )

    @property
    def timeout_ns(self) -> int:
        """Receive timeout [ns]."""
        return self.timeout_factor * self.period_ns


@dataclass(slots=True)
class RxSupervisor:
    """Supervision state of one consumed message (mutable; owned by the node)."""

    config: SupervisionConfig
    last_counter: int | None = None
    #: The bytes of the frame that set :attr:`last_counter` (a repeat of other bytes conflicts).
    last_data: bytes = b""
    last_valid_ns: int | None = None
    good_streak: int = 0
    #: Reasons of the current failure; empty when the message is healthy.
    faults: set[Reason] = field(default_factory=set)
    rejected: dict[Reason, int] = field(default_factory=lambda: {r: 0 for r in Reason})
    #: The last ``error_window_frames`` received frames: None if valid, else the rejection.
    window: deque[Reason | None] = field(default_factory=deque)
    #: Rejections since the last valid frame (what a timeout reports as its context).
    since_valid: set[Reason] = field(default_factory=set)
    # config.timeout_ns, computed once.
    _timeout_ns: int = field(init=False, repr=False, compare=False, default=0)
    # The last valid frame's time whose timeout has been registered: once per valid frame.
    _timed_out_of: int | None = field(init=False, repr=False, compare=False, default=None)

    def __post_init__(self) -> None:
        self.window = deque(self.window, maxlen=self.config.error_window_frames)
        self._timeout_ns = self.config.timeout_ns

    @property
    def window_errors(self) -> int:
        """Errors (:data:`ERROR_REASONS`) among the frames in the window."""
        return sum(1 for r in self.window if r in ERROR_REASONS)

    @property
    def failed(self) -> bool:
        """True while a failure awaits recovery."""
        return bool(self.faults)

    def reject(self, reason: Reason) -> None:
        """Count a frame rejected before its counter could be read (CRC, length, auth, resync,
        range)."""
        self._rejected(reason)

    def accept(self, decoded: Decoded, now_ns: int, data: bytes) -> Reason | None:
        """Check counter and validity of a frame that decoded cleanly.

        Parameters
        ----------
        decoded
            The frame as decoded by the codec (length, CRC and range already passed).
        now_ns
            Receive time [ns].
        data
            The frame's bytes, a secured frame's authentic PDU (a repeated counter with other
            bytes is a conflict).

        Returns
        -------
        Reason or None
            None if the frame is valid (the caller may then use its signals), else the reason
            it was rejected (already counted; the message is failed only if qualified).
        """
        self.update(now_ns)  # a timeout reached before this frame counts first
        config = self.config
        reason: Reason | None = None
        counter = decoded.counter
        if counter is not None:
            last, self.last_counter = self.last_counter, counter
            previous, self.last_data = self.last_data, data
            status = counter_status(last, counter, config.counter_modulus, config.max_delta_counter)
            if status is CounterStatus.REPEATED:
                reason = Reason.REPEATED if data == previous else Reason.CONFLICT
            elif status is CounterStatus.WRONG_SEQUENCE:
                reason = Reason.COUNTER
        if reason is None:
            signals = decoded.signals
            for name in config.validity_signals:
                if signals[name] != 1:
                    reason = Reason.INVALID
                    break
        if reason is not None:
            self._rejected(reason)
            return reason
        self.window.append(None)
        self.since_valid.clear()
        self.last_valid_ns = now_ns
        if self.faults:
            self.good_streak += 1
            if self.good_streak >= self.config.recovery_frames:
                self.faults.clear()
                self.good_streak = 0
                # A recovered message starts afresh: errors before the failure are history.
                self.window.clear()
        return None

    def _rejected(self, reason: Reason) -> None:
        self.rejected[reason] += 1
        self.since_valid.add(reason)
        if reason in INTEGRITY_REASONS and not self.config.integrity_errors_qualify:
            return  # a hostile bus: garbage neither fails the message nor delays its recovery
        self.window.append(reason)
        if reason not in ERROR_REASONS:
            return  # a duplicate: neither an error nor a good frame
        if self.faults:
            # Already failed: the error belongs to this failure and restarts the recovery.
            self.faults.add(reason)
            self.good_streak = 0
        elif self.window_errors > self.config.max_errors_in_window:
            self._fail({r for r in self.window if r in ERROR_REASONS})

    def _fail(self, reasons: set[Reason]) -> None:
        self.faults.update(reasons)
        self.good_streak = 0

    def timeout_at_ns(self) -> int | None:
        """The instant this message times out if nothing valid arrives, None if missing."""
        if self.last_valid_ns is None:
            return None
        return self.last_valid_ns + self._timeout_ns

    def update(self, now_ns: int) -> None:
        """Register a timeout reached at ``now_ns`` (threshold included)."""
        # Registered once per last valid frame, also while already failed by an earlier
        # timeout: a message that times out again during its recovery restarts the count.
        deadline = self.timeout_at_ns()
        if deadline is not None and now_ns >= deadline and self._timed_out_of != self.last_valid_ns:
            self._timed_out_of = self.last_valid_ns
            self._fail({Reason.TIMEOUT} | self.since_valid)

    def timed_out(self, now_ns: int) -> bool:
        """True when no valid frame arrived for at least the timeout."""
        deadline = self.timeout_at_ns()
        return deadline is not None and now_ns >= deadline

    @property
    def missing(self) -> bool:
        """True before the first valid frame."""
        return self.last_valid_ns is None

    def healthy(self, now_ns: int) -> bool:
        """Received, not timed out, and no failure awaiting recovery."""
        self.update(now_ns)
        return not self.missing and not self.faults and not self.timed_out(now_ns)
