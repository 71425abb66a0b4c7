"""Synthetic candump logs of the control loop, as a real-bus run writes them.

A sample is a ``WHEEL_SPEED`` the plant sends, the ECU receives ``ws_delay_ns`` later and
answers ``ecu_latency_ns`` after that with a ``BRAKE_PRESSURE_CMD``, which the plant receives
``cmd_delay_ns`` later (:func:`add_sample`); :func:`write_log` writes the entries with
python-can's candump writer, send/receive flags included, for
:func:`tools.study.realtime_timing.read_records` to read back.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import can

from dbc.codec import Codec
from dbc.frame import Frame

Entry = tuple[int, Frame, bool]
"""A logged frame: time [ns], the frame, received (True) or sent."""


@dataclass(frozen=True)
class LoopDelays:
    """The loop's fixed delays [ns]: sensor frame on the bus, ECU, command frame on the bus."""

    ws_delay_ns: int
    ecu_latency_ns: int
    cmd_delay_ns: int


def wheel_speed(codec: Codec, counter: int, wheel_rad_s: float, speed_m_s: float) -> Frame:
    """A valid ``WHEEL_SPEED`` frame with alive counter ``counter``."""
    signals = {"WheelSpeed": wheel_rad_s, "VehicleSpeed": speed_m_s, "WheelSpeedValid": 1,
               "VehicleSpeedValid": 1}  # fmt: skip
    return codec.encode("WHEEL_SPEED", signals, counter)


def command(codec: Codec, counter: int) -> Frame:
    """A valid ``BRAKE_PRESSURE_CMD`` of ``counter`` bar with alive counter ``counter``."""
    signals = {"PressureCmd": float(counter), "AbsActive": 1, "PressureCmdInvalid": 0}
    return codec.encode("BRAKE_PRESSURE_CMD", signals, counter)


def add_sample(
    plant: list[Entry],
    ecu: list[Entry],
    codec: Codec,
    sent_ns: int,
    ws: Frame,
    counter: int,
    delays: LoopDelays,
    lost: bool = False,
) -> None:
    """One sample sent at ``sent_ns``: the plant's send, and unless ``lost`` on the bus the
    ECU's receipt, its command ``counter`` and the plant's receipt of it."""
    plant.append((sent_ns, ws, False))
    if lost:
        return
    at_ecu = sent_ns + delays.ws_delay_ns
    answered = at_ecu + delays.ecu_latency_ns
    ecu.append((at_ecu, ws, True))
    ecu.append((answered, command(codec, counter), False))
    plant.append((answered + delays.cmd_delay_ns, command(codec, counter), True))


def write_log(path: Path, entries: list[Entry]) -> None:
    """The entries in time order (equal times in list order) as a candump log."""
    with can.Logger(str(path)) as writer:
        for t_ns, frame, is_rx in sorted(entries, key=lambda x: x[0]):
            writer.on_message_received(
                can.Message(timestamp=t_ns / 1e9, arbitration_id=frame.arbitration_id,
                            data=frame.data, is_extended_id=False, is_rx=is_rx)
            )  # fmt: skip
