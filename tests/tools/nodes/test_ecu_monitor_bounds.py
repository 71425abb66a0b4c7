"""What a hostile sender cannot make brake-ecu's monitor do: print a line per state change
without bound (the lines are rate-bounded, the counts in the summary stay exact), or call the
ECU's own late echoes another sender's; and ``--timeout-factor`` has an upper bound."""

from __future__ import annotations

import re

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from tests.helpers.cli import usage_error_lines
from tools.nodes import ecu_cli
from tools.nodes.ecu_monitor import STATE_LINES_BURST, STATE_LINES_PER_S, EcuMonitor

MS = 1_000_000
S = 1_000_000_000
CODEC = Codec()
STATE_LINE = re.compile(r"^brake-ecu: +[0-9.]+ s [A-Z]+ -> [A-Z]+ \(faults ")


def plant_frames(k: int, vehicle_speed: float) -> tuple[Frame, Frame]:
    """The plant's ``BRAKE_DEMAND`` (braking) and ``WHEEL_SPEED`` of cycle ``k``."""
    demand = CODEC.encode("BRAKE_DEMAND", {"DriverPressure": 100.0, "PedalPressed": 1}, k)
    sample = CODEC.encode(
        "WHEEL_SPEED",
        {"WheelSpeed": 60.0, "VehicleSpeed": vehicle_speed, "WheelSpeedValid": 1,
         "VehicleSpeedValid": 1},
        k,
    )  # fmt: skip
    return demand, sample


