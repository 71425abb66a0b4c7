"""brake-plant's --driver-pressure-bar range comes from the DBC (the signal it is sent in)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from dbc.codec import Codec
from tools.nodes import plant_cli

ROOT = Path(__file__).resolve().parents[3]
PEDAL_220 = ("--driver-pressure-bar", "220")


def _shipped_maximum() -> float:
    message = Codec().database.get_message_by_name("BRAKE_DEMAND")
    maximum = message.get_signal_by_name("DriverPressure").maximum
    assert maximum is not None
    return float(maximum)


def test_the_flag_range_is_the_shipped_dbc_range() -> None:
    assert _shipped_maximum() == plant_cli.MAX_DRIVER_PRESSURE_BAR
    args = plant_cli.build_parser().parse_args(
        ["--driver-pressure-bar", str(plant_cli.MAX_DRIVER_PRESSURE_BAR)]
    )
    assert args.driver_pressure_bar == _shipped_maximum()


def test_a_dbc_with_a_lower_range_refuses_a_pedal_above_it(tmp_path: Path) -> None:
    shipped = (ROOT / "dbc" / "brake.dbc").read_text(encoding="utf-8")
    old = f"[0|{_shipped_maximum():g}]"
    line = next(x for x in shipped.splitlines() if "SG_ DriverPressure" in x)
    assert old in line
    low = tmp_path / "low.dbc"
    low.write_text(shipped.replace(line, line.replace(old, "[0|200]")), encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-m", "plant", "-i", "virtual", "--dbc", str(low), *PEDAL_220],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        "brake-plant: error: --driver-pressure-bar 220 is above the DBC's range of "
        "BRAKE_DEMAND.DriverPressure (at most 200 bar)"
    ]
