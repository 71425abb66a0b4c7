"""One rule in every tool: a problem the command line alone decides (a flag's value, flags that
do not go together) is argparse's usage error, exit code 2, its ``usage:`` line and
``PROG: error: MESSAGE``, before anything runs: no ``--out`` directory made, no ``--log`` or
``--results`` file (nor its lock file) written. A problem that needs a file or the DBC stays
one ``PROG: error: ...`` line and exit code 1."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from tests.helpers.cli import usage_error_lines
from tools.bench import cli as bench_cli
from tools.jitter import cli as jitter_cli
from tools.nodes import ecu_cli, plant_cli
from tools.study import cli as study_cli

Main = Callable[[Sequence[str] | None], int]
VIRTUAL = ["-i", "virtual", "-c", "usage-errors"]
PLANT_RUN = [*VIRTUAL, "--wait-ecu-s", "0", "--timeout-s", "0.05"]
JITTER_SMALL = ["--roads", "dry", "--speeds", "50"]
BUS = "--target bus -i virtual -c usage-errors --wait-ecu-s 0"  # brake-jitter's bus target

#: Each tool: its main, and its output flags (their paths below the test's directory).
TOOLS: dict[str, tuple[Main, Callable[[Path], list[str]]]] = {
    "brake-ecu": (
        ecu_cli.main,
        lambda d: [*VIRTUAL, "--duration-s", "0.05", "--log", str(d / "run.log")],
    ),
    "brake-plant": (
        plant_cli.main,
        lambda d: [*PLANT_RUN, "--log", str(d / "run.log"), "--results", str(d / "r.json")],
    ),
    "brake-jitter": (
        jitter_cli.main,
        lambda d: [*JITTER_SMALL, "--out", str(d / "out"), "--log", str(d / "run.log")],
    ),
    "brake-study": (study_cli.main, lambda d: ["--out", str(d / "out")]),
    "brake-bench": (bench_cli.main, lambda d: ["--out", str(d / "out")]),
}

#: One check a line: the tool | its flags (BUS: brake-jitter's bus target) | the start of the
#: message after ``PROG: error: ``.
USAGE_ERRORS = """
# brake-ecu: the task flags of the other trigger
brake-ecu | --period-ms 5 | --period-ms sets the time trigger's period: add --trigger time
brake-ecu | --phase-ms 2 | --phase-ms sets the time trigger's phase: add --trigger time
brake-ecu | --trigger time --step-dt counter | --step-dt sets the event trigger's step dt, not
brake-ecu | --trigger time --poll-window-us 100 | --poll-window-us polls around the event trigger's
# brake-ecu: the controller's options
brake-ecu | --controller pi --kappa 5 | --kappa applies to controller fbl, fblpid, not 'pi'
brake-ecu | --set kp | --set wants KEY=VALUE, got 'kp'
brake-ecu | --set nope=1 | --set nope: no such option for controller 'fblpid'
brake-ecu | --set cap_to_driver=no | --set cap_to_driver: expected true, false, 1 or 0 (any case)
brake-ecu | --set kp=-5 | --set kp: must be >= 0, got '-5' (as --kp)
brake-ecu | --set mass_kg=-1 | mass_kg must lie in [1, 100000], got -1.0
# every node tool's --log: a suffix that names no log format
brake-ecu | --log x.txt | argument --log: x.txt: unsupported suffix '.txt'; use .log (candump -L)
brake-plant | --log x | argument --log: x: no suffix; use .log (candump -L), .asc (Vector ASC) or
brake-jitter | --log x.csv | argument --log: x.csv: unsupported suffix '.csv'; use .log
# brake-plant
brake-plant | --road icy --change-m 30 | --change-m is where dry-ice or ice-dry changes surface;
brake-plant | --hydraulics valves --hydraulics-authority brake-by-wire | hydraulics 'valves' builds
brake-plant | --hydraulics valves --actuator fast | argument --actuator: sets the first-order lag
# brake-jitter: flags of the other target or the other kind of campaign
brake-jitter | BUS --controller fbl | --controller and --friction configure our ECU (sim target)
brake-jitter | BUS --secoc | --secoc is for simulated time; on a bus give --secoc-key FILE
brake-jitter | BUS --attacks | --attacks runs our own ECU in simulated time (sim target only)
brake-jitter | BUS --workers 2 | --workers: for the sim target only, not --target bus
brake-jitter | --secoc-key k.key | --secoc-key is for --target bus; in simulated time --secoc
brake-jitter | --max-s 5 | --max-s: for --target bus only, not the sim target
brake-jitter | --attacks --secoc | --attacks runs every attack both with and without SecOC
brake-jitter | --attacks --sample 3 | --attacks and --sample are two kinds of campaign: choose one
brake-jitter | --attacks --jitters 1 | --jitters: not used by --attacks, which has its own cases
brake-jitter | --sample 3 --periods 5 | --periods: set the grid; --sample draws each case's timing
brake-jitter | --fault-share 0.5 | --fault-share: only with --sample (the grid runs each fault once)
# brake-jitter: values the cases refuse
brake-jitter | --faults nope | unknown fault(s) nope; known:
brake-jitter | --periods 10,10 | 2 cases named fblpid_dry_50kmh_T10_J0: a value given twice
brake-jitter | BUS --replicas 2 | --replicas is for the sim target: on a bus, in real time
brake-jitter | --attacks crc-flood --replicas 2 | --replicas is for the grid and --sample cases
brake-jitter | --hydraulics valves --actuator fast | argument --actuator: sets the first-order lag
# brake-study: flags of the other mode
brake-study | --stops 1 | --stops: only with --realtime
brake-study | -i socketcan --wheel-sensor tone-wheel | -i/--interface, --wheel-sensor: only with
brake-study | --realtime --quick | --quick: not with --realtime
# brake-study --realtime: its --cases and its bus
brake-study | --realtime --cases fbl | --cases: 'fbl' is not controller:road[:actuator[:kmh]]
brake-study | --realtime --cases pi:dry | --cases: controller 'pi' is not fbl or fblpid
brake-study | --realtime --cases fbl:wet | --cases: road 'wet' is not dry or icy
brake-study | --realtime --cases fbl:dry:slow | --cases: actuator 'slow' is not fast or table2
brake-study | --realtime --cases fbl:dry:fast:x | --cases: speed 'x' is not a number
brake-study | --realtime --cases fbl:dry:fast:200 | --cases: speed 200 km/h is not in (4, 120]
brake-study | --realtime --cases fbl:dry,fbl:dry:fast | --cases: 'fbl:dry:fast' is the case
brake-study | --realtime --hydraulics valves --cases fbl:dry:fast | --cases: 'fbl:dry:fast' names
brake-study | --realtime -i virtual | interface 'virtual' does not cross processes; use udp
# brake-bench: a flag of no row that runs
brake-bench | --only codec --quick-study | --quick-study: sets row(s) study, not run by --only codec
brake-bench | --only sim --wall-repeats 2 | --wall-repeats: sets row(s) udp, vcan, not run by --only
"""


def _usage_errors() -> list[tuple[str, list[str], str]]:
    """The rows of :data:`USAGE_ERRORS`: (tool, argv, message)."""
    rows = []
    for line in USAGE_ERRORS.strip().splitlines():
        if not line.startswith("#"):
            prog, flags, message = (cell.strip() for cell in line.split(" | "))
            rows.append((prog, flags.replace("BUS", BUS).split(), message))
    return rows


@pytest.mark.parametrize(
    ("prog", "argv", "message"),
    _usage_errors(),
    ids=[f"{prog}:{' '.join(argv)}" for prog, argv, _ in _usage_errors()],
)
def test_a_problem_of_the_command_line_is_a_usage_error_and_nothing_is_written(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    prog: str,
    argv: list[str],
    message: str,
) -> None:
    main, outputs = TOOLS[prog]
    # Nothing ran: nothing on stdout (no stop line, no table), exit code 2.
    lines = usage_error_lines(capsys, main, [*outputs(tmp_path), *argv])
    assert lines[0].startswith(f"usage: {prog} "), lines
    assert lines[-1].startswith(f"{prog}: error: {message}"), lines
    assert list(tmp_path.iterdir()) == []  # no --out, --log, --results or lock file


#: Problems that need a file: ``PROG: error: ...`` and exit 1, as before.
FILE_ERRORS = [
    ("brake-ecu", lambda d: ["--dbc", str(d / "missing.dbc")], "cannot read DBC "),
    ("brake-plant", lambda d: ["--dbc", str(d / "missing.dbc")], "cannot read DBC "),
    ("brake-jitter", lambda d: ["--criteria", str(d / "missing.toml")], ""),
]  # fmt: skip


@pytest.mark.parametrize(("prog", "argv", "message"), FILE_ERRORS, ids=[p for p, *_ in FILE_ERRORS])
def test_a_problem_that_needs_a_file_stays_one_error_line_and_exit_1(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    prog: str,
    argv: Callable[[Path], list[str]],
    message: str,
) -> None:
    main, outputs = TOOLS[prog]
    assert main([*outputs(tmp_path), *argv(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "usage:" not in err
    assert f"{prog}: error: {message}" in err, err
