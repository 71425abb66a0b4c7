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
        assert me["rx"] <= peer["tx"]
        # Our echoes came back and were dropped (the last one or two may still be in flight).
        assert me["tx"] - 3 <= me["echoes"] <= me["tx"]
    for k, report in enumerate(reports):
        with can.LogReader(tmp_path / f"node{k}.log") as reader:
            logged = list(reader)
        assert len(logged) == report["tx"] + report["rx"]
        assert sum(m.is_rx for m in logged) == report["rx"]
