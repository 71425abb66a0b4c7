"""Bad input to brake-plant / brake-ecu: one clear line before anything runs, never a traceback.

Also what the README promises about buses: python-can's configuration files, and `virtual`,
which does not cross processes.
"""

from __future__ import annotations

import argparse
import os
import re
import stat
from collections.abc import Callable
from pathlib import Path

import can.util
import pytest

from tests.helpers.cli import usage_error_lines
from tools.nodes import ecu_cli, plant_cli
from vbus import cli_common

ROOT = Path(__file__).resolve().parents[3]
README = (ROOT / "README.md").read_text(encoding="utf-8")
VIRTUAL = ["-i", "virtual", "-c", "cli-edges"]


def _err_lines(capsys: pytest.CaptureFixture[str]) -> tuple[str, list[str]]:
    captured = capsys.readouterr()
    return captured.out, captured.err.strip().splitlines()


def test_results_in_a_missing_directory_fails_before_the_first_stop(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "missing" / "x.json"
    rc = plant_cli.main([*VIRTUAL, "--wait-ecu-s", "0", "--results", str(target)])
    out, err = _err_lines(capsys)
    assert rc == 1 and out == ""  # no stop line: nothing ran
    assert err == [f"brake-plant: error: --results {target}: directory does not exist"]


@pytest.mark.parametrize(
    "main,prog", [(plant_cli.main, "brake-plant"), (ecu_cli.main, "brake-ecu")]
)
def test_log_in_a_missing_directory_names_the_option(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    main: Callable[[list[str]], int],
    prog: str,
) -> None:
    target = tmp_path / "missing" / "run.log"
    argv = [*VIRTUAL, "--log", str(target)]
    argv += ["--wait-ecu-s", "0"] if prog == "brake-plant" else ["--duration-s", "5"]
    assert main(argv) == 1
    out, err = _err_lines(capsys)
    assert out == "" and err == [f"{prog}: error: --log {target}: directory does not exist"]


@pytest.mark.parametrize("suffix", [".txt", ".csv", ""])
def test_a_log_suffix_other_than_log_asc_blf_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str
) -> None:
    target = tmp_path / f"ecu{suffix}"
    argv = [*VIRTUAL, "--duration-s", "5", "--log", str(target)]
    err = usage_error_lines(capsys, ecu_cli.main, argv)  # the command line alone decides it
    assert err[-1].startswith(f"brake-ecu: error: argument --log: {target}: ")
    assert all(s in err[-1] for s in (".log", ".asc", ".blf"))
    assert not target.exists()


def test_virtual_warns_that_no_other_process_sees_the_frames(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert ecu_cli.main([*VIRTUAL, "--duration-s", "0.02"]) == 0
    _, err = _err_lines(capsys)
    warnings = [line for line in err if "warning" in line]
    assert warnings == [
        "brake-ecu: warning: interface 'virtual' does not cross processes: nothing outside this "
        "process will see the frames (use udp_multicast or socketcan)",
        # Without --secoc-key, once the bus is open.
        "brake-ecu: warning: no --secoc-key: SecOC is off, commands are unauthenticated "
        "(anyone on the bus with the DBC can forge them)",
    ]


def test_the_configured_interface_counts_too(monkeypatch: pytest.MonkeyPatch) -> None:
    args = argparse.Namespace(interface=None, bus_config=None)
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    assert cli_common.configured_interface(args) == "virtual"
    monkeypatch.setenv("CAN_INTERFACE", "udp_multicast")
    assert cli_common.configured_interface(args) == "udp_multicast"
    flags = argparse.Namespace(interface="socketcan", channel="vcan0")
    assert cli_common.configured_interface(flags) == "socketcan"


def test_no_virtual_warning_before_a_settings_error(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The bus will not open (bad CAN_BITRATE): its one error line is all the user sees.
    monkeypatch.setenv("CAN_BITRATE", "abc")
    args = argparse.Namespace(interface="virtual", bus_config=None)
    assert cli_common.configured_interface(args) is None
    cli_common.warn_in_process_bus(args, "brake-ecu")
    assert capsys.readouterr().err == ""


def _section(title: str) -> str:
    start = README.index(title)
    end = README.index("\n#", start + len(title))
    return README[start:end]


def test_readme_names_the_files_python_can_reads_here() -> None:
    text = " ".join(_section("### A real adapter").split())
    for path in can.util.CONFIG_FILES:  # this platform's list (Linux here)
        assert f"`{path}`" in text, path
    # can.ini is Windows only: the README must say so where it names it.
    for match in re.finditer(r"can\.ini", text):
        assert "Windows" in text[max(0, match.start() - 80) : match.start()], text


def test_readme_does_not_offer_virtual_as_a_two_process_bus() -> None:
    first = README.split("\n\n")[1]
    two_process = first[first.index("two processes") :]
    bus_list = two_process[: two_process.index(".")]
    assert "virtual" not in bus_list
    assert "`virtual`" in first and "one process" in first


def test_results_at_a_fifo_fail_before_the_first_stop_and_leave_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A results file replaces what is at its path: a FIFO (or a device: --results /dev/null
    # as root) would be removed, not written into. Refused before anything runs.
    target = tmp_path / "x.json"
    os.mkfifo(target)
    rc = plant_cli.main([*VIRTUAL, "--wait-ecu-s", "0", "--results", str(target)])
    out, err = _err_lines(capsys)
    assert rc == 1 and out == ""  # no stop line: nothing ran
    assert err == [
        f"brake-plant: error: --results {target}: not a regular file (a FIFO), which writing "
        "the results would replace, not write into; give the path of a regular file"
    ]
    assert stat.S_ISFIFO(os.lstat(target).st_mode)
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]  # no lock file made beside it


@pytest.mark.parametrize(
    "main,argv,message",
    [
        (
            ecu_cli.main,
            ["--phase-ms", "2"],
            "brake-ecu: error: --phase-ms sets the time trigger's phase: add --trigger time",
        ),
        (
            ecu_cli.main,
            ["--trigger", "time", "--step-dt", "counter"],
            "brake-ecu: error: --step-dt sets the event trigger's step dt, not the time trigger's",
        ),
        (
            plant_cli.main,
            ["--road", "icy", "--change-m", "30", "--wait-ecu-s", "0"],
            "brake-plant: error: --change-m is where dry-ice or ice-dry changes surface; "
            "--road icy has one",
        ),
    ],
)
def test_a_flag_the_run_would_not_use_is_a_usage_error_before_it_runs(
    capsys: pytest.CaptureFixture[str],
    main: Callable[[list[str]], int],
    argv: list[str],
    message: str,
) -> None:
    # Each was taken and did nothing: the event trigger has no phase, the time trigger's dt is
    # its period, a road of one surface never changes.
    limit = ["--duration-s", "0.05"] if main is ecu_cli.main else ["--timeout-s", "0.05"]
    err = usage_error_lines(capsys, main, [*VIRTUAL, *limit, *argv])  # nothing ran: no stop line
    assert err[0].startswith("usage: ") and err[-1] == message
