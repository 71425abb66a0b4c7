"""A value given twice (a grid list, a key of a criteria file) is refused before any case runs:
one ``error:`` line and exit code 1, as any other bad input. Two cases with one name are one
setting judged twice: counted twice in the table and two rows of one key in ``results.json``;
and a criteria file's key given twice would leave one of its values silently unused.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers.cli import usage_error_lines
from tools.campaign.criteria import CriteriaError, load_criteria
from tools.jitter import cli as jitter

BASE = {"--roads": "dry", "--speeds": "50", "--periods": "10", "--jitters": "0", "--faults": ""}


def _argv(**given: str) -> list[str]:
    flags = {**BASE, **{f"--{k.replace('_', '-')}": v for k, v in given.items()}}
    return [x for flag, value in flags.items() for x in (flag, value)]


@pytest.mark.parametrize(
    ("flag", "values", "key"),
    [
        ("periods", "10,10", "fblpid_dry_50kmh_T10_J0"),
        ("periods", "5,10,10.0", "fblpid_dry_50kmh_T10_J0"),
        ("periods", "10,10.0000001", "fblpid_dry_50kmh_T10_J0"),  # the name shows 6 digits
        ("jitters", "1,0,1", "fblpid_dry_50kmh_T10_J1"),
        ("speeds", "50,50", "fblpid_dry_50kmh_T10_J0"),
        ("roads", "dry,icy,dry", "fblpid_dry_50kmh_T10_J0"),
        ("faults", "crc,crc", "fblpid_dry_50kmh_T10_J0_crc"),
    ],
)
def test_a_grid_value_given_twice_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, values: str, key: str
) -> None:
    # `--periods 10,10` would be two cases named fblpid_dry_50kmh_T10_J0 (two rows of one key,
    # "2/2 cases passed" of one setting): refused before any case runs.
    args = jitter.build_parser().parse_args(_argv(**{flag: values}))
    with pytest.raises(ValueError, match=rf"^2 cases named {key}: a value given twice"):
        jitter.build_cases(args)
    out = tmp_path / "out"
    err = usage_error_lines(capsys, jitter.main, [*_argv(**{flag: values}), "--out", str(out)])
    assert err[-1].startswith(f"brake-jitter: error: 2 cases named {key}: a value given twice")
    assert not out.exists()  # refused before the first case


def test_an_attack_given_twice_is_one_attack() -> None:
    # The attack cases are ATTACK_KINDS' own, in their order, each picked by the list: a kind
    # given twice is picked once, no case repeats.
    def keys(kinds: str) -> list[str]:
        return [
            c.key
            for c in jitter.build_cases(jitter.build_parser().parse_args(["--attacks", kinds]))
        ]

    assert keys("crc-flood,crc-flood") == keys("crc-flood")
    assert len(keys("crc-flood")) == 2  # E2E only, E2E + SecOC


def test_a_criteria_file_giving_a_key_twice_is_refused(tmp_path: Path) -> None:
    # A key given twice has no right value to keep (JSON's parser would keep the last, 5.0).
    path = tmp_path / "criteria.json"
    path.write_text('{"distance_factor": 1.3, "max_lock_s": 0.05, "distance_factor": 5.0}')
    with pytest.raises(CriteriaError, match=r"criteria\.json: .*distance_factor.* twice"):
        load_criteria(path)
    # The same file with each key once is taken as written.
    path.write_text(json.dumps({"distance_factor": 5.0, "max_lock_s": 0.05}))
    assert load_criteria(path).distance_factor == 5.0
