"""A ``--dbc`` the nodes cannot work with is refused with one line before the run, not run into
a plant that keeps a dead ECU's command for minutes, an ECU that never controls, flags on the
wire nobody set, or a plant that dies at its first frame: its periods
(``GenMsgCycleTime``), its E2E data-id mode, its SecOC attributes, and the ranges the plant's
measurements of the run are sent in."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from dbc.codec import Codec
from plant.config import PlantConfig
from plant.errors import ParameterError
from plant.node import PlantNode
from tools.nodes import config, ecu_cli, plant_cli
from tools.nodes.config import ConfigError, load_codec
from tools.nodes.stop_series import StopSeries

ROOT = Path(__file__).resolve().parents[3]
SHIPPED = (ROOT / "dbc" / "brake.dbc").read_text(encoding="utf-8")
IDS = {
    "BRAKE_PRESSURE_CMD": 160,
    "WHEEL_SPEED": 176,
    "BRAKE_DEMAND": 192,
    "ECU_STATUS": 512,
    "PLANT_STATE": 1280,
}


def _attribute(name: str, message: str, old: str, new: str | None) -> str:
    """The shipped DBC with ``message``'s attribute ``name`` set to ``new`` (None: unset)."""
    line = f'BA_ "{name}" BO_ {IDS[message]} {old};\n'
    assert line in SHIPPED
    return SHIPPED.replace(line, "" if new is None else line.replace(f" {old};", f" {new};"))


def _cycle(message: str, ms: str | None) -> str:
    shipped = str(Codec().database.get_message_by_name(message).cycle_time)
    return _attribute("GenMsgCycleTime", message, shipped, ms)


def _signal(name: str, old: str, new: str) -> str:
    line = next(x for x in SHIPPED.splitlines() if x.startswith(f" SG_ {name} : "))
    assert old in line
    return SHIPPED.replace(line, line.replace(old, new))


def _write(tmp_path: Path, text: str) -> str:
    assert text != SHIPPED
    path = tmp_path / "theirs.dbc"
    path.write_text(text, encoding="utf-8")
    return str(path)


