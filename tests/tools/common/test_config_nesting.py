"""A configuration file nested too deeply for its parser is one ``error:`` line naming it.

``json`` and ``tomllib`` parse nested arrays recursively: a few thousand brackets raise
``RecursionError``, which is not the ``ValueError`` of every other syntax error. brake-study
showed it as a traceback; brake-jitter as an error line that named neither the file nor what
was wrong with it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tools.jitter import cli as jitter_cli
from tools.study import cli as study_cli

DEPTH = 100_000


def _deep(path: Path) -> Path:
    brackets = "[" * DEPTH + "]" * DEPTH
    text = f'{{"roads": {brackets}}}' if path.suffix == ".json" else f"roads = {brackets}\n"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_a_study_config_nested_too_deeply_is_one_error_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str
) -> None:
    config = _deep(tmp_path / f"deep{suffix}")
    rc = study_cli.main(["--config", str(config), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1, err
    assert err[0].startswith(f"brake-study: error: {config}: invalid {suffix[1:]}: "), err
    assert not (tmp_path / "out").exists()  # refused before any run


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_jitter_criteria_nested_too_deeply_name_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str
) -> None:
    criteria = _deep(tmp_path / f"deep{suffix}")
    rc = jitter_cli.main(["--criteria", str(criteria), "--print-criteria"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1, err
    assert err[0].startswith(f"brake-jitter: error: {criteria}: invalid {suffix[1:]}: "), err
