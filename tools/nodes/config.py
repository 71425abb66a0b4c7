"""What both node command lines share: their configuration error, the DBC they load and its
flag, their parser's bus and scheduling flags, and how they host their node on the bus."""

from __future__ import annotations

import argparse
import io
import math
from typing import Any

import cantools
from cantools.database import Database
from cantools.database.can.signal import Signal

from dbc.codec import Codec
from dbc.errors import DbcError
from dbc.secoc import SecOcContext
from tools.common.cli_args import WHEEL_SPEED_PERIOD_MS
from vbus.cli_common import (
    StopRequest,
    add_bus_arguments,
    add_scheduling_arguments,
    run_node,
    warn_in_process_bus,
)
from vbus.errors import one_line
from vbus.input_file import read_regular_file
from vbus.node import Node
from vbus.secoc_store import SecOcHost, SecOcPersistence, warn_unauthenticated
from vbus.wall import WallStats

#: The largest DBC file read (bytes): the shipped one is 16 KiB, a whole car's a few MiB.
DBC_MAX_BYTES = 32 << 20

#: The most characters of a parser's message shown: a syntax error quotes its whole line.
REASON_MAX_CHARS = 200


#: A flag signal: the nodes send both 0 and 1.
_FLAG = (0.0, 1.0)

#: What the nodes send without clamping it into the DBC's range, by (message, signal): a
#: ``--dbc`` whose range of one of these does not contain it would fail at the first encode.
#: (Every Profile 1 CRC takes all of [0, 255] too: :func:`contract_problems` adds them.) The
#: rest values a receiving node acts on are among them: the ECU's 0 bar and the plant's
#: released pedal (0 bar with ``PedalPressed`` 0) and standing wheel and car (0 rad/s, 0 m/s),
#: sent as they are while parked, clamped up to a minimum above 0 within a stop, would show a
#: pressure nobody applies or a locked wheel turning. The ranges of the other signals are the
#: DBC's to narrow: the plant refuses a run whose start speed or pedal these cannot carry
#: (:func:`plant.node.wire_range_problems`) and sends a measurement beyond them at the range's
#: end, invalid (:mod:`plant.sensors`); the nodes clamp the logger's ground truth and
#: estimates, the command's upper end and the counts' into the DBC's range, encode a
#: value-table signal by its names (the table is the shipped one) and wrap E2E counters at the
#: DBC's maximum. (SecOC freshness and MAC fields are written raw: they take
#: every value of their bits, which :func:`contract_problems` adds too.)
SENT_RANGES: dict[tuple[str, str], tuple[float, float]] = {
    ("BRAKE_PRESSURE_CMD", "AbsActive"): _FLAG,
    ("BRAKE_PRESSURE_CMD", "PressureCmdInvalid"): _FLAG,
    ("BRAKE_PRESSURE_CMD", "PressureCmd"): (0.0, 0.0),  # clamped into [0, its maximum]
    ("WHEEL_SPEED", "WheelSpeedValid"): _FLAG,
    ("WHEEL_SPEED", "VehicleSpeedValid"): _FLAG,
    ("WHEEL_SPEED", "WheelSpeed"): (0.0, 0.0),  # clamped into [0, its maximum]
    ("WHEEL_SPEED", "VehicleSpeed"): (0.0, 0.0),  # clamped into [0, its maximum]
    ("LONG_ACCEL", "LongAccelValid"): _FLAG,
    ("BRAKE_DEMAND", "PedalPressed"): _FLAG,
    ("BRAKE_DEMAND", "DriverPressure"): (0.0, 0.0),  # clamped into [0, its maximum]
    ("ECU_STATUS", "FaultSinceLastStatus"): _FLAG,
    ("ECU_STATUS", "FaultRxTimeout"): _FLAG,
    ("ECU_STATUS", "FaultCrc"): _FLAG,
    ("ECU_STATUS", "FaultCounter"): _FLAG,
    ("ECU_STATUS", "FaultRange"): _FLAG,
    ("ECU_STATUS", "RejectedFrames"): (0.0, 0.0),  # saturating at its maximum
    ("ECU_STATUS", "AuthFailures"): (0.0, 0.0),  # saturating at its maximum
    ("ECU_SPEED_ESTIMATE", "ReferenceSpeedValid"): _FLAG,
    ("ECU_SPEED_ESTIMATE", "WheelUsed"): _FLAG,
    ("ECU_SPEED_ESTIMATE", "SampleCounter"): (0.0, 14.0),  # a Profile 1 alive counter
}

