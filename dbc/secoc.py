"""AUTOSAR SecOC Profile 1 (24-bit truncated AES-128 CMAC, 8-bit truncated freshness value).

A message is secured when its ``SecOC_AuthenticatorBits`` attribute is above 0. Its layout,
read from the DBC by :func:`spec_for`:

- the *authentic PDU*: bytes ``0 .. n-1``, where the truncated freshness value starts (the
  message's E2E CRC, if any, must cover exactly these bytes: ``E2E_DataLength`` = n);
- ``<MESSAGE>_Freshness``: the ``SecOC_FreshnessBits`` least significant bits of the 64-bit
  freshness value, byte aligned (big-endian if longer than a byte);
- ``<MESSAGE>_MAC``: the first ``SecOC_AuthenticatorBits / 8`` bytes of the CMAC, in order (a
  big-endian signal, so its DBC value reads as those bytes).

The MAC is the AES-128 CMAC (``cryptography``'s, not a hand-written one) over the *data to
authenticate*: ``SecOC_DataID`` (2 bytes, big-endian) || authentic PDU || full freshness value
(8 bytes, big-endian).

Freshness: each secured message has one 64-bit counter per direction. A transmitter uses
``latest + 1`` for every frame (with a new key ``latest`` is 0, so the first frame carries 1).
A receiver rebuilds the full value from the latest value it accepted and the truncated one it
got, as SecOC's freshness manager does: ``upper(latest) | truncated`` if ``truncated`` is above
the latest value's truncated bits, else ``(upper(latest) + 1) | truncated``; it accepts a frame
only if that value is above ``latest`` (always so by construction, unless it leaves 64 bits)
and the MAC computed with it matches. So a frame replayed at any age carries a rebuilt value
that is not the one it was made with: its MAC fails. A value is only committed once the frame
has verified (:meth:`FreshnessReceiver.verify` leaves the freshness value as it is).

An unsynchronised receiver also tries further upper parts (:class:`FreshnessReceiver`), a MAC
each: those extra MACs are rationed in node time (a budget of :data:`RESYNC_ATTEMPTS` per
:data:`RESYNC_WINDOW_NS`), so frames anyone can send cost one MAC each, as they do a
synchronised receiver.

Everything here is pure (no clock, no file): where the freshness values are kept across runs
is the edge's business (``vbus.secoc_store``).
"""

from __future__ import annotations

import hmac
from collections.abc import Mapping
from dataclasses import dataclass

from cantools.database.can import Database, Message, Signal
from cryptography.hazmat.primitives.ciphers import algorithms
from cryptography.hazmat.primitives.cmac import CMAC

from dbc.e2e import message_attribute
from dbc.e2e import spec_for as e2e_spec_for
from dbc.errors import DatabaseError
from dbc.frame import Frame

__all__ = [
    "AUTHENTICATOR_BITS_ATTRIBUTE",
    "DATA_ID_ATTRIBUTE",
    "FRESHNESS_BITS_ATTRIBUTE",
    "FRESHNESS_MAX",
    "KEY_BYTES",
    "RESYNC_ATTEMPTS",
    "RESYNC_WINDOW_NS",
    "FreshnessReceiver",
    "FreshnessTransmitter",
    "SecOcContext",
    "SecOcSpec",
    "authenticator",
    "data_to_authenticate",
    "reconstruct_freshness",
    "secure_payload",
    "spec_for",
]

DATA_ID_ATTRIBUTE = "SecOC_DataID"
FRESHNESS_BITS_ATTRIBUTE = "SecOC_FreshnessBits"
AUTHENTICATOR_BITS_ATTRIBUTE = "SecOC_AuthenticatorBits"

