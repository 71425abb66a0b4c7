"""A bus campaign keeps no finished case's runner (and with it the case's node, plant and
trace): before, each case's runner stayed registered with the stop request to the end of the
campaign, about 45 kB a short case, megabytes a long one, gigabytes a --sample campaign."""

from __future__ import annotations

import gc
import weakref
from pathlib import Path
from typing import Any

import pytest

import vbus.wall
from tools.jitter import cli as jitter
from vbus.cli_common import StopRequest

BUS = ["--roads", "dry", "--speeds", "50,60,70", "--periods", "10", "--jitters", "0",
       "--faults", "", "--no-figure", "--target", "bus", "-i", "virtual", "-c", "jitter-memory",
       "--max-s", "0.2", "--pause-s", "0", "--wait-ecu-s", "0"]  # fmt: skip


def test_a_stop_callback_taken_back_is_not_called_nor_kept() -> None:
    stop = StopRequest()
    calls: list[str] = []
    forget = stop.on_stop(lambda: calls.append("kept"))
    stop.on_stop(lambda: calls.append("other"))
    forget()
    forget()  # twice: nothing more
    stop.request("SIGTERM")
    assert calls == ["other"]


def test_a_bus_campaign_keeps_no_finished_cases_runner(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    made: list[weakref.ref[Any]] = []
    alive_before: list[int] = []  # as each case's runner is made, the earlier ones alive
    real = vbus.wall.WallRunner

    def recorded(*args: Any, **kwargs: Any) -> Any:
        gc.collect()
        alive_before.append(sum(ref() is not None for ref in made))
        runner = real(*args, **kwargs)
        made.append(weakref.ref(runner))
        return runner

    monkeypatch.setattr(vbus.wall, "WallRunner", recorded)
    jitter.main([*BUS, "--out", str(tmp_path / "out")])
    capsys.readouterr()
    # At most the case just ended (its loop variable not yet rebound), never all before it.
    assert len(alive_before) == 3 and max(alive_before) <= 1, alive_before
