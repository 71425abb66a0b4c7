"""The kernel's drops at a bus's receive socket: the /proc parser, the readers, the runner's count.

The socket tests use a UDP socket on 127.0.0.1 (unicast, to itself) with the smallest receive
buffer: a burst to it overflows it, and the kernel drops the rest.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import can
import pytest

from tests.vbus.test_runner_hostile_bus import MS, EventBus
from tests.vbus.wall_dummy_node import PingNode
from vbus import kernel_drops
from vbus.busconfig import EchoFilterBus
from vbus.clock import FakeClock
from vbus.kernel_drops import (
    KernelDrops,
    drop_reader,
    meminfo_drops,
    proc_net_udp_drops,
    udp_drops,
)
from vbus.wall import WallRunner, WallStats

#: A /proc/net/udp as Linux writes it (its lines padded with spaces), two sockets.
UDP = "".join(
    line + " " * 12 + "\n"
    for line in (
        "   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  "
        "timeout inode ref pointer drops",
        "  123: 00000000:A86D 00000000:0000 07 00000000:00000000 00:00000000 00000000     0  "
        "      0 51234 2 0000000000000000 0",
        " 2795: 0100007F:C703 00000000:0000 07 00000000:00000D00 00:00000000 00000000     0  "
        "      0 7716 2 00000000e503d81e 196",
    )
)
_ZERO_V6 = "0" * 32
#: A /proc/net/udp6, one socket.
UDP6 = (
    "  sl  local_address                         remote_address                        st "
    "tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops\n"
    f"   40: {_ZERO_V6}:A86D {_ZERO_V6}:0000 07 00000000:00000000 00:00000000 00000000     0  "
    "      0 99 2 0000000000000000 17\n"
)


def test_the_drops_of_the_socket_with_the_inode() -> None:
    assert proc_net_udp_drops(UDP, 7716) == 196
    assert proc_net_udp_drops(UDP, 51234) == 0
    assert proc_net_udp_drops(UDP6, 99) == 17


def test_an_inode_is_a_whole_column_not_part_of_one() -> None:
    assert proc_net_udp_drops(UDP, 771) is None
    assert proc_net_udp_drops(UDP, 2) is None  # the "ref" column of every line


@pytest.mark.parametrize(
    "text",
    [
        "",
        "\n",
        UDP.replace("drops", "dropped"),  # another layout: not guessed at
        UDP.splitlines()[0] + "\n",  # no socket lines
        UDP.replace(" 196 ", " 0x1 "),
        UDP.replace(" 196 ", " -3 "),
        UDP.replace(" 00000000e503d81e 196 ", " 196 "),  # a column short
        UDP.replace(" 196 ", " 196 7 "),  # a column more
        UDP.replace(" 2795:", " 2795"),
    ],
)
def test_what_does_not_parse_is_not_measurable(text: str) -> None:
    assert proc_net_udp_drops(text, 7716) is None


@pytest.fixture
def tiny_socket() -> Iterator[socket.socket]:
    """A UDP socket on 127.0.0.1 with the smallest receive buffer the kernel grants."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1)
        sock.bind(("127.0.0.1", 0))
        yield sock


def _flood(sock: socket.socket, count: int = 200) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        for _ in range(count):
            sender.sendto(b"x", sock.getsockname())


def _inode(sock: socket.socket) -> int:
    return os.fstat(sock.fileno()).st_ino


def test_proc_and_so_meminfo_read_the_same_counter(tiny_socket: socket.socket) -> None:
    assert udp_drops(tiny_socket, _inode(tiny_socket)) == meminfo_drops(tiny_socket) == 0
    _flood(tiny_socket)
    dropped = udp_drops(tiny_socket, _inode(tiny_socket))
    assert dropped is not None and 100 < dropped < 200
    assert meminfo_drops(tiny_socket) == dropped