#: AES-128: a key is 16 bytes.
KEY_BYTES = 16
#: Upper parts a receiver tries beyond the reconstructed one until its first frame verifies
#: (:class:`FreshnessReceiver`): bridges 64 x 256 frames of a transmitter that ran on.
RESYNC_ATTEMPTS = 64
#: Node time in which a receiver's resynchronisation budget (the extra MACs of
#: :data:`RESYNC_ATTEMPTS` upper parts) refills after a whole search (:class:`FreshnessReceiver`):
#: at most 640 extra MACs a second per message whatever arrives, and an authentic frame of a
#: sender that ran on resynchronises at most this long (and one period) after a flood of
#: forged frames ends.
RESYNC_WINDOW_NS = 100_000_000
#: The full freshness value is 64 bits (8 bytes in the data to authenticate).
FRESHNESS_MAX = (1 << 64) - 1
_FRESHNESS_BYTES = 8
_CMAC_BYTES = 16
#: The data of the CMAC whose bytes draw a receiver's probes (:class:`FreshnessReceiver`),
#: followed by the block's number (8 bytes BE): 26 bytes, no frame's data to authenticate
#: (data id, authentic PDU, freshness: at most 2 + 8 + 8 bytes here), and never sent.
_PROBE_LABEL = b"SecOC resync probe"
#: Bytes of a probe's draw (8 probes a CMAC).
_PROBE_BYTES = 2


@dataclass(frozen=True, slots=True)
class SecOcSpec:
    """SecOC configuration of one message, as read from the DBC.

    Attributes
    ----------
    message_name : str
    data_id : int
        16-bit SecOC data id (``SecOC_DataID``), the first 2 bytes authenticated.
    length : int
        Bytes of the secured frame (the DBC message length).
    authentic_length : int
        Bytes of the authentic PDU (bytes ``0 .. authentic_length - 1``).
    freshness_bits : int
        Truncated freshness value bits (``SecOC_FreshnessBits``; 8 in Profile 1).
    authenticator_bits : int
        Truncated MAC bits (``SecOC_AuthenticatorBits``; 24 in Profile 1).
    mac_offset : int
        First byte of the truncated MAC.
    freshness_signal, mac_signal : str
        The two signals' names.
    """

    message_name: str
    data_id: int
    length: int
    authentic_length: int
    freshness_bits: int
    authenticator_bits: int
    mac_offset: int
    freshness_signal: str
    mac_signal: str

    @property
    def freshness_bytes(self) -> int:
        """Bytes of the truncated freshness value."""
        return self.freshness_bits // 8

    @property
    def mac_bytes(self) -> int:
        """Bytes of the truncated MAC."""
        return self.authenticator_bits // 8


def _byte_span(signal: Signal) -> tuple[int, int] | None:
    """(first byte, byte count) of a byte-aligned unsigned integer signal, None otherwise.

    A little-endian signal is accepted only when it is one byte long (its bytes would not be
    in order otherwise); a big-endian (Motorola) one starts at its first byte's bit 7.
    """
    if signal.is_signed or signal.is_float or signal.length % 8 or signal.length == 0:
        return None
    count = signal.length // 8
    if signal.byte_order == "big_endian":
        if signal.start % 8 != 7:
            return None
        return signal.start // 8, count
    if count != 1 or signal.start % 8:
        return None
    return signal.start // 8, count


def _int_attribute(database: Database, message: Message, name: str) -> int:
    value = message_attribute(database, message, name)
    if value is None:
        return 0
    if not isinstance(value, int) or isinstance(value, bool):
        raise DatabaseError(f"{message.name}: {name} must be an integer, got {value!r}")
    return value


