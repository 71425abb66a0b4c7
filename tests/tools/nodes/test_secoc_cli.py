"""``--secoc-key`` on the tools: one warning without it, one error line for a bad key file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tools.jitter import cli as jitter
from tools.nodes import ecu_cli, plant_cli
from tools.study import cli as study
from vbus.secoc_store import RESERVATION_BLOCK, create_key_file, state_path

VIRTUAL = ["-i", "virtual", "-c", "secoc-cli-test"]


def _stderr_lines(capsys: pytest.CaptureFixture[str]) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def test_ecu_without_a_key_says_once_that_commands_are_unauthenticated(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert ecu_cli.main([*VIRTUAL, "--duration-s", "0.2"]) == 0
    lines = _stderr_lines(capsys)
    assert sum("unauthenticated" in line for line in lines) == 1, lines


def test_ecu_with_a_key_reserves_its_freshness_and_does_not_warn(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key = tmp_path / "brake.key"
    create_key_file(key)
    assert ecu_cli.main([*VIRTUAL, "--duration-s", "0.2", "--secoc-key", str(key)]) == 0
    assert not any("unauthenticated" in line for line in _stderr_lines(capsys))
    entries = json.loads(state_path(key).read_text())["entries"]
    # Its first reservation, written before anything was sent (a receiver's entry appears
    # once it has accepted a frame).
    assert entries == {"BRAKE_PRESSURE_CMD/tx": RESERVATION_BLOCK}


def test_plant_with_a_key_reserves_its_own_entries(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key = tmp_path / "brake.key"
    create_key_file(key)
    args = [*VIRTUAL, "--wait-ecu-s", "0", "--max-stop-s", "0.2", "--secoc-key", str(key)]
    assert plant_cli.main(args) in (0, 3)  # no ECU: the stop may not finish in 0.2 s
    assert not any("unauthenticated" in line for line in _stderr_lines(capsys))
    entries = json.loads(state_path(key).read_text())["entries"]
    # It sent BRAKE_DEMAND (secured) for 0.2 s: 10 frames under its first reservation.
    assert entries == {"BRAKE_DEMAND/tx": RESERVATION_BLOCK}


@pytest.mark.parametrize("tool", ["ecu", "plant"])
def test_a_key_others_can_read_is_one_error_line(
    tool: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key = tmp_path / "brake.key"
    create_key_file(key)
    key.chmod(0o644)
    main = ecu_cli.main if tool == "ecu" else plant_cli.main
    assert main([*VIRTUAL, "--secoc-key", str(key)]) == 1
    lines = _stderr_lines(capsys)
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"brake-{tool}: error: key file ")
    assert "permissions 0644 are too open" in lines[0]
    assert not state_path(key).exists()


def test_jitter_takes_secoc_in_simulated_time_and_a_key_on_a_bus(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key = tmp_path / "brake.key"
    create_key_file(key)
    assert jitter.main(["--secoc-key", str(key), "--periods", "10", "--jitters", "0"]) == 1
    assert "--secoc-key is for --target bus" in capsys.readouterr().err
    assert jitter.main(["--target", "bus", "--secoc", *VIRTUAL]) == 1
    assert "--secoc is for simulated time" in capsys.readouterr().err
    args = jitter.build_parser().parse_args(["--secoc", "--periods", "10", "--jitters", "0"])
    cases = jitter.build_cases(args)
    assert cases and all(c.stop.secoc and c.key.endswith("_secoc") for c in cases)


def test_study_flags_are_for_their_mode() -> None:
    assert study.flag_conflict(study.build_parser().parse_args(["--secoc", "--realtime"]))
    assert study.flag_conflict(study.build_parser().parse_args(["--secoc-key", "k"]))
    assert study.flag_conflict(study.build_parser().parse_args(["--secoc"])) is None
