"""Two processes over udp_multicast in a private network namespace: frames cross, echoes dropped."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import can
import pytest

from tests.helpers.netns import private_netns

pytestmark = pytest.mark.netns

DUMMY = Path(__file__).resolve().parent.parent / "vbus" / "wall_dummy_node.py"
TARGET_RX = 50


def test_two_processes_exchange_frames_and_ignore_their_own_echo(tmp_path: Path) -> None:
    # Both nodes send the SAME id and the same sequence of payloads: a peer's frame identical
    # to one of ours must still arrive, our own echo must not.
    base = [sys.executable, str(DUMMY), "-i", "udp_multicast", "-c", "239.74.163.2"]
    base += ["--tx-id", "0x100", "--period-ms", "5", "--target-rx", str(TARGET_RX)]
    base += ["--max-s", "60"]
    with private_netns() as ns:
        procs = [
            ns.popen(
                [*base, "--log", str(tmp_path / f"node{k}.log")],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            for k in range(2)
        ]
        results = [proc.communicate(timeout=90) for proc in procs]
    reports = []
    for proc, (out, err) in zip(procs, results, strict=True):
        assert proc.returncode == 0, err
        reports.append(json.loads(out.strip().splitlines()[-1]))
    for me, peer in ((reports[0], reports[1]), (reports[1], reports[0])):
        assert me["stop_reason"] == "finished", reports
        assert me["node_rx"] >= TARGET_RX
        # No echo leaked through: we never received more than the peer sent.
        assert me["rx"] + me["rx_drained_at_stop"] <= peer["tx"]
        # Our echoes came back and were dropped (the last one or two may still be in flight).
        assert me["tx"] - 3 <= me["echoes"] <= me["tx"]
    for k, report in enumerate(reports):
        with can.LogReader(tmp_path / f"node{k}.log") as reader:
            logged = list(reader)
        received = report["rx"] + report["rx_drained_at_stop"]  # (logged at the stop)
        assert len(logged) == report["tx"] + received
        assert sum(m.is_rx for m in logged) == received


#: A stranger on the group: copies the marker of the first frame with id 0x100 it sees, sends
#: COUNT frames with it (id 0x7F0, third byte set: the dummy node's "done"), and exits.
FORGER = """
import sys, can
group, count = sys.argv[1], int(sys.argv[2])
with can.Bus(interface="udp_multicast", channel=group) as bus:
    while True:
        msg = bus.recv(timeout=30.0)
        if msg is None:
            sys.exit("no frame of the victim in 30 s")
        if msg.arbitration_id == 0x100 and isinstance(msg.channel, str):
            break
    for k in range(count):
        bus.send(can.Message(arbitration_id=0x7F0, data=bytes([0xEE, k, 1]),
                             is_extended_id=False, channel=msg.channel))
print(msg.channel, flush=True)
"""


def test_frames_a_stranger_sends_with_our_echo_marker_are_seen(tmp_path: Path) -> None:
    # The marker is in every datagram: a stranger that copies it must not make its frames
    # vanish as "own echoes": the victim gets and logs them, and finishes (its handshake
    # needs them).
    group, count = "239.74.163.2", 5
    victim = [sys.executable, str(DUMMY), "-i", "udp_multicast", "-c", group]
    victim += ["--tx-id", "0x100", "--period-ms", "5", "--target-rx", str(count)]
    victim += ["--max-s", "30", "--log", str(tmp_path / "victim.log")]
    with private_netns() as ns:
        node = ns.popen(victim, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        forger = ns.popen(
            [sys.executable, "-c", FORGER, group, str(count)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        forged_out, forged_err = forger.communicate(timeout=60)
        out, err = node.communicate(timeout=60)
    assert forger.returncode == 0, forged_err
    assert node.returncode == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["stop_reason"] == "finished", (report, err)
    assert report["forged"] == count
    assert report["node_rx"] == report["rx"] == count
    assert report["tx"] - 3 <= report["echoes"] <= report["tx"]
    assert "echo marker that matches no frame it sent" in err
    with can.LogReader(tmp_path / "victim.log") as reader:
        logged = list(reader)
    assert [bytes(m.data) for m in logged if m.is_rx] == [bytes([0xEE, k, 1]) for k in range(count)]
    assert forged_out.strip().startswith("vbus")  # it did copy our marker