def spec_for(database: Database, message: Message) -> SecOcSpec | None:
    """Read the SecOC configuration of `message` from `database`.

    Returns
    -------
    SecOcSpec or None
        None if the message is not secured (``SecOC_AuthenticatorBits`` 0 or unset).

    Raises
    ------
    DatabaseError
        If the message is secured but its attributes or signals are missing, not byte aligned,
        do not follow each other, or its E2E CRC does not cover exactly the authentic PDU; or
        it is not secured but has the secured layout's ``<MESSAGE>_Freshness`` or
        ``<MESSAGE>_MAC``.
    """
    authenticator_bits = _int_attribute(database, message, AUTHENTICATOR_BITS_ATTRIBUTE)
    name = message.name
    if authenticator_bits == 0:
        # The fields' names are the secured layout's: unsecured, they would be plain signals
        # that no sender of a secured message gives (its first encode fails).
        fields = [s.name for s in message.signals if s.name in (f"{name}_Freshness", f"{name}_MAC")]
        if fields:
            raise DatabaseError(
                f"{name}: {AUTHENTICATOR_BITS_ATTRIBUTE} 0 (not secured), but it has the SecOC "
                f"fields {', '.join(fields)}"
            )
        return None
    freshness_bits = _int_attribute(database, message, FRESHNESS_BITS_ATTRIBUTE)
    data_id = _int_attribute(database, message, DATA_ID_ATTRIBUTE)
    if not 0 <= data_id <= 0xFFFF:
        raise DatabaseError(f"{name}: {DATA_ID_ATTRIBUTE} must be a 16-bit integer")
    if not (authenticator_bits % 8 == 0 and 8 <= authenticator_bits <= 8 * _CMAC_BYTES):
        raise DatabaseError(f"{name}: {AUTHENTICATOR_BITS_ATTRIBUTE} must be 8..128, whole bytes")
    if not (freshness_bits % 8 == 0 and 8 <= freshness_bits <= 8 * _FRESHNESS_BYTES):
        raise DatabaseError(f"{name}: {FRESHNESS_BITS_ATTRIBUTE} must be 8..64, whole bytes")
    try:
        freshness = message.get_signal_by_name(f"{name}_Freshness")
        mac = message.get_signal_by_name(f"{name}_MAC")
    except KeyError:
        raise DatabaseError(f"{name}: secured but has no {name}_Freshness / {name}_MAC") from None
    fresh_span, mac_span = _byte_span(freshness), _byte_span(mac)
    if fresh_span is None or mac_span is None:
        raise DatabaseError(f"{name}: SecOC fields must be byte-aligned unsigned integers")
    authentic_length = fresh_span[0]
    if not (
        fresh_span[1] * 8 == freshness_bits
        and mac_span[1] * 8 == authenticator_bits
        and mac_span[0] == authentic_length + fresh_span[1]
        and mac_span[0] + mac_span[1] <= message.length
        and authentic_length >= 1
    ):
        raise DatabaseError(
            f"{name}: SecOC layout must be authentic PDU, then {freshness_bits} freshness bits, "
            f"then {authenticator_bits} MAC bits"
        )
    e2e = e2e_spec_for(database, message)
    if e2e is not None and e2e.data_length != authentic_length:
        raise DatabaseError(
            f"{name}: E2E_DataLength {e2e.data_length} must be the authentic PDU's "
            f"{authentic_length} bytes (the CRC covers the authentic part only)"
        )
    other = [
        s.name
        for s in message.signals
        if s.name not in (freshness.name, mac.name) and _reaches_beyond(s, authentic_length)
    ]
    if other:
        raise DatabaseError(f"{name}: signals {other} lie outside the authentic PDU")
    return SecOcSpec(
        message_name=name,
        data_id=data_id,
        length=int(message.length),
        authentic_length=authentic_length,
        freshness_bits=freshness_bits,
        authenticator_bits=authenticator_bits,
        mac_offset=mac_span[0],
        freshness_signal=freshness.name,
        mac_signal=mac.name,
    )


def _reaches_beyond(signal: Signal, length: int) -> bool:
    """True if a signal has a bit at or after byte `length` (not authenticated)."""
    if signal.byte_order == "little_endian":
        return signal.start + signal.length > 8 * length
    # Motorola: the MSB at `start`, then down the byte and on to the next byte's bit 7.
    byte, bit = divmod(signal.start, 8)
    last = 8 * byte + (7 - bit) + signal.length - 1  # in MSB-first (sawtooth) numbering
    return last // 8 >= length


def _cipher(key: bytes) -> algorithms.AES:
    if not isinstance(key, bytes) or len(key) != KEY_BYTES:
        raise ValueError(f"a SecOC key is {KEY_BYTES} bytes (AES-128)")
    return algorithms.AES(key)


