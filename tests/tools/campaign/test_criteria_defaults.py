"""The shipped criteria file (the documented default) states the defaults of ``Criteria``."""

from __future__ import annotations

import sys
from dataclasses import fields
from pathlib import Path

import pytest

import tools.campaign
from tools.campaign.criteria import Criteria, load_criteria

SHIPPED = Path(tools.campaign.__file__).with_name("criteria.toml")


@pytest.mark.skipif(sys.version_info < (3, 11), reason="TOML needs Python 3.11")
def test_the_shipped_criteria_file_states_every_default() -> None:
    text = SHIPPED.read_text(encoding="utf-8")
    assert load_criteria(SHIPPED) == Criteria()
    # Every threshold is in the file, not only left to the defaults.
    assert all(f"\n{f.name} = " in text for f in fields(Criteria))
