"""The plant's hydraulics authority reaches the plant from every configuration: brake-plant's
flag, the study's config key, brake-jitter's flag; an unknown value is a clear error."""

from __future__ import annotations

import pytest

from dbc.codec import Codec
from tools.campaign.cases import make_plant
from tools.jitter import cli as jitter
from tools.nodes import plant_cli
from tools.study import matrix

SMALL = ["--roads", "dry", "--speeds", "50", "--periods", "10", "--jitters", "0", "--faults", ""]


@pytest.mark.parametrize("authority", ["conventional", "brake-by-wire"])
def test_brake_plant_flag(authority: str) -> None:
    args = plant_cli.build_parser().parse_args(["--hydraulics-authority", authority])
    assert plant_cli.plant_config(args).hydraulics_authority == authority


def test_brake_plant_default_is_conventional_and_unknown_values_are_usage_errors(
    capsys: pytest.CaptureFixture[str],
) -> None:
    parser = plant_cli.build_parser()
    assert plant_cli.plant_config(parser.parse_args([])).hydraulics_authority == "conventional"
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["--hydraulics-authority", "boost"])
    assert exc.value.code == 2 and "invalid choice: 'boost'" in capsys.readouterr().err


def test_study_config_key_reaches_every_run_and_is_checked() -> None:
    specs = matrix.build_matrix({**matrix.QUICK_CONFIG, "hydraulics_authority": "brake-by-wire"})
    assert specs and {s.stop.hydraulics_authority for s in specs} == {"brake-by-wire"}
    default = matrix.build_matrix(matrix.QUICK_CONFIG)
    assert {s.stop.hydraulics_authority for s in default} == {"conventional"}
    assert [s.key for s in specs] == [s.key for s in default]  # one value per study
    with pytest.raises(matrix.ConfigError, match="hydraulics_authority"):
        matrix.build_matrix({"hydraulics_authority": "boost"})


def test_jitter_flag_names_the_case_and_configures_the_plant() -> None:
    parser = jitter.build_parser()
    (plain,) = jitter.build_cases(parser.parse_args(SMALL))
    (bbw,) = jitter.build_cases(
        parser.parse_args([*SMALL, "--hydraulics-authority", "brake-by-wire"])
    )
    assert plain.stop.hydraulics_authority == "conventional" and "brake-by-wire" not in plain.key
    assert bbw.key == f"{plain.key}_brake-by-wire"
    for case in (plain, bbw):
        plant = make_plant(case, Codec(), [])
        assert plant.config.hydraulics_authority == case.stop.hydraulics_authority