def data_to_authenticate(spec: SecOcSpec, payload: bytes, freshness: int) -> bytes:
    """``data id (2 bytes BE) || authentic PDU || full freshness value (8 bytes BE)``."""
    return (
        spec.data_id.to_bytes(2, "big")
        + bytes(payload[: spec.authentic_length])
        + freshness.to_bytes(_FRESHNESS_BYTES, "big")
    )


def _keyed(key: bytes) -> CMAC:
    """A CMAC context keyed once: each MAC is computed on a copy, cheaper than keying a new
    context per frame (docs/BENCHMARKS.md, "Measurements behind the code")."""
    return CMAC(_cipher(key))


def _cmac(keyed: CMAC, data: bytes) -> bytes:
    """The (whole, 16-byte) CMAC of `data`: every MAC this module computes."""
    mac = keyed.copy()
    mac.update(data)
    return mac.finalize()


def _mac(spec: SecOcSpec, keyed: CMAC, payload: bytes, freshness: int) -> bytes:
    """The truncated CMAC of `payload`'s authentic PDU with `freshness`."""
    return _cmac(keyed, data_to_authenticate(spec, payload, freshness))[: spec.mac_bytes]


def _secured(spec: SecOcSpec, keyed: CMAC, payload: bytes, freshness: int) -> bytes:
    """Authentic PDU || truncated freshness || truncated MAC || whatever follows the MAC."""
    start = spec.authentic_length
    truncated = (freshness & ((1 << spec.freshness_bits) - 1)).to_bytes(spec.freshness_bytes, "big")
    end = spec.mac_offset + spec.mac_bytes
    mac = _mac(spec, keyed, payload, freshness)
    return bytes(payload[:start]) + truncated + mac + bytes(payload[end:])


def authenticator(spec: SecOcSpec, key: bytes, payload: bytes, freshness: int) -> bytes:
    """The truncated MAC: the first ``spec.mac_bytes`` bytes of AES-128-CMAC(key, data).

    Parameters
    ----------
    spec : SecOcSpec
    key : bytes
        The 16-byte AES key.
    payload : bytes
        The frame (at least its authentic PDU, E2E counter and CRC already written).
    freshness : int
        The full freshness value, 0..2**64-1.
    """
    return _mac(spec, _keyed(key), payload, freshness)


def secure_payload(spec: SecOcSpec, key: bytes, payload: bytes, freshness: int) -> bytes:
    """The secured frame: authentic PDU || truncated freshness || truncated MAC || the rest."""
    if not 0 <= freshness <= FRESHNESS_MAX:
        raise ValueError(f"freshness {freshness} outside 64 bits")
    return _secured(spec, _keyed(key), payload, freshness)


def reconstruct_freshness(latest: int, truncated: int, bits: int) -> int:
    """The full freshness value a receiver rebuilds (SecOC's rule, module docstring).

    Parameters
    ----------
    latest : int
        The latest accepted full value (0 with a new key).
    truncated : int
        The received truncated value (its `bits` least significant bits).
    bits : int
        Truncated length in bits.

    Returns
    -------
    int
        Always above `latest`: ``upper | truncated`` when ``truncated`` exceeds the latest
        value's low bits, else the next upper part's ``(upper + 1) | truncated``.
    """
    mask = (1 << bits) - 1
    upper = latest & ~mask
    if truncated > latest & mask:
        return upper | truncated
    return (upper + (1 << bits)) | truncated


