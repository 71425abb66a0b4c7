"""Send valid ``WHEEL_SPEED`` frames on a udp_multicast CAN bus every 5 ms, as a spoofer of the
plant's id would (a test tool; run it only inside a private network namespace).

    python -m tests.process.spoof_sender 239.74.163.2 --count 200

Prints ``{"sent": N}`` as one JSON line at the end.
"""

from __future__ import annotations

import argparse
import json
import time

import can

from dbc.codec import Codec


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("group")
    parser.add_argument("--count", type=int, default=200)
    args = parser.parse_args()
    codec = Codec()
    signals = {"WheelSpeed": 10.0, "VehicleSpeed": 10.0, "WheelSpeedValid": 1,
               "VehicleSpeedValid": 1}  # fmt: skip
    with can.Bus(interface="udp_multicast", channel=args.group) as bus:
        due = time.monotonic()
        for k in range(args.count):
            frame = codec.encode("WHEEL_SPEED", signals, k % 15)
            bus.send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data,
                                 is_extended_id=False))  # fmt: skip
            due += 0.005
            time.sleep(max(0.0, due - time.monotonic()))
    print(json.dumps({"sent": args.count}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