def traffic(
    monitor: EcuMonitor,
    start_ms: int,
    duration_ms: int,
    *,
    vehicle_speed: float | None = 20.0,
) -> None:
    """A plant's frames every 10 ms over ``duration_ms`` from ``start_ms``, the ECU ticked as
    it asks; ``vehicle_speed`` None: alternating 0 and 120 m/s frame by frame (the flood of a
    hostile sender), else that speed."""
    for k in range(start_ms // 10, (start_ms + duration_ms) // 10):
        now = k * 10 * MS
        while monitor.next_deadline_ns() <= now:
            monitor.on_tick(monitor.next_deadline_ns())
        speed = (120.0 if k % 2 else 0.0) if vehicle_speed is None else vehicle_speed
        demand, sample = plant_frames(k, speed)
        monitor.on_frame(demand, now)
        monitor.on_frame(sample, now)


def silence(monitor: EcuMonitor, start_ms: int, duration_ms: int) -> None:
    """No frame for ``duration_ms`` from ``start_ms``: the ECU ticked only."""
    end = (start_ms + duration_ms) * MS
    while monitor.next_deadline_ns() <= end:
        monitor.on_tick(monitor.next_deadline_ns())


def state_lines(capsys: pytest.CaptureFixture[str]) -> tuple[list[str], list[str]]:
    """The state-change lines on stderr, and the others."""
    err = capsys.readouterr().err.splitlines()
    return [s for s in err if STATE_LINE.match(s)], [s for s in err if not STATE_LINE.match(s)]


def test_a_state_change_flood_prints_a_bounded_number_of_lines_and_counts_all(
    capsys: pytest.CaptureFixture[str],
) -> None:
    monitor = EcuMonitor(EcuNode(EcuConfig(), codec=CODEC), CODEC)
    traffic(monitor, 0, 4000, vehicle_speed=None)
    changes = sum(monitor.transitions.values())
    assert changes >= 390  # the flood made the ECU switch at (about) every frame
    printed, others = state_lines(capsys)
    assert len(printed) <= STATE_LINES_BURST + 4 * STATE_LINES_PER_S
    notes = [line for line in others if "not printed" in line]
    assert len(notes) == 1 and notes[0].startswith("brake-ecu: warning: "), others
    summary = monitor.summary()
    assert f"state changes {changes} ({changes - len(printed)} not printed)" in summary
    assert f"fault entries {monitor.fault_entries}," in summary
    # A second flood after a quiet spell: printed again from a full bucket, no second note.
    silence(monitor, 4000, 10_000)
    traffic(monitor, 14_000, 1000, vehicle_speed=None)
    printed_again, others = state_lines(capsys)
    assert len(printed_again) >= STATE_LINES_BURST
    assert not [line for line in others if "not printed" in line]
    total = sum(monitor.transitions.values())
    unprinted = total - len(printed) - len(printed_again)
    assert f"state changes {total} ({unprinted} not printed)" in monitor.summary()


def test_a_run_of_stops_and_plant_restarts_prints_every_state_change(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The plant brakes, goes away (FAULT on the timeout) and comes back, ten times over, one
    restart a second: every change printed, no note, the summary without a not-printed
    count."""
    monitor = EcuMonitor(EcuNode(EcuConfig(), codec=CODEC), CODEC)
    for stop in range(10):
        start = stop * 1000
        traffic(monitor, start, 300, vehicle_speed=20.0)
        traffic(monitor, start + 300, 300, vehicle_speed=0.0)
        silence(monitor, start + 600, 400)
    changes = sum(monitor.transitions.values())
    assert changes >= 30 and monitor.fault_entries == 10
    printed, others = state_lines(capsys)
    assert len(printed) == changes
    assert not [line for line in others if "not printed" in line]
    summary = monitor.summary()
    assert f"state changes {changes}, fault entries 10," in summary
    assert "not printed" not in summary


def test_a_burst_of_changes_at_once_is_printed_whole(capsys: pytest.CaptureFixture[str]) -> None:
    # The bucket starts full: a burst of STATE_LINES_BURST changes in a row, all printed.
    monitor = EcuMonitor(EcuNode(EcuConfig(), codec=CODEC), CODEC)
    traffic(monitor, 0, 10 * (STATE_LINES_BURST - 1) + 10, vehicle_speed=None)
    assert sum(monitor.transitions.values()) == STATE_LINES_BURST
    printed, _ = state_lines(capsys)
    assert len(printed) == STATE_LINES_BURST


def own_frames(count: int) -> list[tuple[Frame, int]]:
    """``count`` commands of an ECU like ours (as its late echoes would come back)."""
    other = EcuMonitor(EcuNode(EcuConfig(), codec=CODEC), CODEC, echo=False)
    frames: list[tuple[Frame, int]] = []
    for k in range(count):
        now = k * 10 * MS
        demand, sample = plant_frames(k, 20.0)
        other.on_frame(demand, now)
        frames += [(f, now) for f in other.on_frame(sample, now)]
    return frames


@pytest.mark.parametrize("forgotten", [0, 9000])
def test_frames_on_our_ids_are_another_senders_only_when_no_echo_was_forgotten(
    capsys: pytest.CaptureFixture[str], forgotten: int
) -> None:
    monitor = EcuMonitor(EcuNode(EcuConfig(), codec=CODEC), CODEC)
    monitor.echoes_forgotten = lambda: forgotten
    for frame, now in own_frames(30):
        monitor.on_frame(frame, now)
    total = sum(monitor.foreign_on_own_ids.values())
    assert total >= 30
    warned = [line for line in capsys.readouterr().err.splitlines() if "warning:" in line]
    (warning,) = [line for line in warned if "the ids the ECU sends" in line]
    summary = monitor.summary()
    if not forgotten:
        assert "from another sender" in warning
        assert f"frames on our ids from another sender {total} " in summary
        assert "forgotten" not in warning + summary
        return
    assert "from another sender" not in warning
    assert f"{forgotten} echoes forgotten" in warning
    assert "own echo" in warning
    assert "from another sender" not in summary
    assert f"frames on our ids {total} {dict(monitor.foreign_on_own_ids)}" in summary
    assert f"own echoes that came back after {forgotten} were forgotten" in summary


def test_the_monitor_reads_the_runners_echo_counts() -> None:
    class Runner:
        def __init__(self) -> None:
            self.counted = 0
            self.stats = type("Stats", (), {"echoes_forgotten": 0})()

        def count_echoes(self) -> None:
            self.counted += 1
            self.stats.echoes_forgotten = 7 * self.counted

    monitor = EcuMonitor(EcuNode(EcuConfig(), codec=CODEC), CODEC, echo=False)
    runner = Runner()
    monitor.read_echoes_of(runner)  # type: ignore[arg-type]
    assert monitor.echoes_forgotten() == 7
    assert monitor.echoes_forgotten() == 14  # read afresh each time


@pytest.mark.parametrize("value", ["99999999999999999999", "51"])
def test_a_timeout_factor_above_its_bound_is_a_usage_error_naming_the_range(
    capsys: pytest.CaptureFixture[str], value: str
) -> None:
    argv = ["-i", "virtual", "-c", "mon-bounds", "--duration-s", "0.05", "--timeout-factor", value]
    err = usage_error_lines(capsys, ecu_cli.main, argv)
    assert err[-1] == (
        f"brake-ecu: error: argument --timeout-factor: must be from 1 to 50, got '{value}'"
    )


def test_the_largest_timeout_factor_is_accepted_and_named_in_the_help() -> None:
    parser = ecu_cli.build_parser()
    assert parser.parse_args(["--timeout-factor", "50"]).timeout_factor == 50
    (action,) = [a for a in parser._actions if "--timeout-factor" in a.option_strings]
    assert action.help is not None and "1-50" in action.help
