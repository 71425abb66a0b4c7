"""The control-facts report subsection: its runs, and its tables from given rows and traces."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from tools.study import report_control as rc


def _row(variant: str, road: str, tau: float, timing: str, hf: float) -> Any:
    """The fields of a StudyRun the option table reads."""
    chatter = SimpleNamespace(rms_hf_hann_nm=hf, tv_per_s=100.0, reversals_per_s=2.0)
    steady = SimpleNamespace(chattering_steady=SimpleNamespace(torque=chatter))
    return SimpleNamespace(
        group="core", variant=variant, road=road, tau_s=tau, timing=SimpleNamespace(name=timing),
        limit_ratio=1.05, metrics=steady,
    )  # fmt: skip


def test_comparison_specs_are_unique_and_in_the_control_group() -> None:
    specs = rc.comparison_specs()
    assert len(specs) == len(rc.CONTROL_VARIANTS) * 2 * 2 * 2
    assert len({s.key for s in specs}) == len(specs)
    assert {s.group for s in specs} == {"control"}


def test_option_table_lists_the_default_beside_each_option() -> None:
    assert rc.option_lines([]) == [
        "(no runs of the control options in this study: see comparison_specs)"
    ]
    rows = [_row("default-fblpid", "dry", 0.03, "can-10ms", 18.3),
            _row("fblpid-scheduled", "dry", 0.03, "can-10ms", 1.0)]  # fmt: skip
    lines = rc.option_lines(rows)
    assert lines[2].startswith("| default-fblpid | dry | 0.03 | can-10ms | 1.0500 | 18.3 |")
    assert lines[3].startswith("| fblpid-scheduled | dry | 0.03 | can-10ms | 1.0500 | 1.0 |")


def test_onset_table_reads_the_given_traces() -> None:
    # Quiet traces: no chattering anywhere; FBL+PID's instability speed is still reported.
    t = np.arange(0.0, 5.0, 2e-3)
    quiet = SimpleNamespace(t_s=t, v_m_s=20.0 - 3.0 * t, torque_nm=np.full_like(t, 900.0))
    traces = {spec.key: quiet for spec in rc._onset_specs()}
    lines = rc.onset_lines(traces)  # type: ignore[arg-type]
    assert len(lines) == 2 + len(traces)
    assert all(line.endswith("| none |") for line in lines[2:])
    assert "| fblpid | dry | 10 | 8.9 | none |" in lines
