"""Send raw junk UDP datagrams to a udp_multicast CAN bus's group until stopped (a test tool).

Run it only inside a private network namespace (``tools.common.netns``): the datagrams go to the
multicast group. Each round sends random bytes (1-200 bytes), an empty datagram, a huge one
(60 000 random bytes, more than python-can's 4096-byte receive buffer), a msgpack map that is
no CAN message, python-can's own encoding of an error frame and of a remote frame, and that
of a remote frame with a float id (which python-can's receiver lets through). Prints
``sent N`` (datagrams of each kind) as one JSON line when it gets SIGTERM or SIGINT.

    python tests/process/junk_sender.py 239.74.163.2 --rate-hz 200
"""

from __future__ import annotations

import argparse
import json
import random
import signal
import socket
import sys
import time
from types import FrameType

import can
import msgpack
from can.interfaces.udp_multicast.utils import pack_message

PORT = 43113  # python-can's udp_multicast default port

KINDS = (
    "random",
    "empty",
    "huge",
    "not_a_message",
    "error_frame",
    "remote_frame",
    "float_id",
)


def datagram(kind: str, rng: random.Random) -> bytes:
    """One junk datagram of ``kind`` (:data:`KINDS`)."""
    if kind == "random":
        return rng.randbytes(rng.randint(1, 200))
    if kind == "empty":
        return b""
    if kind == "huge":
        return rng.randbytes(60_000)
    if kind == "not_a_message":
        return bytes(msgpack.packb({"no_such_field": 1, "data": [1, 2]}))
    if kind == "error_frame":
        msg = can.Message(arbitration_id=0x080, is_error_frame=True, is_extended_id=True)
        return bytes(pack_message(msg))
    if kind == "remote_frame":
        msg = can.Message(arbitration_id=0x0B0, is_remote_frame=True, is_extended_id=False, dlc=8)
        return bytes(pack_message(msg))
    if kind == "float_id":
        # python-can's own fields with a float id: its receiver checks values, not types.
        msg = can.Message(arbitration_id=0x0B0, is_remote_frame=True, is_extended_id=False, dlc=8)
        return bytes(msgpack.packb({**_fields(msg), "arbitration_id": 176.5}))
    raise ValueError(kind)


def _fields(msg: can.Message) -> dict[str, object]:
    """The map python-can's udp_multicast sends for ``msg``."""
    fields = msgpack.unpackb(pack_message(msg), raw=False)
    assert isinstance(fields, dict)
    return fields


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("group")
    parser.add_argument("--rate-hz", type=float, default=200.0)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
    stop = [False]

    def handle(_signum: int, _frame: FrameType | None) -> None:
        stop[0] = True

    signal.signal(signal.SIGTERM, handle)
    signal.signal(signal.SIGINT, handle)
    sent = dict.fromkeys(KINDS, 0)
    print("started", flush=True)
    period_s = 1.0 / args.rate_hz
    while not stop[0]:
        for kind in KINDS:
            if stop[0]:
                break
            sock.sendto(datagram(kind, rng), (args.group, PORT))
            sent[kind] += 1
            time.sleep(period_s)
    sock.close()
    print(json.dumps(sent), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
