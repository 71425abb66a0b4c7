"""``brake-jitter --target bus --max-s S``: each case's stop runs until the car stops or ``S``
have passed since its start, whatever the simulated target's limit
(:data:`tools.common.presets.MAX_RUN_S`) is; the simulated target keeps that limit.

In-process runs on python-can's ``virtual`` bus with no ECU on it: the driver brakes alone. The
plant's limit of the simulated target is shortened (a test double of a stop longer than it,
such as an icy stop from 250 km/h with the driver alone, 30 s on the wall clock otherwise).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import tools.campaign.cases
from plant.node import PlantNode
from tools.campaign.cases import Case, Perturbation, plant_config
from tools.common.presets import MAX_RUN_S
from tools.common.stop import Stop
from tools.jitter import cli as jitter
from vbus.wall import MAX_DURATION

SIM_LIMIT_S = 0.3  # the simulated target's limit here, shorter than every stop below
MAX_S = 0.8
ARGV = ["--target", "bus", "-i", "virtual", "-c", "jitter-max-s", "--roads", "dry", "--speeds",
        "50", "--periods", "10", "--jitters", "0", "--faults", "", "--no-figure", "--pause-s",
        "0", "--wait-ecu-s", "0", "--max-s", str(MAX_S)]  # fmt: skip


def test_a_bus_case_runs_to_its_max_s_past_the_simulated_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(tools.campaign.cases, "MAX_RUN_S", SIM_LIMIT_S)
    plants: list[PlantNode] = []
    real = tools.campaign.cases.make_plant

    def kept(*args: Any, **kwargs: Any) -> PlantNode:
        plants.append(real(*args, **kwargs))
        return plants[-1]

    monkeypatch.setattr(tools.campaign.cases, "make_plant", kept)
    out = tmp_path / "out"
    rc = jitter.main([*ARGV, "--out", str(out)])
    capsys.readouterr()
    (row,) = json.loads((out / "results.json").read_text(encoding="utf-8"))["cases"]
    (plant,) = plants
    # Not stopped by then (50 km/h takes seconds): the stop ran its --max-s, and says why.
    assert row["wall"]["stop_reason"] == MAX_DURATION
    assert not row["metrics"]["stopped"] and rc == 1
    assert plant.time_ns / 1e9 > SIM_LIMIT_S + 0.2
    assert plant.config.max_duration_ns == round(MAX_S * 1e9)


def test_the_simulated_target_keeps_its_limit() -> None:
    case = Case("fblpid_dry_50kmh_T10_J0", Stop(road="dry", speed_kmh=50.0), Perturbation(), 1)
    assert plant_config(case).max_duration_ns == round(MAX_RUN_S * 1e9)
