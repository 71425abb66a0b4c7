"""An output of brake-plant / brake-ecu that names an input or another output is one error line
before anything runs, and that file is left as it was.

Before, ``brake-plant --secoc-key k.key --results k.key`` replaced the SecOC key with the
results (mode 0644: the 16-byte secret shared with the ECU gone, the pair to be rekeyed), and
``--results p.log --log p.log`` replaced the frame log with the results when the first stop
ended (the log writer went on into the unlinked file).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest

from tools.nodes import ecu_cli, plant_cli
from vbus.secoc_store import create_key_file, state_path

VIRTUAL = ["-i", "virtual", "-c", "collisions"]
PLANT = [*VIRTUAL, "--wait-ecu-s", "0", "--max-stop-s", "0.05", "--timeout-s", "0.1"]
ECU = [*VIRTUAL, "--duration-s", "0.05"]

Argv = Callable[[Path], tuple[list[str], Path, str]]


def _key(tmp: Path, name: str = "pair.key") -> Path:
    path = tmp / name
    create_key_file(path)
    return path


def _results_is_the_key(tmp: Path) -> tuple[list[str], Path, str]:
    key = _key(tmp)
    message = f"--results {key}: the same file as --secoc-key {key}, which it would overwrite"
    return ["--secoc-key", str(key), "--results", str(key)], key, message


def _results_is_a_link_to_the_key(tmp: Path) -> tuple[list[str], Path, str]:
    key = _key(tmp)
    link = tmp / "results.json"
    link.symlink_to(key)
    message = f"--results {link}: the same file as --secoc-key {key}, which it would overwrite"
    return ["--secoc-key", str(key), "--results", str(link)], key, message


def _results_is_a_hard_link_to_the_dbc(tmp: Path) -> tuple[list[str], Path, str]:
    dbc = tmp / "my.dbc"
    dbc.write_bytes((Path(__file__).resolve().parents[3] / "dbc" / "brake.dbc").read_bytes())
    link = tmp / "results.json"
    os.link(dbc, link)
    message = f"--results {link}: the same file as --dbc {dbc}, which it would overwrite"
    return ["--dbc", str(dbc), "--results", str(link)], dbc, message


def _results_is_the_freshness_state(tmp: Path) -> tuple[list[str], Path, str]:
    key = _key(tmp)
    state = state_path(key)
    state.write_text("{}\n", encoding="utf-8")
    message = (
        f"--results {state}: the freshness state of --secoc-key {key} (or one of its locks), "
        "which it would overwrite"
    )
    return ["--secoc-key", str(key), "--results", str(state)], state, message


def _results_is_the_log(tmp: Path) -> tuple[list[str], Path, str]:
    log = tmp / "plant.log"
    log.write_text("(0.0) vcan0 123#00\n", encoding="utf-8")  # a previous run's log
    message = f"--results {log}: the same file as --log {log}, which it would overwrite"
    return ["--log", str(log), "--results", str(log)], log, message


def _ecu_log_is_the_key(tmp: Path) -> tuple[list[str], Path, str]:
    key = _key(tmp, "pair.log")
    message = f"--log {key}: the same file as --secoc-key {key}, which it would overwrite"
    return ["--secoc-key", str(key), "--log", str(key)], key, message


CASES: list[tuple[str, Callable[[list[str]], int], list[str], Argv]] = [
    ("brake-plant", plant_cli.main, PLANT, _results_is_the_key),
    ("brake-plant", plant_cli.main, PLANT, _results_is_a_link_to_the_key),
    ("brake-plant", plant_cli.main, PLANT, _results_is_a_hard_link_to_the_dbc),
    ("brake-plant", plant_cli.main, PLANT, _results_is_the_freshness_state),
    ("brake-plant", plant_cli.main, PLANT, _results_is_the_log),
    ("brake-ecu", ecu_cli.main, ECU, _ecu_log_is_the_key),
]


@pytest.mark.parametrize(
    ("prog", "main", "base", "make"), CASES, ids=[case[3].__name__[1:] for case in CASES]
)
def test_an_output_on_an_input_or_another_output_is_refused_and_the_file_kept(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    prog: str,
    main: Callable[[list[str]], int],
    base: list[str],
    make: Argv,
) -> None:
    argv, kept, message = make(tmp_path)
    before = kept.read_bytes(), kept.stat().st_mode
    assert main([*base, *argv]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing ran
    assert captured.err.strip().splitlines()[-1] == f"{prog}: error: {message}"
    assert (kept.read_bytes(), kept.stat().st_mode) == before


def test_distinct_outputs_and_inputs_still_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key = _key(tmp_path)
    argv = [*PLANT, "--secoc-key", str(key), "--log", str(tmp_path / "p.log")]
    assert plant_cli.main([*argv, "--results", str(tmp_path / "p.json")]) in (0, 3)
    capsys.readouterr()
    assert (tmp_path / "p.json").is_file() and (tmp_path / "p.log").is_file()
