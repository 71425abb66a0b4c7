"""``--secoc-key`` on the tools: one warning without it, one error line for a bad key file."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.helpers.cli import usage_error_lines
from tools.jitter import cli as jitter
from tools.nodes import ecu_cli, plant_cli
from tools.study import cli as study
from vbus.log import open_log_writer
from vbus.secoc_store import RESERVATION_BLOCK, create_key_file, state_path

VIRTUAL = ["-i", "virtual", "-c", "secoc-cli-test"]


@pytest.fixture
def key(tmp_path: Path) -> Path:
    """A new key file, ``brake.key`` in the test's directory (no freshness state yet)."""
    path = tmp_path / "brake.key"
    create_key_file(path)
    return path


def _main(tool: str) -> Callable[[list[str]], int]:
    """The ``main`` of ``brake-ecu`` or ``brake-plant``."""
    return ecu_cli.main if tool == "ecu" else plant_cli.main


def _stderr_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def test_ecu_without_a_key_says_once_that_commands_are_unauthenticated(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert ecu_cli.main([*VIRTUAL, "--duration-s", "0.2"]) == 0
    lines = _stderr_lines(capsys)
    assert sum("unauthenticated" in line for line in lines) == 1, lines


def test_ecu_with_a_key_reserves_its_freshness_and_does_not_warn(
    key: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert ecu_cli.main([*VIRTUAL, "--duration-s", "0.2", "--secoc-key", str(key)]) == 0
    assert not any("unauthenticated" in line for line in _stderr_lines(capsys))
    entries = json.loads(state_path(key).read_text())["entries"]
    # No plant, so nothing was sent: the run's first reservation (written before anything
    # could be) was given back whole at its end (a receiver's entry appears once it has
    # accepted a frame).
    assert entries == {"BRAKE_PRESSURE_CMD/tx": 0}


def test_plant_with_a_key_reserves_its_own_entries(
    key: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [*VIRTUAL, "--wait-ecu-s", "0", "--max-stop-s", "0.2", "--secoc-key", str(key)]
    assert plant_cli.main(args) in (0, 3)  # no ECU: the stop may not finish in 0.2 s
    assert not any("unauthenticated" in line for line in _stderr_lines(capsys))
    entries = json.loads(state_path(key).read_text())["entries"]
    # It sent BRAKE_DEMAND (secured) for 0.2 s, about 10 frames under its first reservation,
    # and gave back the rest of it: the entry is the last value it used.
    assert set(entries) == {"BRAKE_DEMAND/tx"}
    assert 1 <= entries["BRAKE_DEMAND/tx"] < RESERVATION_BLOCK


@pytest.mark.parametrize("tool", ["ecu", "plant"])
def test_a_start_that_fails_after_the_key_is_read_leaves_no_freshness_values_behind(
    tool: str, key: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A run that ended in an error before it sent anything (here: its log held by another
    # run; as well a bus that would not open) kept the whole block reserved at its start, 128
    # values: about 130 such starts (a service restarted in a loop) put the sender beyond the
    # 16384 values its receiver resynchronises over, and every genuine frame was then refused.
    log = tmp_path / "held.log"
    holder = open_log_writer(log)  # the other run, still writing
    main = _main(tool)
    extra = [] if tool == "ecu" else ["--wait-ecu-s", "0"]
    try:
        for _ in range(3):
            assert main([*VIRTUAL, *extra, "--log", str(log), "--secoc-key", str(key)]) == 1
    finally:
        holder.stop()
    assert "another process is writing this log" in capsys.readouterr().err
    message = "BRAKE_PRESSURE_CMD" if tool == "ecu" else "BRAKE_DEMAND"
    entries = json.loads(state_path(key).read_text())["entries"]
    assert entries == {f"{message}/tx": 0}  # the next run's first frame carries 1


@pytest.mark.parametrize("tool", ["ecu", "plant"])
def test_a_node_that_cannot_be_built_gives_its_reservation_and_sender_lock_back(
    tool: str, key: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The reservation was taken before the node was built, and given back only by the host
    # the node was then handed to: anything that raised in between kept the block (and the
    # sender's lock, so a second start in the same process was refused as a second sender).
    def refuse(*args: object, **kwargs: object) -> None:
        raise RuntimeError("node construction failed")

    monkeypatch.setattr(ecu_cli, "EcuNode", refuse)
    monkeypatch.setattr(plant_cli, "StopSeries", refuse)
    main = _main(tool)
    for _ in range(3):
        assert main([*VIRTUAL, "--secoc-key", str(key)]) == 1
    assert capsys.readouterr().err.count("node construction failed") == 3
    message = "BRAKE_PRESSURE_CMD" if tool == "ecu" else "BRAKE_DEMAND"
    entries = json.loads(state_path(key).read_text())["entries"]
    assert entries == {f"{message}/tx": 0}  # the next run's first frame carries 1


def test_a_bus_campaign_whose_bus_does_not_open_leaves_no_freshness_values_behind(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # brake-jitter --target bus reserved its block before opening the bus, outside the try
    # that gives it back: three starts on a serial port that is not there left 384 values
    # (and in one process the first start's sender lock, never let go, refused the others).
    key = tmp_path / "brake.key"
    create_key_file(key)
    missing = ["-i", "serial", "-c", str(tmp_path / "no-such-port")]
    for i in range(3):
        args = [
            "--target",
            "bus",
            *missing,
            "--secoc-key",
            str(key),
            "--out",
            str(tmp_path / f"{i}"),
        ]
        assert jitter.main(args) == 1
    # Each start failed on its bus (the one before had let go of its sender's lock too).
    assert capsys.readouterr().err.count("cannot open serial bus channel") == 3
    entries = json.loads(state_path(key).read_text())["entries"]
    assert entries == {"BRAKE_DEMAND/tx": 0}  # the next campaign's first frame carries 1


@pytest.mark.parametrize("tool", ["ecu", "plant"])
def test_a_key_others_can_read_is_one_error_line(
    tool: str, key: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key.chmod(0o644)
    main = _main(tool)
    assert main([*VIRTUAL, "--secoc-key", str(key)]) == 1
    lines = _stderr_lines(capsys)
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"brake-{tool}: error: key file ")
    assert "permissions 0644 are too open" in lines[0]
    assert not state_path(key).exists()


def test_jitter_takes_secoc_in_simulated_time_and_a_key_on_a_bus(
    key: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--secoc-key", str(key), "--periods", "10", "--jitters", "0"]
    assert "--secoc-key is for --target bus" in usage_error_lines(capsys, jitter.main, argv)[-1]
    argv = ["--target", "bus", "--secoc", *VIRTUAL]
    assert "--secoc is for simulated time" in usage_error_lines(capsys, jitter.main, argv)[-1]
    args = jitter.build_parser().parse_args(["--secoc", "--periods", "10", "--jitters", "0"])
    cases = jitter.build_cases(args)
    assert cases and all(c.stop.secoc and c.key.endswith("_secoc") for c in cases)


def test_study_flags_are_for_their_mode(key: Path) -> None:
    assert study.flag_conflict(study.build_parser().parse_args(["--secoc", "--realtime"]))
    assert study.flag_conflict(study.build_parser().parse_args(["--secoc-key", "k"]))
    assert study.flag_conflict(study.build_parser().parse_args(["--secoc"])) is None
