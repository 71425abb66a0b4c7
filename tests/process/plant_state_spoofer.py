"""Send ``PLANT_STATE`` frames every 10 ms on a udp_multicast CAN bus, as another device would
(a test tool): BrakeTorque 1500 Nm, Distance cycling 1.00-1.49 m, until it is stopped.

Run it only inside a private network namespace (``tools.common.netns``): the frames go to the
multicast group. Prints ``ready`` once the bus is open, ``{"sent": N}`` at the end (SIGTERM).

    python -m tests.process.plant_state_spoofer 239.74.163.2
"""

from __future__ import annotations

import json
import signal
import sys
import time
from types import FrameType

import can

from dbc.codec import Codec


def main() -> int:
    channel = sys.argv[1]
    codec = Codec()
    stopping = False

    def stop(_signum: int, _frame: FrameType | None) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGTERM, stop)
    sent = 0
    with can.Bus(interface="udp_multicast", channel=channel) as bus:
        print("ready", flush=True)
        next_ns = time.monotonic_ns()
        while not stopping:
            signals = {"TrueSlip": 0.1, "BrakeTorque": 1500.0,
                       "Distance": 1.0 + 0.01 * (sent % 50), "RoadMu": 0.85,
                       "TrueVehicleSpeed": 20.0}  # fmt: skip
            frame = codec.encode("PLANT_STATE", signals)
            bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                                 is_extended_id=False))  # fmt: skip
            sent += 1
            next_ns += 10_000_000
            time.sleep(max(0.0, (next_ns - time.monotonic_ns()) / 1e9))
    print(json.dumps({"sent": sent}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