def test_a_missing_table_or_socket_is_not_measurable(
    tiny_socket: socket.socket, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    inode = _inode(tiny_socket)
    tables = {socket.AF_INET: str(tmp_path / "no-such-table")}
    monkeypatch.setattr(kernel_drops, "PROC_NET_UDP", tables)
    assert udp_drops(tiny_socket, inode) is None
    (tmp_path / "no-such-table").write_text(UDP)  # a table without this socket
    assert udp_drops(tiny_socket, inode) is None


def test_so_meminfo_unknown_or_on_a_closed_socket_is_not_measurable(
    tiny_socket: socket.socket, monkeypatch: pytest.MonkeyPatch
) -> None:
    closed = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    closed.close()
    assert meminfo_drops(closed) is None
    monkeypatch.setattr(kernel_drops, "SO_MEMINFO", None)
    assert meminfo_drops(tiny_socket) is None


class _UdpLike(can.BusABC):
    """A bus with python-can udp_multicast's socket attribute (``_multicast._socket``)."""

    def __init__(self, sock: object) -> None:
        self._multicast = SimpleNamespace(_socket=sock)
        super().__init__(channel="udp-like")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


def test_drops_are_counted_from_when_the_count_starts(tiny_socket: socket.socket) -> None:
    _flood(tiny_socket)
    before = meminfo_drops(tiny_socket)
    bus = EchoFilterBus(_UdpLike(tiny_socket))  # read through the echo filter
    count = KernelDrops(bus)
    assert count.since_start() == 0
    _flood(tiny_socket)
    after = meminfo_drops(tiny_socket)
    assert before is not None and after is not None and after > before
    assert count.since_start() == after - before
    bus.shutdown()


def test_a_bus_without_a_known_socket_is_not_measurable(tiny_socket: socket.socket) -> None:
    with can.Bus(interface="virtual", channel="kernel-drops") as virtual:
        assert drop_reader(virtual) is None
        assert KernelDrops(virtual).since_start() is None
    for where in (None, "not a socket"):
        assert drop_reader(_UdpLike(where)) is None
    # A socketcan bus's socket is read only if it is a CAN socket.
    other = _UdpLike(None)
    other.socket = tiny_socket  # type: ignore[attr-defined]
    assert drop_reader(other) is None
    closed = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    closed.close()
    assert drop_reader(_UdpLike(closed)) is None


def test_the_runner_counts_the_drops_of_its_run_and_warns(
    tiny_socket: socket.socket, caplog: pytest.LogCaptureFixture
) -> None:
    _flood(tiny_socket)  # before the runner: not its drops
    before = meminfo_drops(tiny_socket)
    clock = FakeClock()

    def flood() -> None:
        _flood(tiny_socket)

    bus = EventBus(clock, [flood, flood])
    bus._multicast = SimpleNamespace(_socket=tiny_socket)  # type: ignore[attr-defined]
    runner = WallRunner(PingNode(period_ns=10 * MS), bus, clock, max_duration_ns=50 * MS)
    with caplog.at_level(logging.WARNING, logger="vbus.wall"):
        stats = runner.run()
    after = meminfo_drops(tiny_socket)
    assert before is not None and after is not None
    assert stats.rx_kernel_dropped == after - before > 0
    assert f"kernel dropped {after - before}" in stats.summary()
    assert [r.levelname for r in caplog.records if "the kernel dropped" in r.message] == ["WARNING"]
    bus.shutdown()
    assert runner.count_kernel_drops() == after - before  # the count of the run, kept


def test_the_runner_says_when_the_drops_are_not_measurable() -> None:
    clock = FakeClock()
    bus = EventBus(clock, [])
    stats = WallRunner(PingNode(period_ns=10 * MS), bus, clock, max_duration_ns=20 * MS).run()
    bus.shutdown()
    assert stats.rx_kernel_dropped is None
    assert "kernel dropped: not measurable on this interface" in stats.summary()


def test_the_summary_gives_a_count_of_zero() -> None:
    stats = WallStats(late_threshold_ns=MS, rx_kernel_dropped=0)
    assert "forged echoes 0, kernel dropped 0" in stats.summary()
