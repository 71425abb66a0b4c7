"""A ``--dbc`` must keep the wire contract the nodes are written against (its message and signal
names, the E2E protection of each message, a non-zero scale): else one line before the run,
never a node that dies on its first frame with ``error: float divmod()`` or ``'PLANT_STATE'``."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from dbc.codec import Codec
from ecu.errors import ParameterError
from ecu.status import StatusEncoder
from tools.nodes.config import SENT_RANGES, ConfigError, load_codec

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


def _narrowed(signal: str, old: str, new: str) -> str:
    line = _signal_line(signal)
    assert old in line
    return SHIPPED.replace(line, line.replace(old, new))


def _unsent(signal: str, old: str, new: str, needed: str, sender: str = "ECU") -> tuple[str, str]:
    """A mutant whose ``signal`` (``MESSAGE.name``) has the range ``new`` (``[low|high]``)
    instead of ``old``, without ``needed``, which ``sender`` sends; and its problem."""
    shown = new.replace("|", ", ")
    problem = f"{signal}: its DBC range {shown} does not contain {needed}, which the {sender} sends"
    return _narrowed(signal.split(".")[1], old, new), problem


# A range narrower than what a node sends unclamped: each ran and then died at its first
# encode ("brake-ecu: error: ECU_STATUS.FaultRxTimeout: 0 outside [1, 1]", the same for
# PressureCmd's 0 and the plant's PedalPressed 0), or ran with every frame of its CRC above
# the range rejected by the receiver (the plant: 253 range rejections in one stop).
MUTANTS |= {
    "PressureCmd above 0": _unsent("BRAKE_PRESSURE_CMD.PressureCmd", "[0|250]", "[5|250]", "0"),
    "fault flag always set": _unsent("ECU_STATUS.FaultRxTimeout", "[0|1]", "[1|1]", "[0, 1]"),
    "count above 0": _unsent("ECU_STATUS.AuthFailures", "[0|255]", "[1|255]", "0"),
    "pedal flag always set": _unsent(
        "BRAKE_DEMAND.PedalPressed", "[0|1]", "[1|1]", "[0, 1]", "PLANT"
    ),
    # The plant sends a released pedal's 0 bar (with PedalPressed 0) and a standing wheel's
    # and car's 0, parked before a stop, unclamped: a DBC whose minimum is above 0 cannot
    # carry them (and a clamp up to it would show a pressure the driver is not applying, a
    # locked wheel turning).
    "released pedal's pressure above 0": _unsent(
        "BRAKE_DEMAND.DriverPressure", "[0|250]", "[5|250]", "0", "PLANT"
    ),
    "standing wheel's speed above 0": _unsent(
        "WHEEL_SPEED.WheelSpeed", "[0|400]", "[1|400]", "0", "PLANT"
    ),
    "standing car's speed above 0": _unsent(
        "WHEEL_SPEED.VehicleSpeed", "[0|120]", "[1|120]", "0", "PLANT"
    ),
    "CRC narrowed": _unsent(
        "BRAKE_PRESSURE_CMD.BRAKE_PRESSURE_CMD_CRC", "[0|255]", "[0|100]", "[0, 255]"
    ),
    # Written raw with a key: a decoder that range-checks them (a DBC that takes the codec's
    # general path) would reject genuine frames as out of range.
    "SecOC MAC narrowed": _unsent(
        "BRAKE_PRESSURE_CMD.BRAKE_PRESSURE_CMD_MAC", "[0|16777215]", "[0|1000]", "[0, 16777215]"
    ),
    "SecOC freshness narrowed": _unsent(
        "BRAKE_DEMAND.BRAKE_DEMAND_Freshness", "[0|255]", "[0|15]", "[0, 255]", "PLANT"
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


def _node_on_virtual(module: str, dbc: Path, *flags: str) -> subprocess.CompletedProcess[str]:
    """``python -m <module> -i virtual --dbc <dbc> <flags>``, run to its end."""
    return subprocess.run(
        [sys.executable, "-m", module, "-i", "virtual", "--dbc", str(dbc), *flags],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_brake_plant_refuses_it_before_the_run(tmp_path: Path) -> None:
    path = tmp_path / "scale0.dbc"
    path.write_text(MUTANTS["scale 0"][0], encoding="utf-8")
    proc = _node_on_virtual("plant", path, "--timeout-s", "1")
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


#: Narrowed ranges (signal, shipped, narrowed) of what the nodes clamp into the DBC's range,
#: encode by name or wrap at the DBC's maximum: the DBC's own to choose.
CLAMPED = [
    ("WheelSpeed", "[0|400]", "[0|50]"),
    ("DriverPressure", "[0|250]", "[0|100]"),
    ("VehicleSpeed", "[0|120]", "[0|50]"),
    ("PressureCmd", "[0|250]", "[0|100]"),
    ("SlipEstimate", "[-2|2]", "[0.1|1]"),
    ("RejectedFrames", "[0|65535]", "[0|10]"),
    ("EcuState", "[0|3]", "[1|3]"),
    ("WHEEL_SPEED_Counter", "[0|14]", "[0|7]"),
    ("TrueSlip", "[-1|1]", "[0.1|1]"),
]


@pytest.mark.parametrize(("signal", "shipped", "narrowed"), CLAMPED)
def test_a_narrower_range_of_what_the_nodes_clamp_is_accepted(
    tmp_path: Path, signal: str, shipped: str, narrowed: str
) -> None:
    path = tmp_path / "narrow.dbc"
    path.write_text(_narrowed(signal, shipped, narrowed), encoding="utf-8")
    load_codec(str(path))


def test_brake_ecu_refuses_a_range_it_cannot_send_before_the_run(tmp_path: Path) -> None:
    path = tmp_path / "narrow.dbc"
    path.write_text(MUTANTS["fault flag always set"][0], encoding="utf-8")
    proc = _node_on_virtual("ecu", path, "--duration-s", "1")
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        f"brake-ecu: error: DBC {str(path)!r} does not fit the nodes: "
        + MUTANTS["fault flag always set"][1]
    ]


def test_each_range_sent_unclamped_names_a_signal_the_shipped_dbc_contains() -> None:
    database = Codec().database
    for (message, signal), (low, high) in SENT_RANGES.items():
        found = database.get_message_by_name(message).get_signal_by_name(signal)
        assert found.minimum is not None and found.minimum <= low <= high
        assert found.maximum is not None and high <= found.maximum


@pytest.mark.parametrize("signal", ["RejectedFrames", "AuthFailures"])
def test_a_count_without_a_dbc_maximum_is_one_clear_error(tmp_path: Path, signal: str) -> None:
    # A DBC range [0|0] is none (cantools): brake-ecu said only "error: cannot convert float
    # infinity to integer", the ECU saturating the count at that maximum.
    old = "[0|65535]" if signal == "RejectedFrames" else "[0|255]"
    path = tmp_path / "no_range.dbc"
    path.write_text(_narrowed(signal, old, "[0|0]"), encoding="utf-8")
    with pytest.raises(ParameterError) as caught:
        StatusEncoder(load_codec(str(path)), "fblpid")
    assert str(caught.value) == f"ECU_STATUS.{signal} needs a DBC maximum (it saturates there)"
