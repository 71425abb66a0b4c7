"""The plant against an ECU of the user's own with a DBC of its own (``--dbc``): ranges are the
DBC's, so a command can decode in its DBC's range and still be no pressure the plant can apply.
Such a command is a counted ``range`` rejection, never an exception out of the node (which
ended brake-plant's whole run with one ``error:`` line)."""

from __future__ import annotations

from pathlib import Path

import pytest

from plant.config import PlantConfig
from plant.node import PlantNode
from tools.nodes.config import load_codec

ROOT = Path(__file__).resolve().parents[2]
MS = 1_000_000


@pytest.fixture
def signed_pressure_dbc(tmp_path: Path) -> Path:
    """The shipped DBC with PressureCmd signed, -50..250 bar (off no contract: ranges and
    signedness are a DBC's own)."""
    shipped = (ROOT / "dbc" / "brake.dbc").read_text(encoding="utf-8")
    line = next(x for x in shipped.splitlines() if x.startswith(" SG_ PressureCmd "))
    signed = line.replace("16@1+ (0.01,0) [0|250]", "16@1- (0.01,0) [-50|250]")
    assert signed != line
    path = tmp_path / "signed.dbc"
    path.write_text(shipped.replace(line, signed), encoding="utf-8")
    return path


def test_a_negative_pressure_command_is_a_counted_range_rejection(
    signed_pressure_dbc: Path,
) -> None:
    # A DBC whose PressureCmd is signed lets an ECU send -10 bar: the plant rejects it as out
    # of range (counted), it does not raise from on_frame.
    codec = load_codec(str(signed_pressure_dbc))
    node = PlantNode(PlantConfig(), codec=codec)
    node.on_tick(0)
    signals = {"PressureCmd": 40.0, "AbsActive": 1, "PressureCmdInvalid": 0}
    node.on_frame(codec.encode("BRAKE_PRESSURE_CMD", signals, 0), 1 * MS)
    assert node.commands_accepted == 1 and node.ecu_controls(2 * MS)
    negative = codec.encode("BRAKE_PRESSURE_CMD", {**signals, "PressureCmd": -10.0}, 1)
    assert codec.decode(negative).signals["PressureCmd"] == -10.0  # in its DBC's range
    assert node.on_frame(negative, 2 * MS) == []
    assert node.rejected["range"] == 1 and node.commands_accepted == 1
    assert node.commanded_pressure_bar == 40.0  # the last valid command holds
    # Its counter was not taken as the reference: the next genuine command follows the first.
    node.on_frame(codec.encode("BRAKE_PRESSURE_CMD", signals, 1), 3 * MS)
    assert node.commands_accepted == 2 and node.rejected["counter"] == 0
