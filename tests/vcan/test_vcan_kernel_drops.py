"""The kernel's drops at a SocketCAN receive socket, read through ``SO_MEMINFO`` on vcan0.

Runs inside run-in-vcan (``bash tests/vcan_tier.sh``): the one place where
:mod:`vbus.kernel_drops` reads a real CAN socket. A reader that does not read while a writer
sends fills its receive buffer; every frame sent is then either still queued (read back here)
or counted as dropped by the kernel, none of them lost unaccounted.
"""

from __future__ import annotations

import can
import pytest

from vbus.kernel_drops import KernelDrops

pytestmark = pytest.mark.vcan

#: Far more than a default receive buffer holds (some hundreds of classic frames).
SENT = 3000


def test_every_frame_sent_is_read_or_counted_as_dropped_by_the_kernel() -> None:
    with (
        can.Bus(interface="socketcan", channel="vcan0") as reader,
        can.Bus(interface="socketcan", channel="vcan0") as writer,
    ):
        drops = KernelDrops(reader)
        assert drops.since_start() == 0  # measurable on socketcan, nothing dropped yet
        message = can.Message(arbitration_id=0x321, data=bytes(8), is_extended_id=False)
        sent = 0
        while sent < SENT:
            try:
                writer.send(message, timeout=1.0)
            except can.CanOperationError:
                continue  # the writer's own queue full (ENOBUFS): send it again
            sent += 1
        dropped = drops.since_start()
        read = 0
        while reader.recv(timeout=0.0) is not None:
            read += 1
    assert dropped is not None and dropped > 0, (read, dropped)
    assert read + dropped == SENT, (read, dropped)
