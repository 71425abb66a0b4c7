"""brake-jitter's command line: case names, per-case logs, argument and output-path errors,
the table, the bus target's honesty about the ECU, --help's defaults."""

from __future__ import annotations

import itertools
import json
import os
import re
import stat
from dataclasses import replace
from pathlib import Path

import can
import pytest

from tests.helpers.cli import assert_input_in_out_refused, usage_error_lines
from tools.campaign.cases import (
    Case,
    Envelope,
    Perturbation,
    case_log_path,
    grid,
    run_sim,
    sample,
)
from tools.common.stop import Stop
from tools.jitter import cli as jitter
from tools.jitter.report import NOT_JUDGED, WITH_ALLOWANCE

SMALL = ["--roads", "dry", "--speeds", "50", "--periods", "10", "--jitters", "0", "--faults", ""]


def test_every_distinct_setting_gets_its_own_name() -> None:
    s = Stop(road="dry", speed_kmh=50.0)
    knobs = {
        "latency_ms": (0.0, 2.0),
        "loss": (0.0, 0.01),
        "burst_enter": (0.0, 0.02),
        "duplicate": (0.0, 0.05),
        "bus_load": (0.0, 0.3),
    }
    bases = [
        Perturbation(**dict(zip(knobs, values, strict=True)))
        for values in itertools.product(*knobs.values())
    ]
    cases = [c for base in bases for c in grid([s], [10.0], [0.0, 1.0], base, ["crc"])]
    assert len({c.key for c in cases}) == len(cases) == 2**5 * 3
    plain = grid([s], [10.0], [0.0], Perturbation())[0]
    assert plain.key == "fblpid_dry_50kmh_T10_J0"  # defaults leave the name short
    late = grid([s], [10.0], [0.0], replace(Perturbation(), latency_ms=2.0))[0]
    assert late.key == "fblpid_dry_50kmh_T10_J0_L2"
    assert len({c.key for c in sample([s], 50, 3)}) == 50


def test_a_case_log_keeps_the_users_suffix(tmp_path: Path) -> None:
    (case,) = grid([Stop(road="dry", speed_kmh=50.0)], [10.0], [0.0])
    for suffix in (".log", ".asc", ".blf"):
        path = case_log_path(str(tmp_path / f"jb{suffix}"), 0, case)
        assert path == str(tmp_path / f"jb-0000-{case.key}{suffix}")


