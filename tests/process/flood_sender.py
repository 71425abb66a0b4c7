"""Send a burst of datagrams to a udp_multicast CAN bus's group, as fast as it can (a test tool).

Run it only inside a private network namespace (``tools.common.netns``): the datagrams go to the
multicast group. ``--count N`` one-byte datagrams (python-can cannot unpack them: a receiver
counts each one it reads as ``undecodable``), then, with ``--error-frame``, python-can's
encoding of one error frame (a receiver warns on the first it reads, after every datagram
queued before it). Prints ``{"sent": N}`` as one JSON line at the end.

    python -m tests.process.flood_sender 239.74.163.2 --count 30000
"""

from __future__ import annotations

import argparse
import json
import random
import socket
import sys

from tests.process.junk_sender import PORT, datagram


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("group")
    parser.add_argument("--count", type=int, default=0)
    parser.add_argument("--error-frame", action="store_true")
    args = parser.parse_args()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
        destination = (args.group, PORT)
        for _ in range(args.count):
            sock.sendto(b"\x00", destination)
        if args.error_frame:
            sock.sendto(datagram("error_frame", random.Random(1)), destination)
    print(json.dumps({"sent": args.count}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
