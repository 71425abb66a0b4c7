"""Every group a default study's runs carry is one that ``StudyRun.group``'s documentation (and so
docs/RESULTS.md, generated from it) names."""

from __future__ import annotations

import re
from pathlib import Path

from tools.study import matrix, report_control

RESULTS_MD = Path(__file__).resolve().parents[3] / "docs" / "RESULTS.md"


def test_every_group_of_the_default_study_is_documented() -> None:
    groups = {s.group for s in matrix.build_matrix(matrix.DEFAULT_CONFIG)}
    groups |= {s.group for s in report_control.comparison_specs()}
    (row,) = [
        line
        for line in RESULTS_MD.read_text(encoding="utf-8").splitlines()
        if line.startswith("| `group` | string | core")
    ]
    named = set(re.findall(r"[a-z][a-z-]*", row.split("|")[3]))
    assert groups <= named, sorted(groups - named)
    assert "control" in groups  # (the option runs' group, the one the docs once left out)
