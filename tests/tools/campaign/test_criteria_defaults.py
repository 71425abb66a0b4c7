"""The shipped criteria file (the documented default) states the defaults of ``Criteria``."""

from __future__ import annotations

import sys
from dataclasses import fields
from pathlib import Path

import pytest

import tools.campaign
from tools.campaign.criteria import Criteria, CriteriaError, load_criteria

SHIPPED = Path(tools.campaign.__file__).with_name("criteria.toml")


@pytest.mark.skipif(sys.version_info < (3, 11), reason="TOML needs Python 3.11")
def test_the_shipped_criteria_file_states_every_default() -> None:
    text = SHIPPED.read_text(encoding="utf-8")
    assert load_criteria(SHIPPED) == Criteria()
    # Every threshold is in the file, not only left to the defaults.
    assert all(f"\n{f.name} = " in text for f in fields(Criteria))


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        ('{"distance_factor": "x"}', "distance_factor: expected a number, got 'x'"),
        ('{"max_lock_s": -1}', "max_lock_s: must be a finite number >= 0, got -1"),
        ('{"distance_factor": 0.5}', "distance_factor must be at least 1"),
        ('{"bogus": 1}', "unknown criteria: bogus"),
    ],
)
def test_a_bad_criteria_file_is_one_error_naming_the_file(
    tmp_path: Path, content: str, reason: str
) -> None:
    # brake-jitter --criteria FILE prints this as its one error line: the file comes first, as
    # for an unknown key, so a user with several criteria files knows which one is wrong.
    path = tmp_path / "spec.json"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(CriteriaError) as exc:
        load_criteria(path)
    message = str(exc.value)
    assert message.startswith(f"{path}: ") and reason in message
    assert "\n" not in message