#: The values of a Profile 1 CRC byte.
_CRC_RANGE = (0.0, 255.0)

#: The ``GenMsgCycleTime`` [ms] each message whose period a node reads must have, within both
#: ends: the schedule a sender keeps and a receiver's timeout supervision (``timeout_factor``
#: or ``command_timeout_factor`` periods) rest on it. The control loop's messages take the
#: ``WHEEL_SPEED`` periods ``--wheel-speed-period-ms`` takes and the study covers (1-20 ms):
#: ``LONG_ACCEL`` is sent in ``WHEEL_SPEED``'s tick and fused with it, ``BRAKE_PRESSURE_CMD``'s
#: is the nominal one command per ``WHEEL_SPEED`` by which the plant times a silent ECU out
#: (4 periods: 80 ms at most, then the driver brakes). ``BRAKE_DEMAND`` carries the pedal,
#: which the ECU times out after 4 periods: up to 100 ms (the pedal held 0.4 s at most after
#: the plant fell silent). ``ECU_STATUS`` only tells the plant the ECU is ready (three in a
#: row, within ``--wait-ecu-s``' 10 s): up to 1 s. ``PLANT_STATE`` (the logger's samples of the
#: stop) is supervised by no node: any period.
PERIOD_RANGES_MS: dict[str, tuple[float, float]] = {
    "WHEEL_SPEED": WHEEL_SPEED_PERIOD_MS,
    "LONG_ACCEL": WHEEL_SPEED_PERIOD_MS,
    "BRAKE_PRESSURE_CMD": WHEEL_SPEED_PERIOD_MS,
    "BRAKE_DEMAND": (1.0, 100.0),
    "ECU_STATUS": (1.0, 1000.0),
}


class ConfigError(ValueError):
    """A flag value that cannot work (one line for the user)."""