class FreshnessTransmitter:
    """The sending side of one secured message: a freshness counter and the key.

    Parameters
    ----------
    spec : SecOcSpec
    key : bytes
    latest : int
        The last value used (0 with a new key: the first frame carries 1).
    limit : int, optional
        The largest value that may be used: the edge persists a reservation before raising it
        (so a crash never reuses a value). None: no bound (in-memory runs).
    """

    __slots__ = ("_keyed", "exhausted", "latest", "limit", "spec")

    def __init__(
        self, spec: SecOcSpec, key: bytes, latest: int = 0, limit: int | None = None
    ) -> None:
        if not 0 <= latest <= FRESHNESS_MAX:
            raise ValueError(f"freshness {latest} outside 64 bits")
        self.spec = spec
        self._keyed = _keyed(key)
        self.latest = latest
        self.limit = limit
        #: Frames that could not be secured (the reservation or 64 bits ran out).
        self.exhausted = 0

    def secure(self, frame: Frame) -> Frame | None:
        """`frame` with the next freshness value and its MAC; None if no value is left.

        None (counted in :attr:`exhausted`) when the next value is above :attr:`limit` (the
        edge did not extend its reservation in time) or 64 bits: the frame must not be sent,
        since a value used twice would let a recorded frame be replayed.
        """
        value = self.latest + 1
        limit = self.limit
        if value > FRESHNESS_MAX or (limit is not None and value > limit):
            self.exhausted += 1
            return None
        self.latest = value
        data = _secured(self.spec, self._keyed, frame.data, value)
        return Frame(frame.arbitration_id, data, frame.is_extended_id)