@pytest.mark.parametrize("suffix", [".asc", ".log"])
def test_sim_target_writes_one_log_per_case(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str
) -> None:
    rc = jitter.main([*SMALL, "--latency", "1", "--log", str(tmp_path / f"jb{suffix}")])
    assert rc in (0, 1)
    assert "\r" not in capsys.readouterr().err  # not a terminal: no redrawn bar
    (path,) = tmp_path.iterdir()
    assert path.name == f"jb-0000-fblpid_dry_50kmh_T10_J0_L1{suffix}"
    with can.LogReader(str(path)) as reader:
        ids = {m.arbitration_id for m in reader}
    assert len(ids) >= 3  # both directions: sensors, commands, status


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--sample", "0"], "argument --sample: must be from 1 to 10000, got '0'"),
        (["--workers", "0"], "argument --workers: must be at least 1, got '0'"),
        (["--loss", "1.5"], "argument --loss: must be a probability in [0, 1], got '1.5'"),
        (["--latency", "-1"], "argument --latency: must be >= 0, got '-1'"),
        # No number of nanoseconds: refused by the parser, before the bus is open.
        (["--max-s", "1e308"], "argument --max-s: must be in (0, 1000000000], got '1e308'"),
        # Refused by the parser, before any case is built.
        (
            ["--controller", "nosuch"],
            "argument --controller: invalid choice: 'nosuch' "
            "(choose from 'fbl', 'fblpid', 'none', 'pi', 'rule')",
        ),
    ],
)
def test_out_of_range_numbers_are_argument_errors(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    err = usage_error_lines(capsys, jitter.main, argv)
    assert err[-1] == f"brake-jitter: error: {message}"


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--periods", "10,0"], "argument --periods: period_ms must be in [0.5, 100], got 0.0"),
        (["--jitters", "0,-1"], "argument --jitters: must be >= 0, got '-1'"),
        (["--speeds", "500"], "argument --speeds: speed_kmh must be in (4, 250], got 500.0"),
        (
            ["--roads", "dry,mars"],
            "argument --roads: unknown road 'mars'; known: dry, icy, dry-ice, ice-dry",
        ),
        # An empty list is no grid, never the default grid in silence.
        (["--roads", ""], "argument --roads: expected at least one value, got ''"),
        (["--speeds", " "], "argument --speeds: expected at least one value, got ' '"),
        (["--periods", ","], "argument --periods: expected at least one value, got ','"),
    ],
)
def test_a_bad_grid_list_is_an_argument_error(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    # Each value is checked by the class that owns its range (Perturbation, Stop), before any
    # case is built: argparse's usage and one line, exit 2, as for a single number.
    err = usage_error_lines(capsys, jitter.main, argv)
    assert err[-1] == f"brake-jitter: error: {message}"


def test_bad_outputs_fail_before_the_first_case(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert jitter.main([*SMALL, "--out", str(blocker / "out")]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""  # no case ran: no table
    assert captured.err.strip().splitlines()[-1] == (
        f"brake-jitter: error: --out {blocker / 'out'}: {blocker} is not a directory"
    )
    lines = usage_error_lines(capsys, jitter.main, [*SMALL, "--log", str(tmp_path / "jb.txt")])
    assert "unsupported suffix '.txt'" in lines[-1]


@pytest.mark.parametrize("name", ["results.json", "passmap.png"])
def test_a_directory_in_the_way_of_an_output_file_fails_before_the_first_case(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    # Refused before the first case runs, not after the last one.
    out = tmp_path / "out"
    (out / name).mkdir(parents=True)
    assert jitter.main([*SMALL, "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""  # no case ran: no table
    assert captured.err.strip().splitlines()[-1] == (
        f"brake-jitter: error: --out {out / name}: is a directory"
    )


def test_a_fifo_at_results_json_fails_before_the_first_case(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # results.json replaces what is at its path: a FIFO there would be removed, not written.
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "results.json")
    assert jitter.main([*SMALL, "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""  # no case ran: no table
    assert (
        captured.err.strip()
        .splitlines()[-1]
        .startswith(
            f"brake-jitter: error: --out {out / 'results.json'}: not a regular file (a FIFO)"
        )
    )
    assert stat.S_ISFIFO(os.lstat(out / "results.json").st_mode)


def test_an_output_that_is_the_criteria_file_fails_before_the_first_case(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Refused before the first case: results.json must never replace the user's criteria file.
    assert_input_in_out_refused(
        capsys,
        jitter.main,
        SMALL,
        prog="brake-jitter",
        flag="--criteria",
        out=tmp_path / "out",
        content='{"max_lock_s": 0.1}\n',
    )


def test_the_criteria_limit_on_a_mu_jump_lies_between_the_two_surfaces() -> None:
    # The ice starts halfway through the dry closed-form stop, so the split limit is that half
    # plus the icy stop from the speed left there: above the all-dry, below the all-icy stop.
    from plant.limits import min_stopping_distance_m
    from plant.params import VehicleParams
    from plant.vehicle import STOP_SPEED_M_S
    from tools.campaign.criteria import limit_distance_m
    from tools.common.presets import ROADS

    vehicle, v1 = VehicleParams(), 50.0 / 3.6
    jump = grid([Stop(road="dry-ice", speed_kmh=50.0)], [10.0], [0.0])[0]
    dry_mu, icy_mu = ROADS["dry-ice"]
    assert icy_mu is not None
    all_dry = min_stopping_distance_m(dry_mu, vehicle, v1, STOP_SPEED_M_S)
    all_icy = min_stopping_distance_m(icy_mu, vehicle, v1, STOP_SPEED_M_S)
    assert all_dry < limit_distance_m(jump) < all_icy
    plain = grid([Stop(road="dry", speed_kmh=50.0)], [10.0], [0.0])[0]
    assert limit_distance_m(plain) == all_dry


def test_a_sampled_name_spells_out_every_drawn_setting() -> None:
    # The README's rule holds for samples too: each setting off its default is in the name.
    cases = sample([Stop(road="dry", speed_kmh=50.0)], 40, 7, Envelope(fault_share=0.5))
    token = {
        "latency_ms": "_L{:g}",
        "loss": "_loss{:g}",
        "burst_enter": "_B{:g}x",
        "duplicate": "_dup{:g}",
        "bus_load": "_load{:g}",
        "fault": "_{}",
    }
    default = Perturbation()
    for i, case in enumerate(cases):
        p = case.perturbation
        assert case.key.startswith(f"fblpid_dry_50kmh_T{p.period_ms:g}_J{p.jitter_ms:g}_")
        assert case.key.endswith(f"_r{i}")
        assert re.fullmatch(r"[A-Za-z0-9_.+@-]+", case.key), case.key  # a file name part
        for name, form in token.items():
            value = getattr(p, name)
            assert (form.format(value) in case.key) == (value != getattr(default, name)), (
                name,
                case.key,
            )
    assert {c.perturbation.fault for c in cases} > {"none"}  # faults were drawn and named


def _cases(*argv: str) -> list[Case]:
    return jitter.build_cases(jitter.build_parser().parse_args([*SMALL, *argv]))


def test_bus_cases_claim_no_controller_of_ours() -> None:
    (sim,) = _cases()
    assert sim.key == "fblpid_dry_50kmh_T10_J0"
    (bus,) = _cases("--target", "bus", "--latency", "1")
    assert bus.key == "bus_dry_50kmh_T10_J0_L1"
    assert (bus.stop.controller, bus.stop.friction) == (None, None)
    assert (bus.as_dict()["scenario"]["controller"], bus.as_dict()["scenario"]["friction"]) == (
        None,
        None,
    )
    with pytest.raises(ValueError, match="no controller of ours to simulate"):
        run_sim(bus)
    for flag in (["--controller", "fbl"], ["--friction", "estimated"]):
        with pytest.raises(ValueError, match="configure our ECU"):
            _cases("--target", "bus", *flag)


def test_the_bus_targets_outputs_agree_on_the_case_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # No ECU on this in-process bus: the case fails, which is not the point; its name is.
    rc = jitter.main(
        [*SMALL, "--target", "bus", "-i", "virtual", "-c", "jitter-test", "--max-s", "0.2",
         "--pause-s", "0", "--wait-ecu-s", "0", "--out", str(tmp_path), "--no-figure"]
    )  # fmt: skip
    assert rc == 1
    table = capsys.readouterr().out.splitlines()
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["target"] == "bus"
    (row,) = doc["cases"]
    assert row["key"] == "bus_dry_50kmh_T10_J0"
    assert (row["scenario"]["controller"], row["scenario"]["friction"]) == (None, None)
    assert table[2].split()[0] == row["key"]


def test_the_table_marks_the_distance_a_fault_case_is_judged_with_its_allowance(
    capsys: pytest.CaptureFixture[str],
) -> None:
    jitter.main([*SMALL[:-1], "crc"])
    lines = capsys.readouterr().out.splitlines()
    column = lines[0].index("dist/lim") + len("dist/lim")  # the cell's last character
    (plain,) = [x for x in lines if x.startswith("fblpid_dry_50kmh_T10_J0 ")]
    (fault,) = [x for x in lines if x.startswith("fblpid_dry_50kmh_T10_J0_crc ")]
    assert plain[column - 1] == " "
    assert fault[column - 1] == WITH_ALLOWANCE
    assert lines[-2].startswith(f"{WITH_ALLOWANCE} dist/lim of a fault case")
    assert NOT_JUDGED not in "".join(lines)  # the ECU recovered: its distance was judged
    jitter.main(SMALL)
    out = capsys.readouterr().out
    assert "fault case" not in out and "not judged" not in out  # no marked cell, no legend


@pytest.mark.parametrize("dest", ["roads", "speeds", "periods", "jitters", "faults"])
def test_help_shows_each_list_default_as_it_would_be_typed(dest: str) -> None:
    parser = jitter.build_parser()
    (action,) = [a for a in parser._actions if a.dest == dest]
    assert action.help is not None
    shown = action.help.rsplit("default: ", 1)[1]
    if dest in ("roads", "speeds"):
        # Unset (None) on the parser: build_cases takes the grid's default, or with --attacks
        # the attack campaign's, each shown as it would be typed.
        shown, attacks = shown.removesuffix(")").split(" (--attacks: ")
        grid_default, attack_default = (
            (jitter.DEFAULT_ROADS, jitter.ATTACK_ROADS)
            if dest == "roads"
            else (jitter.DEFAULT_SPEEDS_KMH, jitter.ATTACK_SPEEDS_KMH)
        )
        assert callable(action.type)
        assert action.type(attacks) == list(attack_default)
        assert action.type(shown) == list(grid_default)
        assert parser.get_default(dest) is None
        return
    typed = "" if shown == "''" else shown
    assert callable(action.type)
    assert action.type(typed) == parser.get_default(dest)
