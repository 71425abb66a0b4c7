"""brake-jitter --target bus names what its verdicts alone do not tell: another sender on the
plant's own ids, an ECU that goes silent mid-case and the plant's own schedule running late (a
``J0`` case is then no 0 ms-jitter measurement).

On python-can's ``virtual`` bus inside this process (no echoes), a DUT in a thread.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import vbus.cli_common
import vbus.wall
from dbc.frame import Frame
from tests.helpers.bus_dut import CODEC, command, dut_on, spoofed_wheel_speed, warnings_of
from tools.jitter import cli as jitter

SMALL = ["--roads", "dry", "--speeds", "50", "--periods", "10", "--jitters", "0", "--faults", ""]
BUS = ["--target", "bus", "-i", "virtual", "--max-s", "0.3", "--no-figure",
       "--pause-s", "0", "--wait-ecu-s", "0"]  # fmt: skip
PREFIX = "brake-jitter: warning: 1 "


def _case(
    out: Path, capsys: pytest.CaptureFixture[str], frames: Callable[[int], Frame | None] | None
) -> tuple[dict[str, Any], list[str]]:
    """One bus case on the channel ``out.name``, its results in ``out``, beside a DUT that,
    from the plant's first WHEEL_SPEED on, sends ``frames(k)`` every 10 ms until it gives
    None: the row and the warnings."""
    channel = out.name
    with dut_on(channel, frames, 0.01):
        jitter.main([*SMALL, *BUS, "-c", channel, "--out", str(out)])
    (row,) = json.loads((out / "results.json").read_text(encoding="utf-8"))["cases"]
    return row, warnings_of(capsys.readouterr().err, PREFIX)


def _warning(warnings: list[str], containing: str) -> str:
    (named,) = [w for w in warnings if containing in w]
    return named


def test_a_spoofer_on_the_plants_ids_is_counted_and_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    row, warnings = _case(tmp_path / "jwatch-spoof", capsys, spoofed_wheel_speed)
    count = row["wall"]["foreign_on_own_ids"]
    assert count > 5
    assert _warning(warnings, "another sender on our ids") == (
        f"case(s) with frames of another sender on our ids, the first {row['key']}: {count} "
        "frames on the ids the plant sends came from another sender (a bus conflict or a "
        "spoofer): the ECU did not see the plant's frames alone"
    )


def test_an_ecu_that_goes_silent_mid_case_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    row, warnings = _case(
        tmp_path / "jwatch-dies", capsys, lambda k: command(k) if k < 10 else None
    )
    wall = row["wall"]
    assert row["metrics"]["commands_accepted"] > 0 and wall["command_timeouts"] == 1
    assert wall["ecu_control_s"] > 0.0 and wall["driver_fallback_s"] > 0.1
    assert _warning(warnings, "commands timed out").startswith(
        f"case(s) in which the ECU's commands timed out (it went silent or late), the first "
        f"{row['key']}: 1 timeout(s), driver fallback "
    )


def test_a_late_plant_schedule_marks_the_case_and_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # Every percentile 9.37 ms: what the flooded host measured in bus_dry_50kmh_T10_J0.
    monkeypatch.setattr(vbus.wall.WallStats, "lateness_percentile_ns", lambda self, q: 9_370_000)
    row, warnings = _case(tmp_path / "jwatch-late", capsys, None)
    assert row["wall"]["schedule_late"] is True
    assert _warning(warnings, "schedule was late") == (
        f"case(s) whose plant schedule was late, the first {row['key']}: the plant's own tick "
        "lateness p90 9.37 ms, above 2.5 ms (a quarter of its 10 ms WHEEL_SPEED period): its "
        "frames went out late; its injected 0 ms jitter is not what the ECU saw"
    )


def test_a_case_on_time_alone_on_the_bus_is_not_marked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(vbus.wall.WallStats, "lateness_percentile_ns", lambda self, q: 100_000)
    row, warnings = _case(tmp_path / "jwatch-on-time", capsys, None)
    wall = row["wall"]
    assert wall["schedule_late"] is False and wall["foreign_on_own_ids"] == 0
    assert wall["command_timeouts"] == 0 and wall["ecu_control_s"] == 0.0
    assert not any("schedule was late" in w or "our ids" in w for w in warnings)


def test_an_ecu_whose_commands_never_set_the_brake_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # An ECU stuck in FAULT: valid commands every 10 ms, each AbsActive 0 (the driver's
    # pressure); taken, none controlling.
    def fault_command(k: int) -> Frame:
        signals = {"PressureCmd": 150.0, "AbsActive": 0, "PressureCmdInvalid": 0}
        return CODEC.encode("BRAKE_PRESSURE_CMD", signals, k % 15)

    row, warnings = _case(tmp_path / "jwatch-fault", capsys, fault_command)
    assert row["metrics"]["commands_accepted"] > 0 and row["wall"]["ecu_control_s"] == 0.0
    assert _warning(warnings, "never set the brake").startswith(
        f"case(s) in which the ECU's commands never set the brake, the first {row['key']}: "
    )


def test_after_a_flood_the_spoofer_warning_says_own_echoes_may_be_among_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # The campaign's echo filter forgot 7 echoes during the case (a flood): an own echo that
    # came back after is delivered as a stranger's, so the warning does not assert a spoofer.
    opened = vbus.cli_common.open_bus_from_args

    class _Forgetting:
        def __init__(self, bus: Any) -> None:
            self._bus, self._reads = bus, 0

        @property
        def echoes_forgotten(self) -> int:  # before the case's run, then after it
            self._reads += 1
            return 3 if self._reads == 1 else 10

        def __getattr__(self, name: str) -> Any:
            return getattr(self._bus, name)

    monkeypatch.setattr(vbus.cli_common, "open_bus_from_args", lambda a: _Forgetting(opened(a)))
    row, warnings = _case(tmp_path / "jwatch-forgot", capsys, spoofed_wheel_speed)
    assert row["wall"]["echoes_forgotten"] == 7
    named = _warning(warnings, "another sender on our ids")
    assert "came from another sender" not in named
    assert "the plant's own echoes that came back after the runner forgot 7" in named