def add_dbc_argument(group: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """Add ``--dbc FILE``, the DBC :func:`load_codec` reads (the shipped one without it)."""
    group.add_argument("--dbc", metavar="FILE", help="a DBC to use instead of the shipped one")


def load_codec(path: str | None) -> Codec:
    """The codec of ``path`` (a DBC file) or of the shipped ``brake.dbc``.

    A DBC of its own must keep the contract the nodes are written against
    (:func:`contract_problems`); its ids, bit positions, scaling and ranges are its own.

    Raises
    ------
    ConfigError
        An unreadable file, or one off the contract (its problems in one line).
    """
    if path is None:
        return Codec()
    try:
        # Read here, not by cantools.database.load_file: a FIFO or device must be an error,
        # not a read that blocks, and a huge file one too, not a read into memory. Decoded as
        # load_file does for a DBC (cp1252, bad bytes replaced).
        raw = read_regular_file(path, DBC_MAX_BYTES)
        with io.TextIOWrapper(io.BytesIO(raw), encoding="cp1252", errors="replace") as handle:
            database = cantools.database.load(handle, database_format="dbc", strict=True)
    except OSError as exc:
        raise ConfigError(f"cannot read DBC {path!r}: {exc.strerror or one_line(exc)}") from exc
    except Exception as exc:  # cantools raises OSError, ParseError, UnicodeError, ...
        raise ConfigError(f"cannot read DBC {path!r}: {_shown(exc)}") from exc
    if not isinstance(database, Database):
        raise ConfigError(f"{path!r} is not a CAN database")
    try:
        codec = Codec(database)
    except DbcError as exc:
        raise ConfigError(f"DBC {path!r} does not fit the nodes: {exc}") from exc
    problems = contract_problems(codec, Codec())
    if problems:
        raise ConfigError(f"DBC {path!r} does not fit the nodes: {'; '.join(problems)}")
    return codec


def _shown(exc: Exception) -> str:
    """``exc``'s message as one printable line of at most about :data:`REASON_MAX_CHARS`
    characters (a binary file's bytes would otherwise reach the terminal)."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    text = "".join(c if c.isprintable() else "?" for c in text)
    return text if len(text) <= REASON_MAX_CHARS else text[:REASON_MAX_CHARS] + "..."


def contract_problems(codec: Codec, shipped: Codec) -> list[str]:
    """How ``codec``'s DBC departs from the contract of the ``shipped`` one: each message of
    the shipped DBC present by name, with the same signal names (the nodes encode every signal
    and decode them by name), E2E protected exactly where the shipped one is (the nodes write
    and check counters and CRCs by it), no signal of scale 0 (encoding divides by it) nor with a
    range its bits cannot carry (the first frame of a value near that end would fail) or without
    what a node sends in it unclamped (:data:`SENT_RANGES`), a ``GenMsgCycleTime`` within
    :data:`PERIOD_RANGES_MS` where a node reads it, and no two messages on one id (a frame
    would be read as the other).
    Empty: it fits."""
    problems: list[str] = []
    owners: dict[tuple[int, bool], str] = {}
    for message in codec.database.messages:
        key = (message.frame_id, bool(message.is_extended_frame))
        if key in owners:
            problems.append(f"{message.name} has the id 0x{key[0]:X} of {owners[key]}")
        owners.setdefault(key, message.name)
    if problems:
        return problems  # (the codec's tables by id then hold one of them: the rest misleads)
    for message in shipped.database.messages:
        name = message.name
        try:
            theirs = codec.database.get_message_by_name(name)
        except KeyError:
            problems.append(f"no message {name}")
            continue
        expected = {signal.name for signal in message.signals}
        found = {signal.name for signal in theirs.signals}
        problems += [f"{name} lacks signal {signal}" for signal in sorted(expected - found)]
        problems += [
            f"{name} has signal {signal}, which the nodes do not know"
            for signal in sorted(found - expected)
        ]
        if codec.is_protected(name) != shipped.is_protected(name):
            protected = "is" if codec.is_protected(name) else "is not"
            problems.append(
                f"{name} {protected} E2E protected (the shipped DBC's {name} is"
                f"{'' if shipped.is_protected(name) else ' not'})"
            )
        problems += [
            f"{name}.{signal.name} has scale 0"
            for signal in theirs.signals
            if signal.name in expected and signal.scale == 0
        ]
        problems += [
            f"{name}.{signal.name}: its range [{signal.minimum:g}, {signal.maximum:g}] does not "
            f"fit its {signal.length} bits at scale {signal.scale:g}, offset {signal.offset:g}"
            for signal in theirs.signals
            if signal.name in expected and not _range_fits(signal)
        ]
        if name in PERIOD_RANGES_MS:
            problems += _period_problems(name, theirs.cycle_time, PERIOD_RANGES_MS[name])
        sent = {sig: need for (msg, sig), need in SENT_RANGES.items() if msg == name}
        spec = shipped.e2e_spec(name)
        if spec is not None:
            sent[spec.crc_signal] = _CRC_RANGE
        secured = shipped.secoc_spec(name)
        if secured is not None:  # written raw: every value of their bits
            sent[secured.freshness_signal] = (0.0, float((1 << secured.freshness_bits) - 1))
            sent[secured.mac_signal] = (0.0, float((1 << secured.authenticator_bits) - 1))
        for signal in message.signals:
            if signal.name in found:
                mine = theirs.get_signal_by_name(signal.name)
                problems += _value_table_problems(name, signal, mine)
                if signal.name in sent:
                    sender = "/".join(message.senders)
                    problems += _sent_range_problems(name, sender, mine, sent[signal.name])
    return problems


def _period_problems(
    message: str, cycle_time_ms: float | None, limits: tuple[float, float]
) -> list[str]:
    """``message``'s ``GenMsgCycleTime`` (None or 0: none) must lie in ``limits`` [ms]."""
    low, high = limits
    if not cycle_time_ms:
        return [
            f"{message} has no GenMsgCycleTime (the nodes need one in "
            f"[{_range_end(low)}, {_range_end(high)}] ms)"
        ]
    if low <= cycle_time_ms <= high:
        return []
    return [
        f"{message}'s GenMsgCycleTime {_range_end(cycle_time_ms)} ms is outside "
        f"[{_range_end(low)}, {_range_end(high)}] ms"
    ]


def _sent_range_problems(
    message: str, sender: str, signal: Signal, sent: tuple[float, float]
) -> list[str]:
    """``signal``'s DBC range must contain ``sent`` [low, high], which ``sender`` puts in it
    unclamped (an end the DBC does not give: no limit there, as cantools encodes)."""
    low, high = sent
    if (signal.minimum is None or signal.minimum <= low) and (
        signal.maximum is None or high <= signal.maximum
    ):
        return []
    minimum = "-inf" if signal.minimum is None else _range_end(signal.minimum)
    maximum = "inf" if signal.maximum is None else _range_end(signal.maximum)
    needed = _range_end(low) if low == high else f"[{_range_end(low)}, {_range_end(high)}]"
    return [
        f"{message}.{signal.name}: its DBC range [{minimum}, {maximum}] does not contain "
        f"{needed}, which the {sender} sends"
    ]


def _range_end(value: float) -> str:
    """A range end as the DBC writes it: a whole number in full (a 24-bit MAC's 16777215)."""
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def _range_fits(signal: Signal) -> bool:
    """Whether each end of ``signal``'s declared range encodes in its bits (as cantools
    rounds): the nodes keep what they send within the range, and a value the bits cannot
    carry fails on the first frame. True for a float signal, scale 0, or no range."""
    if signal.is_float or signal.scale == 0 or signal.minimum is None or signal.maximum is None:
        return True
    bits = signal.length - 1 if signal.is_signed else signal.length
    low, high = (-(1 << bits), (1 << bits) - 1) if signal.is_signed else (0, (1 << bits) - 1)
    for value in (signal.minimum, signal.maximum):
        raw = (value - signal.offset) / signal.scale
        if not (math.isfinite(raw) and low <= round(raw) <= high):
            return False
    return True


def _value_table(signal: Signal) -> dict[int, str]:
    """A signal's value table as raw value -> name (empty: none)."""
    return {int(raw): str(name) for raw, name in (signal.choices or {}).items()}


def _value_table_problems(message: str, shipped: Signal, theirs: Signal) -> list[str]:
    """A signal's value table must be the shipped DBC's: the codec decodes a signal with one
    to its names, which the nodes compare with (``EcuState``), and one without to a number,
    which they compare with (``AbsActive`` 1): a table added would make every such test
    false (the plant taking every command and never controlling), one renamed every name."""
    ours, found = _value_table(shipped), _value_table(theirs)
    if found == ours:
        return []
    if not ours:
        return [f"{message}.{theirs.name} has a value table (the nodes read it as a number)"]
    return [f"{message}.{theirs.name}'s value table is not the shipped DBC's {ours}"]


def node_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """A node command line's parser with the bus and scheduling flags both nodes take."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    add_bus_arguments(parser)
    add_scheduling_arguments(parser)
    return parser


def host_node(
    node: Node,
    args: argparse.Namespace,
    stop: StopRequest,
    secoc: tuple[SecOcContext, SecOcPersistence] | None,
    *,
    prog: str,
    **run_options: Any,
) -> WallStats:
    """:func:`vbus.cli_common.run_node` for a node with or without ``--secoc-key``.

    First the warning of an in-process bus (:func:`vbus.cli_common.warn_in_process_bus`). With
    SecOC (``secoc`` from :func:`vbus.secoc_store.secoc_from_args`, whose context saves the
    freshness state a last time when it ends) the node is hosted behind :class:`SecOcHost`;
    without it the one unauthenticated warning is printed once the bus is open.
    ``run_options`` are :func:`run_node`'s own keywords.
    """
    warn_in_process_bus(args, prog)
    hosted = node if secoc is None else SecOcHost(node, secoc[1])
    return run_node(
        hosted,
        args,
        stop,
        prog=prog,
        on_open=(lambda: warn_unauthenticated(prog)) if secoc is None else None,
        **run_options,
    )
