"""Frames waiting in brake-ecu's socket at SIGTERM are in its log (vbus.wall, "Frames waiting
at the stop").

In a private network namespace brake-ecu runs alone with ``--log``. It is stopped (SIGSTOP), a
peer sends :data:`FRAMES` frames to the group (they queue in the ECU's socket, far fewer than
its buffer holds), the ECU gets SIGTERM while stopped, then SIGCONT: it acts on the signal
before it reads them. Every one is in its log as received, and its summary counts them.
"""

from __future__ import annotations

import re
import signal
import time
from pathlib import Path

import pytest

from tests.helpers.netns import Netns, private_netns
from tests.process.procs import PY, ROOT, Lines, popen_in, read_log, wait_stopped

pytestmark = pytest.mark.netns

GROUP = "239.74.163.2"
BUS = ["-i", "udp_multicast", "-c", GROUP]
#: Frames queued in the ECU's socket at the signal (some 768 bytes each of its 8 MiB buffer).
FRAMES = 500
#: An id the ECU does not know: it never sends it, and would only reject it.
PEER_ID = 0x7A5
_SENDER = f"""
import can, sys
with can.Bus(interface="udp_multicast", channel={GROUP!r}) as bus:
    for k in range(int(sys.argv[1])):
        bus.send(can.Message(arbitration_id={PEER_ID}, data=k.to_bytes(2, "little"),
                             is_extended_id=False))
"""


def _send(ns: Netns, count: int) -> None:
    ns.run([PY, "-c", _SENDER, str(count)], check=True, timeout=60, cwd=ROOT)


def test_frames_queued_at_sigterm_are_logged(tmp_path: Path) -> None:
    log_path = tmp_path / "ecu.log"
    lines = Lines()
    with private_netns() as ns:
        ecu = popen_in(ns, [PY, "-m", "ecu", *BUS, "--log", str(log_path)])
        lines.follow("ecu", ecu.stderr)
        lines.follow("ecu-out", ecu.stdout)
        # A frame of the peer in the log on disk: the runner is in its loop, on the group.
        deadline = time.monotonic() + 30
        while not (log_path.exists() and _peer_logged(log_path)):
            assert time.monotonic() < deadline, lines.text("ecu")
            _send(ns, 1)
            time.sleep(0.1)
        ecu.send_signal(signal.SIGSTOP)
        wait_stopped(ecu.pid)
        stopped_s = time.time()
        _send(ns, FRAMES)
        ecu.send_signal(signal.SIGTERM)
        ecu.send_signal(signal.SIGCONT)
        ecu.wait(timeout=30)
    lines.close()
    text = lines.text("ecu")
    assert ecu.returncode == 0, text  # (it runs until stopped)
    # The frames sent before the stop, and the burst queued at SIGTERM (payloads 0..FRAMES-1).
    peer = [m for m in read_log(log_path) if m.arbitration_id == PEER_ID]
    burst = [m for m in peer if m.timestamp >= stopped_s]
    print(f"{len(burst)} of {FRAMES} frames queued at SIGTERM logged")
    assert [int.from_bytes(m.data, "little") for m in burst] == list(range(FRAMES)), text
    assert all(m.is_rx for m in peer)
    drained = re.findall(r"drained at stop (\d+)", text)
    assert drained and FRAMES - 1 <= int(drained[-1]) <= FRAMES, text  # (one read before)


def _peer_logged(path: Path) -> bool:
    """Whether the candump log on disk holds a frame of the peer (it is flushed every 25 ms)."""
    return f"{PEER_ID:03X}#".encode() in path.read_bytes()
