"""A udp_multicast bus opened by :func:`vbus.busconfig.open_bus` refuses a datagram whose
``data`` is a number without allocating it, and receives the frame after it.

python-can's receiver takes such a number as a size (``bytearray(data)``): before, the one
datagram below (160 bytes, ``"data"`` 64 MiB) had the receiving process allocate and zero
64 MiB. In a private network namespace: a stranger's socket sends it to the group, then a
frame as python-can packs it.
"""

from __future__ import annotations

import json

import pytest

from tests.helpers.netns import private_netns
from tests.process.procs import PY, ROOT

pytestmark = pytest.mark.netns

GROUP = "239.74.163.2"
PORT = 43113  # python-can's udp_multicast default port

RECEIVER = """
import json, socket, sys, tracemalloc
import can, msgpack
from can.interfaces.udp_multicast.utils import pack_message
from vbus.busconfig import open_bus, resolve_bus_settings
from vbus.wall import recv_error_kind

group, port = sys.argv[1], int(sys.argv[2])
bus = open_bus(resolve_bus_settings("udp_multicast", group, environ={}, config_files=[]))
frame = can.Message(arbitration_id=0xB0, data=bytes(range(8)), is_extended_id=False)
fields = msgpack.unpackb(pack_message(frame), raw=False)
bomb = msgpack.packb({**fields, "data": 64 << 20}, use_bin_type=True)
sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sender.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
sender.sendto(bomb, (group, port))
sender.sendto(pack_message(frame), (group, port))
report = {"datagram_bytes": len(bomb)}
tracemalloc.start()
try:
    bus.recv(5.0)
    report["first"] = "received"
except can.CanError as exc:
    report["first"] = recv_error_kind(exc)
report["peak_bytes"] = tracemalloc.get_traced_memory()[1]
tracemalloc.stop()
msg = bus.recv(5.0)
report["second"] = None if msg is None else [msg.arbitration_id, bytes(msg.data).hex()]
bus.shutdown()
print(json.dumps(report))
"""


def test_a_number_as_data_is_refused_unallocated_and_the_next_frame_arrives() -> None:
    with private_netns() as ns:
        done = ns.run(
            [PY, "-c", RECEIVER, GROUP, str(PORT)],
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=60,
            check=False,
        )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["datagram_bytes"] < 200
    assert report["first"] == "undecodable"
    assert report["peak_bytes"] < 1 << 20  # the 64 MiB the datagram claims is never allocated
    assert report["second"] == [0xB0, bytes(range(8)).hex()]
