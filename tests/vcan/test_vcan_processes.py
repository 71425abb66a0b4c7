"""brake-plant and brake-ecu as two processes on SocketCAN vcan0, recorded by candump.

Runs inside run-in-vcan (``bash tests/vcan_tier.sh``). ``candump -L vcan0`` records the traffic
and ``cantools decode dbc/brake.dbc`` reads candump's own output; every protected frame passes
the E2E check. Same timeouts as the netns tier's comparison: a one-CPU guest stalls as well.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.process.procs import assert_decodes_and_passes_e2e, plant_and_ecu_under_candump, read_log

pytestmark = pytest.mark.vcan

BUS = ["-i", "socketcan", "-c", "vcan0"]


def test_plant_and_ecu_on_vcan0_with_candump(tmp_path: Path) -> None:
    candump = shutil.which("candump")
    if candump is None:
        pytest.skip("can-utils' candump is not installed")
    dump_file = tmp_path / "candump.log"
    results = tmp_path / "plant.json"
    run = plant_and_ecu_under_candump(
        candump,
        dump_file,
        BUS,
        ["--controller", "fblpid", "--timeout-factor", "10"],
        ["--road", "dry", "--speed-kmh", "80", "--actuator", "fast",
         "--command-timeout-factor", "10", "--results", str(results),
         "--log", str(tmp_path / "plant.log")],
    )  # fmt: skip
    plant = run.plant
    assert plant.returncode == 0, plant.stderr
    assert run.ecu_returncode == 0, run.ecu_text
    stop = json.loads(results.read_text())["stops"][0]
    assert stop["completed"] and stop["ecu_ready_at_start"]
    assert stop["commands_accepted"] > 100
    # candump saw the whole stop that the plant logged (it started before the ECU did).
    recorded = read_log(dump_file)
    plant_log = read_log(tmp_path / "plant.log")
    assert len(recorded) >= len(plant_log) > 500
    assert all(line.split()[1] == "vcan0" for line in dump_file.read_text().splitlines())
    assert assert_decodes_and_passes_e2e(dump_file, recorded) > 500
