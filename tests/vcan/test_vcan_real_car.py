"""The real-car options on SocketCAN vcan0, recorded by candump (``bash tests/vcan_tier.sh``):
brake-plant with the tone wheel, the accelerometer and the valves against brake-ecu
estimating the vehicle speed; :mod:`tests.process.real_car` says what the run must show, and
``cantools decode`` reads candump's own output (LONG_ACCEL and ECU_SPEED_ESTIMATE included)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.process.procs import assert_decodes_and_passes_e2e, plant_and_ecu_under_candump, read_log
from tests.process.real_car import ECU_FLAGS, PLANT_FLAGS, check_real_car_run

pytestmark = pytest.mark.vcan


def test_real_car_stop_on_vcan0_with_candump(tmp_path: Path) -> None:
    candump = shutil.which("candump")
    if candump is None:
        pytest.skip("can-utils' candump is not installed")
    results = tmp_path / "plant.json"
    bus = ["-i", "socketcan", "-c", "vcan0"]
    run = plant_and_ecu_under_candump(
        candump, tmp_path / "candump.log", bus, ECU_FLAGS, [*PLANT_FLAGS, "--results", str(results)]
    )
    assert run.plant.returncode == 0, run.plant.stderr
    assert run.ecu_returncode == 0, run.ecu_text
    recorded = read_log(run.dump_file)
    assert assert_decodes_and_passes_e2e(run.dump_file, recorded) > 500
    print(check_real_car_run(results, recorded))
