"""A device under test on python-can's ``virtual`` bus, in a thread of the test: it waits for
the plant's first ``WHEEL_SPEED`` (its stop has started), then sends a frame every period; and
the frames such a device sends."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import can

from dbc.codec import Codec
from dbc.frame import Frame

CODEC = Codec()
WHEEL_SPEED_ID = CODEC.frame_id("WHEEL_SPEED")


def command(k: int) -> Frame:
    """A valid ``BRAKE_PRESSURE_CMD`` of 20 bar that controls, alive counter ``k`` mod 15."""
    signals = {"PressureCmd": 20.0, "AbsActive": 1, "PressureCmdInvalid": 0}
    return CODEC.encode("BRAKE_PRESSURE_CMD", signals, k % 15)


def spoofed_wheel_speed(k: int) -> Frame:
    """A valid ``WHEEL_SPEED`` (10 m/s), alive counter ``k`` mod 15: a spoofer's."""
    signals = {"WheelSpeed": 10.0, "VehicleSpeed": 10.0, "WheelSpeedValid": 1,
               "VehicleSpeedValid": 1}  # fmt: skip
    return CODEC.encode("WHEEL_SPEED", signals, k % 15)


@contextmanager
def dut_on(
    channel: str, frames: Callable[[int], Frame | None] | None, period_s: float
) -> Iterator[None]:
    """While in the block, a DUT on ``channel`` sends ``frames(k)`` every ``period_s`` from the
    plant's first ``WHEEL_SPEED`` on, until it gives None (``frames`` None: no DUT)."""
    done = threading.Event()

    def dut(frames: Callable[[int], Frame | None]) -> None:
        with can.Bus(interface="virtual", channel=channel) as bus:
            while not done.is_set():
                msg = bus.recv(timeout=0.1)
                if msg is not None and msg.arbitration_id == WHEEL_SPEED_ID:
                    break
            k = 0
            while not done.wait(period_s) and (frame := frames(k)) is not None:
                bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                                     is_extended_id=frame.is_extended_id))  # fmt: skip
                k += 1

    sender = None if frames is None else threading.Thread(target=dut, args=(frames,))
    if sender is not None:
        sender.start()
    try:
        yield
    finally:
        done.set()
        if sender is not None:
            sender.join(timeout=10)


def warnings_of(err: str, prefix: str) -> list[str]:
    """The lines of ``err`` that start with ``prefix``, without it."""
    return [line.removeprefix(prefix) for line in err.splitlines() if line.startswith(prefix)]
