"""A ``--dbc`` must keep the wire contract the nodes are written against (its message and signal
names, the E2E protection of each message, a non-zero scale): else one line before the run,
never a node that dies on its first frame with ``error: float divmod()`` or ``'PLANT_STATE'``."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tools.nodes.config import ConfigError, load_codec

ROOT = Path(__file__).resolve().parents[3]
SHIPPED = (ROOT / "dbc" / "brake.dbc").read_text(encoding="utf-8")


def _signal_line(name: str) -> str:
    match = re.search(rf"^ SG_ {name} : .*$", SHIPPED, re.M)
    assert match is not None
    return match.group(0)


def _message_block(name: str) -> str:
    match = re.search(rf"^BO_ \d+ {name}: .*\n(?: SG_ .*\n)*", SHIPPED, re.M)
    assert match is not None
    return match.group(0)


def _without_message(name: str) -> str:
    block = _message_block(name)
    ident = block.split()[1]
    # Its comments and attributes go with it (cantools refuses them on a missing message).
    lines = [x for x in SHIPPED.replace(block, "").splitlines() if f" {ident} " not in x]
    return "\n".join(lines) + "\n"


WHEEL_SPEED = _signal_line("WheelSpeed")
#: The problem of a WheelSpeed whose range its 16 bits cannot carry: the plant died on its
#: first WHEEL_SPEED with "error: WHEEL_SPEED: can't convert negative int to unsigned".
UNFIT = "WHEEL_SPEED.WheelSpeed: its range [0, 400] does not fit its 16 bits"


def _wheel_speed_scaled(scale_offset: str) -> str:
    return SHIPPED.replace(WHEEL_SPEED, WHEEL_SPEED.replace("(0.01,0)", scale_offset))


MUTANTS = {
    "scale 0": (_wheel_speed_scaled("(0,0)"), "WHEEL_SPEED.WheelSpeed has scale 0"),
    "offset beyond the bits": (_wheel_speed_scaled("(1e300,1e300)"), UNFIT),
    "negative scale": (_wheel_speed_scaled("(-0.01,0)"), UNFIT),
    "scale too fine for the bits": (_wheel_speed_scaled("(0.001,0)"), UNFIT),
    "message missing": (_without_message("PLANT_STATE"), "no message PLANT_STATE"),
    "signal missing": (
        SHIPPED.replace(WHEEL_SPEED + "\n", "").replace(
            'CM_ SG_ 176 WheelSpeed "Wheel angular speed (400 rad/s covers 300 km/h at r = '
            '0.3 m with margin).";\n',
            "",
        ),
        "WHEEL_SPEED lacks signal WheelSpeed",
    ),
    "signal added": (
        SHIPPED.replace(WHEEL_SPEED, WHEEL_SPEED + '\n SG_ Extra : 48|8@1+ (1,0) [0|255] "" ECU'),
        "WHEEL_SPEED has signal Extra",
    ),
    "id shared": (
        SHIPPED.replace("BO_ 176 WHEEL_SPEED:", "BO_ 1280 WHEEL_SPEED:"),
        "PLANT_STATE has the id 0x500 of WHEEL_SPEED",
    ),
    "protection removed": (
        SHIPPED.replace('BA_ "E2E_Profile" BO_ 512 1;\n', ""),
        "ECU_STATUS is not E2E protected",
    ),
    # The plant reads AbsActive as a number: with a value table the codec gives its name
    # ("On"), which is never 1, so every command was taken and none ever controlled the brake.
    "value table added": (
        SHIPPED + 'VAL_ 160 AbsActive 0 "Off" 1 "On" ;\n',
        "BRAKE_PRESSURE_CMD.AbsActive has a value table (the nodes read it as a number)",
    ),
    # The plant's readiness and the jitter suite read EcuState by its names.
    "value table renamed": (
        SHIPPED.replace('1 "STANDBY" 2 "ACTIVE"', '1 "Standby" 2 "Active"'),
        "ECU_STATUS.EcuState's value table is not the shipped DBC's",
    ),
}


@pytest.mark.parametrize("case", sorted(MUTANTS))
def test_a_dbc_off_the_contract_is_one_config_error(tmp_path: Path, case: str) -> None:
    text, problem = MUTANTS[case]
    assert text != SHIPPED
    path = tmp_path / "mutant.dbc"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as exc:
        load_codec(str(path))
    message = str(exc.value)
    assert message.startswith(f"DBC {str(path)!r} does not fit the nodes: ")
    assert problem in message and "\n" not in message


def test_the_shipped_dbc_and_one_with_other_ids_and_positions_are_accepted(
    tmp_path: Path,
) -> None:
    # Ids and bit positions are the DBC's to choose (only names and protection are contract).
    load_codec(str(ROOT / "dbc" / "brake.dbc"))
    moved = SHIPPED.replace(" 176 ", " 177 ").replace(
        WHEEL_SPEED, WHEEL_SPEED.replace("16|16@1+", "48|16@1+")
    )
    moved = moved.replace(
        _signal_line("VehicleSpeed"), _signal_line("VehicleSpeed").replace("32|16@1+", "16|16@1+")
    )
    path = tmp_path / "moved.dbc"
    path.write_text(moved, encoding="utf-8")
    codec = load_codec(str(path))
    assert codec.frame_id("WHEEL_SPEED") == 177


def test_brake_plant_refuses_it_before_the_run(tmp_path: Path) -> None:
    path = tmp_path / "scale0.dbc"
    path.write_text(MUTANTS["scale 0"][0], encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-m", "plant", "-i", "virtual", "--dbc", str(path), "--timeout-s", "1"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("brake-plant: error: DBC "), proc.stderr
    assert "WHEEL_SPEED.WheelSpeed has scale 0" in lines[0]


def test_a_binary_file_as_dbc_is_one_short_printable_line(tmp_path: Path) -> None:
    # cantools' syntax error quotes the whole offending line: a file of one 1 MB line of control
    # bytes would put all of it on the terminal.
    dbc = tmp_path / "garbage.dbc"
    dbc.write_bytes(b"\x00\x1b[2J\x07" * 250_000)
    with pytest.raises(ConfigError) as caught:
        load_codec(str(dbc))
    message = str(caught.value)
    assert message.startswith(f"cannot read DBC {str(dbc)!r}: ") and "Invalid syntax" in message
    assert len(message) < 400 and message.isprintable(), message[:400]
