"""A study config that selects no run is refused when it is read, in one line naming the empty
lists, before anything runs or is written (it ran the security cases, wrote results.json, then
failed on the report of zero runs)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tools.study import cli as study
from tools.study import matrix

EMPTY = {
    "roads": [],
    "core_variants": [],
    "extra_variants": [],
    "sensitivity_roads": [],
    "ablation_variants": [],
    "estimated_variants": [],
}


def test_a_config_selecting_no_run_names_its_empty_lists() -> None:
    with pytest.raises(matrix.ConfigError, match="selects no run") as caught:
        matrix.build_matrix({**matrix.QUICK_CONFIG, **EMPTY})
    message = str(caught.value)
    for key in EMPTY:
        assert key in message
    assert "log_timings" not in message  # which runs are logged selects none


def test_one_group_left_is_a_selection() -> None:
    # Every run group but the ablation emptied: its runs are the study.
    config = {**matrix.QUICK_CONFIG, **EMPTY, "ablation_variants": ["default-fbl"]}
    specs = matrix.build_matrix(config)
    assert specs and {s.group for s in specs} == {"ablation"}


def test_brake_study_refuses_an_empty_selection_before_writing_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "empty.toml"
    cfg.write_text("".join(f"{key} = []\n" for key in EMPTY) + "[real_car]\nvariants = []\n")
    out = tmp_path / "out"
    rc = study.main(["--quick", "--no-figures", "--config", str(cfg), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1
    (line,) = err.splitlines()
    assert line.startswith("brake-study: error: ") and "selects no run" in line
    assert "roads" in line and "core_variants" in line
    assert not out.exists()