#: Each hole: the DBC and the problem its refusal names.
REFUSED = {
    # The plant's command timeout is 4 x this: 2.95 s after a dead ECU's last command the
    # plant still let it control the brake at 0 bar.
    "command period 65535 ms": (
        _cycle("BRAKE_PRESSURE_CMD", "65535"),
        "BRAKE_PRESSURE_CMD's GenMsgCycleTime 65535 ms is outside [1, 20] ms",
    ),
    # The ECU never controlled (its supervision waited for one frame a minute).
    "wheel speed period 65535 ms": (
        _cycle("WHEEL_SPEED", "65535"),
        "WHEEL_SPEED's GenMsgCycleTime 65535 ms is outside [1, 20] ms",
    ),
    "status period 65535 ms": (
        _cycle("ECU_STATUS", "65535"),
        "ECU_STATUS's GenMsgCycleTime 65535 ms is outside [1, 1000] ms",
    ),
    "command period unset": (
        _cycle("BRAKE_PRESSURE_CMD", None),
        "BRAKE_PRESSURE_CMD has no GenMsgCycleTime (the nodes need one in [1, 20] ms)",
    ),
    # Profile 1's NIBBLE mode writes the data id's nibble into bits 12-15: over the flags.
    "WHEEL_SPEED in NIBBLE mode": (
        _attribute("E2E_DataIDMode", "WHEEL_SPEED", "0", "3"),
        "WHEEL_SPEED: E2E_DataIDMode NIBBLE writes the data id's bits 8-11 into bits 12-15, "
        "where its signals WheelSpeedValid, VehicleSpeedValid are",
    ),
    "BRAKE_PRESSURE_CMD in NIBBLE mode": (
        _attribute("E2E_DataIDMode", "BRAKE_PRESSURE_CMD", "0", "3"),
        "BRAKE_PRESSURE_CMD: E2E_DataIDMode NIBBLE writes the data id's bits 8-11 into bits "
        "12-15, where its signals AbsActive, PressureCmdInvalid are",
    ),
    # The plant died at its first BRAKE_DEMAND ("missing signals [...Freshness, ...MAC]").
    "BRAKE_DEMAND unauthenticated": (
        _attribute("SecOC_AuthenticatorBits", "BRAKE_DEMAND", "24", "0"),
        "BRAKE_DEMAND: SecOC_AuthenticatorBits 0 (not secured), but it has the SecOC fields "
        "BRAKE_DEMAND_Freshness, BRAKE_DEMAND_MAC",
    ),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_load_codec_refuses_it_in_one_line(tmp_path: Path, case: str) -> None:
    text, problem = REFUSED[case]
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as caught:
        load_codec(path)
    message = str(caught.value)
    assert message.startswith(f"DBC {path!r} does not fit the nodes: "), message
    assert problem in message and "\n" not in message


@pytest.mark.parametrize(
    ("case", "tool"),
    [
        ("command period 65535 ms", "brake-plant"),
        ("wheel speed period 65535 ms", "brake-ecu"),
        ("WHEEL_SPEED in NIBBLE mode", "brake-ecu"),
        ("BRAKE_DEMAND unauthenticated", "brake-plant"),
    ],
)
def test_the_nodes_refuse_it_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, tool: str
) -> None:
    text, problem = REFUSED[case]
    path = _write(tmp_path, text)
    argv = ["-i", "virtual", "-c", f"contract-{tool}", "--dbc", path]
    if tool == "brake-ecu":
        code = ecu_cli.main([*argv, "--duration-s", "0.5"])
    else:
        code = plant_cli.main([*argv, "--wait-ecu-s", "0", "--timeout-s", "0.5"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and err[0].startswith(f"{tool}: error: DBC {path!r} does not fit")
    assert problem in err[0]


def test_the_ranges_contain_the_shipped_periods_and_the_flag_range() -> None:
    codec = Codec()
    for name, (low, high) in config.PERIOD_RANGES_MS.items():
        assert low <= codec.database.get_message_by_name(name).cycle_time <= high
    assert config.PERIOD_RANGES_MS["WHEEL_SPEED"] == (1.0, 20.0)


def test_the_shortest_wheel_speed_period_is_accepted(tmp_path: Path) -> None:
    codec = load_codec(_write(tmp_path, _cycle("WHEEL_SPEED", "1")))
    assert codec.period_ns("WHEEL_SPEED") == 1_000_000


# ------------------------------------------------------------------ the ranges of the run
#: DBCs whose ranges cannot carry a stop from 80 km/h: the plant sent 15 m/s for 22 m/s with
#: VehicleSpeedValid 1 (the stop 46.2 m for 33.2), or every WheelSpeed 0 (no stop at all).
NARROW = {
    "VehicleSpeed at most 15 m/s": (
        _signal("VehicleSpeed", "[0|120]", "[0|15]"),
        "the plant would send 22.22 m/s (the start speed) in WHEEL_SPEED.VehicleSpeed, "
        "outside its DBC range [0, 15]",
    ),
    "WheelSpeed at most 0": (
        _signal("WheelSpeed", "(0.01,0) [0|400]", "(-0.01,0) [-655|0]"),
        "the plant would send 74.07 rad/s (the wheel's start speed) in WHEEL_SPEED.WheelSpeed, "
        "outside its DBC range [-655, 0]",
    ),
}


@pytest.mark.parametrize("case", sorted(NARROW))
def test_brake_plant_refuses_a_start_speed_its_dbc_cannot_carry(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str
) -> None:
    text, problem = NARROW[case]
    path = _write(tmp_path, text)
    load_codec(path)  # off no contract of the DBC alone: a slower stop fits it
    code = plant_cli.main(["-i", "virtual", "-c", "contract-range", "--dbc", path])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert err == [f"brake-plant: error: {problem}"]


@pytest.mark.parametrize("case", sorted(NARROW))
def test_every_builder_of_a_plant_refuses_it(tmp_path: Path, case: str) -> None:
    text, problem = NARROW[case]
    codec = load_codec(_write(tmp_path, text))
    with pytest.raises(ParameterError, match=re.escape(problem)):
        PlantNode(PlantConfig(), codec=codec)
    with pytest.raises(ParameterError):
        StopSeries(PlantConfig(), 1, 0, 0, codec)  # before the run, not at the stop's start


def test_a_slow_enough_stop_fits_the_narrow_dbc(tmp_path: Path) -> None:
    codec = load_codec(_write(tmp_path, NARROW["VehicleSpeed at most 15 m/s"][0]))
    PlantNode(PlantConfig(initial_speed_m_s=15.0), codec=codec)


def test_slower_pedal_and_logger_messages_are_accepted(tmp_path: Path) -> None:
    # BRAKE_DEMAND's period sets only the ECU's pedal timeout (4 periods), and no node
    # supervises PLANT_STATE: a DBC sending them every 50 ms (or the log every second) fits.
    for name, period in (("BRAKE_DEMAND", "50"), ("PLANT_STATE", "50"), ("PLANT_STATE", "1000")):
        codec = load_codec(_write(tmp_path, _cycle(name, period)))
        assert codec.database.get_message_by_name(name).cycle_time == int(period)
    with pytest.raises(ConfigError, match=r"BRAKE_DEMAND's GenMsgCycleTime 200 ms is outside"):
        load_codec(_write(tmp_path, _cycle("BRAKE_DEMAND", "200")))
