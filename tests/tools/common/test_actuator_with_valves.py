"""``--actuator`` sets the first-order lag of ``--hydraulics lag``; the valve hydraulics have
none. A user who gives both chose an actuator that would not be used: an argparse error before
anything runs (exit 2), in every tool that takes both, never a run that drops it unsaid. The
default stays shown in ``--help`` and is no choice made: ``--hydraulics valves`` alone runs."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from tools.common.cli_args import actuator_unused
from tools.jitter import cli as jitter_cli
from tools.nodes import plant_cli
from tools.study import realtime as study_realtime
from tools.study.realtime_cases import on_car, parse_cases
from tools.study.realtime_timing import RealtimeError

Main = Callable[[Sequence[str] | None], int]
#: Each tool: its main, its parser, its default actuator and how its --help shows it.
TOOLS: dict[str, tuple[Main, Callable[[], argparse.ArgumentParser], str, str]] = {
    "brake-plant": (plant_cli.main, plant_cli.build_parser, "table2", "(table2)"),
    "brake-jitter": (jitter_cli.main, jitter_cli.build_parser, "fast", "0.03 s, default"),
}
UNUSED = (
    "error: argument --actuator: sets the first-order lag of --hydraulics lag; "
    "--hydraulics valves has none (leave --actuator out)"
)


@pytest.mark.parametrize("prog", sorted(TOOLS))
@pytest.mark.parametrize("actuator", ["fast", "table2"])  # the default written out too
def test_an_explicit_actuator_with_the_valves_is_a_usage_error(
    capsys: pytest.CaptureFixture[str], prog: str, actuator: str
) -> None:
    main = TOOLS[prog][0]
    with pytest.raises(SystemExit) as caught:
        main(["--hydraulics", "valves", "--actuator", actuator])
    assert caught.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines()[-1] == f"{prog}: {UNUSED}", err


@pytest.mark.parametrize("prog", sorted(TOOLS))
def test_the_default_actuator_is_shown_and_no_choice(prog: str) -> None:
    _, build_parser, default, shown = TOOLS[prog]
    parser = build_parser()
    assert parser.get_default("actuator") == default
    assert shown in " ".join(parser.format_help().split())
    args = parser.parse_args(["--hydraulics", "valves"])
    assert args.actuator == default and not args.actuator_given
    args = parser.parse_args(["--actuator", default])
    assert args.actuator == default and args.actuator_given


def test_brake_study_refuses_a_case_naming_an_actuator_with_the_valves() -> None:
    with pytest.raises(RealtimeError) as caught:
        parse_cases("fbl:dry,fblpid:icy:table2", valves=True)
    assert str(caught.value) == (
        "--cases: 'fblpid:icy:table2' names an actuator, the first-order lag of --hydraulics "
        "lag; --hydraulics valves has none (write fblpid:icy or, with a speed, fblpid:icy::kmh)"
    )
    # An empty actuator field is the default one: a speed can be given without one.
    (case,) = parse_cases("fbl:dry::60", valves=True)
    assert (case.actuator, case.speed_kmh) == ("fast", 60.0)
    assert parse_cases("fbl:dry::60") == parse_cases("fbl:dry:fast:60")


def test_brake_study_runs_the_valve_plant_without_actuator(tmp_path: Path) -> None:
    # brake-study --realtime --hydraulics valves starts brake-plant: an --actuator there would
    # be refused by it.
    (lag,) = parse_cases("fbl:dry:table2")
    (valves,) = on_car(parse_cases("fbl:dry", valves=True), None, None, "valves")
    for case, expected in ((lag, ["--actuator", "table2"]), (valves, [])):
        _, plant_cmd = study_realtime.case_commands(
            case, [], 2, study_realtime.case_paths(case, tmp_path), python="py"
        )
        at = [i for i, arg in enumerate(plant_cmd) if arg == "--actuator"]
        assert [x for i in at for x in plant_cmd[i : i + 2]] == expected
        args = plant_cli.build_parser().parse_args(plant_cmd[3:])
        assert actuator_unused(args) is None


@pytest.mark.parametrize(("hydraulics", "recorded"), [("valves", None), ("lag", "table2")])
def test_brake_plant_results_name_no_actuator_behind_the_valves(
    tmp_path: Path, hydraulics: str, recorded: str | None
) -> None:
    # The settings say what the run used: behind the valves the default lag is no actuator.
    results = tmp_path / "plant.json"
    argv = ["-i", "virtual", "-c", f"valves-results-{hydraulics}", "--hydraulics", hydraulics]
    argv += ["--stops", "1", "--wait-ecu-s", "0", "--max-stop-s", "0.05"]
    assert plant_cli.main([*argv, "--results", str(results)]) == plant_cli.EXIT_INCOMPLETE
    settings = json.loads(results.read_text())["settings"]
    assert (settings["hydraulics"], settings["actuator"]) == (hydraulics, recorded)