class FreshnessReceiver:
    """The receiving side of one secured message: the latest accepted freshness value.

    Resynchronisation: an 8-bit truncated value bridges at most 256 frames, and a receiver
    that starts (or restarts, its state from a file) while its transmitter has run on for
    longer (the ECU keeps sending commands while the plant process restarts) would never
    accept a frame again. Until its first frame verifies, a receiver therefore also tries the
    next `resync_attempts` upper parts of the freshness value (``value + k * 256``), as
    SecOC's verification attempts do; after that, only the one value of the reconstruction
    rule. A node re-arms this with :meth:`resynchronise` once the message has timed out (the
    frames it missed may be more than 256).

    Each of those upper parts is one more MAC, and anyone on the bus can send CRC-valid frames
    on the message's id: without a bound, a flood of forged frames while unsynchronised (no
    sender yet, or after a timeout) would cost 65 MACs a frame, the receiving node's CPU. So
    the extra MACs are a budget in node time: a frame gets the search only when the budget is
    whole (``resync_attempts`` MACs), and a search that tried ``n`` of them spends ``n``, the
    budget refilling at ``resync_attempts`` per ``resync_window_ns``. A frame that fails its
    reconstructed value while the budget is short gets one *probe* instead: one upper part
    drawn from a keyed sequence (bytes of a CMAC of :data:`_PROBE_LABEL` and a block number,
    8 draws a CMAC), which no one without the key can predict; failing it too, the frame is
    refused (:attr:`search_refused`, counted in :attr:`searches_refused`). So whatever
    arrives, a receiver computes at most 2 1/8 MACs a frame (a synchronised one: 1) plus
    ``resync_attempts`` per ``resync_window_ns``. An authentic frame of a sender within 256
    values is never refused (its reconstructed value is always tried); one of a sender that
    ran on further resynchronises at its first frame once the budget is whole, at most
    ``resync_window_ns`` (and one period) after forged frames stop; and while they go on
    (timed to take every search, one a window suffices) each of its frames still has a
    1/``resync_attempts`` chance by its probe: with 64, half of such senders resynchronise
    within 44 frames, 99 % within 293 (2.9 s of a 10 ms message). Node time that goes back
    (a node that starts a new time base, as each stop of a series does) makes the budget
    whole. The price is a forgery chance `resync_attempts` times 2**-24 per searched frame
    (at most one a window) and twice 2**-24 per probed one (a replayed old frame still fails:
    every candidate is above ``latest``).

    Parameters
    ----------
    spec : SecOcSpec
    key : bytes
    latest : int
        The latest accepted value (0 with a new key: the first authentic frame is accepted).
    resync_attempts : int
        Extra upper parts tried before the first frame verifies (default
        :data:`RESYNC_ATTEMPTS`: 64 x 256 frames, 2.7 minutes of a 10 ms message).
    resync_window_ns : int
        Node time in which the budget of ``resync_attempts`` extra MACs refills (default
        :data:`RESYNC_WINDOW_NS`); 0: no bound (every unsynchronised frame searched).
    """

    __slots__ = (
        "_keyed",
        "_probe_block",
        "_probes",
        "_refill_ns",
        "_searched_ns",
        "accepted",
        "latest",
        "resync_attempts",
        "resync_window_ns",
        "search_refused",
        "searches_refused",
        "spec",
        "synchronised",
    )

    def __init__(
        self,
        spec: SecOcSpec,
        key: bytes,
        latest: int = 0,
        resync_attempts: int = RESYNC_ATTEMPTS,
        resync_window_ns: int = RESYNC_WINDOW_NS,
    ) -> None:
        if not 0 <= latest <= FRESHNESS_MAX:
            raise ValueError(f"freshness {latest} outside 64 bits")
        if resync_attempts < 0:
            raise ValueError("resync_attempts must be >= 0")
        if resync_window_ns < 0:
            raise ValueError("resync_window_ns must be >= 0")
        self.spec = spec
        self._keyed = _keyed(key)
        self.latest = latest
        self.resync_attempts = resync_attempts
        self.resync_window_ns = resync_window_ns
        #: False until a frame verified (the extra attempts apply until then).
        self.synchronised = False
        #: Frames that verified (and moved :attr:`latest` on).
        self.accepted = 0
        #: The last :meth:`verify` failed unsearched: unsynchronised, the budget short.
        self.search_refused = False
        #: Frames that :meth:`verify` refused unsearched since start.
        self.searches_refused = 0
        # The last search's node time (None: none yet) and how long its spending takes to
        # refill: the budget is short from the one for the other.
        self._searched_ns: int | None = None
        self._refill_ns = 0
        # The probes' draws not used yet, and the number of the next block to draw.
        self._probes = b""
        self._probe_block = 0

    def verify(self, data: bytes, now_ns: int) -> int | None:
        """The full freshness value of an authentic, fresh frame; None otherwise.

        The freshness value is left as it is (:meth:`commit` moves it on); an unsynchronised
        receiver's search spends its budget, and a refusal for want of it sets
        :attr:`search_refused` (class docstring). `data` must already have the message's
        length (the caller's length check comes first).

        Parameters
        ----------
        data : bytes
            The received frame's data.
        now_ns : int
            Node time of its arrival [ns]: when the budget was spent and refills.
        """
        self.search_refused = False
        spec = self.spec
        start = spec.authentic_length
        if len(data) != spec.length:
            return None
        truncated = int.from_bytes(data[start : start + spec.freshness_bytes], "big")
        value = reconstruct_freshness(self.latest, truncated, spec.freshness_bits)
        received = data[spec.mac_offset : spec.mac_offset + spec.mac_bytes]
        if value > FRESHNESS_MAX:
            return None
        if hmac.compare_digest(_mac(spec, self._keyed, data, value), received):
            return value
        attempts = 0 if self.synchronised else self.resync_attempts
        if attempts == 0:
            return None
        step = 1 << spec.freshness_bits
        searched = self._searched_ns
        if searched is not None and searched <= now_ns < searched + self._refill_ns:
            candidate = value + self._probe(attempts) * step
            if candidate <= FRESHNESS_MAX and hmac.compare_digest(
                _mac(spec, self._keyed, data, candidate), received
            ):
                return candidate
            self.search_refused = True
            self.searches_refused += 1
            return None
        found: int | None = None
        tried = 0
        for candidate in range(value + step, value + (attempts + 1) * step, step):
            if candidate > FRESHNESS_MAX:
                break
            tried += 1
            if hmac.compare_digest(_mac(spec, self._keyed, data, candidate), received):
                found = candidate
                break
        # The budget refills at `attempts` MACs per window: `tried` of them take their share.
        self._searched_ns = now_ns
        self._refill_ns = -(-tried * self.resync_window_ns // attempts)
        return found

    def _probe(self, attempts: int) -> int:
        """The next probe's upper part, 1..`attempts`, from the keyed sequence (class doc)."""
        if not self._probes:
            block = self._probe_block.to_bytes(8, "big")
            self._probes = _cmac(self._keyed, _PROBE_LABEL + block)
            self._probe_block += 1
        draw, self._probes = self._probes[:_PROBE_BYTES], self._probes[_PROBE_BYTES:]
        return 1 + int.from_bytes(draw, "big") % attempts

    def commit(self, freshness: int) -> None:
        """Take `freshness` (a value :meth:`verify` returned) as the latest accepted one."""
        if freshness > self.latest:
            self.latest = freshness
            self.accepted += 1
            self.synchronised = True

    def resynchronise(self) -> None:
        """Try the extra upper parts again until the next frame verifies (class docstring)."""
        self.synchronised = False

    def accept(self, data: bytes, now_ns: int) -> bool:
        """:meth:`verify`, then :meth:`commit` if it passed; True if the frame is authentic."""
        value = self.verify(data, now_ns)
        if value is None:
            return False
        self.commit(value)
        return True


#: Entry names of the freshness state: ``(message, "tx" | "rx")``.
Direction = str
TX: Direction = "tx"
RX: Direction = "rx"


class SecOcContext:
    """The SecOC state of one node: the key and its freshness counters (pure, in memory).

    A node asks for the :class:`FreshnessTransmitter` of each secured message it sends and the
    :class:`FreshnessReceiver` of each one it consumes; the edge reads and sets their values
    (``latest``, ``limit``) to keep them across runs.

    Parameters
    ----------
    key : bytes
        The 16-byte AES-128 key shared by both ends.
    initial : Mapping[tuple[str, str], int], optional
        Starting ``latest`` per ``(message, "tx" | "rx")`` (default 0: a new key).
    limits : Mapping[str, int], optional
        Starting transmit :attr:`FreshnessTransmitter.limit` per message (default: none).
    resync_attempts : int
        The receivers' :attr:`FreshnessReceiver.resync_attempts` (default
        :data:`RESYNC_ATTEMPTS`).
    resync_window_ns : int
        The receivers' :attr:`FreshnessReceiver.resync_window_ns` (default
        :data:`RESYNC_WINDOW_NS`).
    """

    def __init__(
        self,
        key: bytes,
        initial: Mapping[tuple[str, str], int] | None = None,
        limits: Mapping[str, int] | None = None,
        resync_attempts: int = RESYNC_ATTEMPTS,
        resync_window_ns: int = RESYNC_WINDOW_NS,
    ) -> None:
        _cipher(key)  # the key's length, checked once here
        self.resync_attempts = resync_attempts
        self.resync_window_ns = resync_window_ns
        self.key = key
        self._initial = dict(initial or {})
        self._limits = dict(limits or {})
        self.transmitters: dict[str, FreshnessTransmitter] = {}
        self.receivers: dict[str, FreshnessReceiver] = {}

    def transmitter(self, spec: SecOcSpec) -> FreshnessTransmitter:
        """The transmitter of `spec`'s message (made on first use, then the same one)."""
        name = spec.message_name
        tx = self.transmitters.get(name)
        if tx is None:
            tx = FreshnessTransmitter(
                spec, self.key, self._initial.get((name, TX), 0), self._limits.get(name)
            )
            self.transmitters[name] = tx
        return tx

    def receiver(self, spec: SecOcSpec) -> FreshnessReceiver:
        """The receiver of `spec`'s message (made on first use, then the same one)."""
        name = spec.message_name
        rx = self.receivers.get(name)
        if rx is None:
            rx = FreshnessReceiver(
                spec,
                self.key,
                self._initial.get((name, RX), 0),
                self.resync_attempts,
                self.resync_window_ns,
            )
            self.receivers[name] = rx
        return rx

    def values(self) -> dict[tuple[str, str], int]:
        """The latest value of every counter made so far, by ``(message, direction)``."""
        out = {(name, TX): tx.latest for name, tx in self.transmitters.items()}
        out.update({(name, RX): rx.latest for name, rx in self.receivers.items()})
        return out
