"""brake-ecu and brake-plant when their node raises: the frames waiting on the bus behind the
failing frame are in the log, the summary line (``error (...)``) counts them as drained, and
the run ends with the one ``error:`` line and exit code 1 (``vbus.wall``, "Frames waiting at
the stop").

In-process runs on python-can's ``virtual`` bus: a peer on the tool's channel queues ``N + M``
frames as the runner starts (the tool's bus is open by then), and the node raises at its
``N``-th.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import can
import pytest

import vbus.cli_common
import vbus.wall
from dbc.frame import Frame
from tools.nodes import ecu_cli, plant_cli
from tools.nodes.ecu_monitor import EcuMonitor
from tools.nodes.stop_series import StopSeries
from vbus.log import read_messages

PEER_ID = 0x7E5  # in neither node's DBC messages: only the failing node reads it
FAIL_AT = 3
BEHIND = 20


class NodeFaultError(RuntimeError):
    """What the patched node raises."""


def _queueing_runner(channel: str) -> type[vbus.wall.WallRunner]:
    class Runner(vbus.wall.WallRunner):
        def run(self) -> vbus.wall.WallStats:
            with can.Bus(interface="virtual", channel=channel) as peer:
                for k in range(FAIL_AT + BEHIND):
                    peer.send(can.Message(arbitration_id=PEER_ID, data=bytes([k]),
                                          is_extended_id=False))  # fmt: skip
            return super().run()

    return Runner


def _fails_at_peer_frame(
    on_frame: Callable[[object, Frame, int], list[Frame]],
    raised: BaseException | None = None,
) -> Callable[[object, Frame, int], list[Frame]]:
    seen: list[Frame] = []

    def failing(self: object, frame: Frame, now_ns: int) -> list[Frame]:
        if frame.arbitration_id == PEER_ID:
            seen.append(frame)
            if len(seen) == FAIL_AT:
                raise raised or NodeFaultError(f"fault at peer frame {FAIL_AT}")
        return on_frame(self, frame, now_ns)

    return failing


@pytest.mark.parametrize("tool", ["brake-ecu", "brake-plant"])
def test_a_node_that_raises_leaves_the_frames_behind_it_logged_and_said(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    tool: str,
) -> None:
    channel = f"node-error-drain-{tool}"
    monkeypatch.setattr(vbus.cli_common, "WallRunner", _queueing_runner(channel))
    log = tmp_path / "run.log"
    argv = ["-i", "virtual", "-c", channel, "--log", str(log)]
    if tool == "brake-ecu":
        monkeypatch.setattr(EcuMonitor, "on_frame", _fails_at_peer_frame(EcuMonitor.on_frame))
        rc = ecu_cli.main([*argv, "--duration-s", "5"])
    else:
        monkeypatch.setattr(StopSeries, "on_frame", _fails_at_peer_frame(StopSeries.on_frame))
        results = tmp_path / "plant.json"
        rc = plant_cli.main([*argv, "--wait-ecu-s", "0", "--results", str(results)])
        saved = json.loads(results.read_text(encoding="utf-8"))
        assert saved["stop_reason"] == "error"
        assert saved["stop_detail"] == f"fault at peer frame {FAIL_AT}"
        assert saved["wall"]["rx_drained_at_stop"] == BEHIND
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    summary = [line for line in err if line.startswith("error (NodeFaultError: ")]
    assert len(summary) == 1, err
    assert f"drained at stop {BEHIND} " in summary[0]
    assert err[-1] == f"{tool}: error: fault at peer frame {FAIL_AT}"
    logged = [bytes(m.data) for m in read_messages(log) if m.arbitration_id == PEER_ID]
    assert logged == [bytes([k]) for k in range(FAIL_AT + BEHIND)]


def test_a_run_that_must_exit_at_once_still_says_its_summary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The SystemExit a third stop signal raises where the loop is: the summary of what the
    # run logged (the frames drained after it among them) before the process exits.
    channel = "node-error-drain-exit"
    monkeypatch.setattr(vbus.cli_common, "WallRunner", _queueing_runner(channel))
    third = SystemExit(131)
    monkeypatch.setattr(EcuMonitor, "on_frame", _fails_at_peer_frame(EcuMonitor.on_frame, third))
    log = tmp_path / "run.log"
    with pytest.raises(SystemExit) as exited:
        ecu_cli.main(["-i", "virtual", "-c", channel, "--log", str(log), "--duration-s", "5"])
    assert exited.value is third
    err = capsys.readouterr().err.strip().splitlines()
    summary = [line for line in err if line.startswith("error (SystemExit: ")]
    assert len(summary) == 1, err
    assert f"drained at stop {BEHIND} " in summary[0]
    logged = [bytes(m.data) for m in read_messages(log) if m.arbitration_id == PEER_ID]
    assert logged == [bytes([k]) for k in range(FAIL_AT + BEHIND)]
