"""What the tests of every CLI check of it, run in-process: a usage error, an input where the
output goes."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import pytest


def usage_error_lines(
    capsys: pytest.CaptureFixture[str], main: Callable[[list[str]], object], argv: Sequence[str]
) -> list[str]:
    """Run ``main(argv)`` expecting argparse's usage error: exit code 2 and nothing on stdout.

    Returns
    -------
    list[str]
        The stderr lines: the usage first, ``PROG: error: ...`` last.
    """
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    return captured.err.strip().splitlines()


def assert_input_in_out_refused(
    capsys: pytest.CaptureFixture[str],
    main: Callable[[list[str]], object],
    argv: Sequence[str],
    *,
    prog: str,
    flag: str,
    out: Path,
    content: str,
) -> None:
    """Run ``main`` with ``flag``'s input file (``content``) where ``--out`` writes its
    results.json, expecting the refusal before anything runs: exit code 1, nothing on stdout,
    the one error line naming both, the input untouched and nothing else written into ``out``.
    """
    out.mkdir()
    path = out / "results.json"
    path.write_text(content, encoding="utf-8")
    assert main([*argv, flag, str(path), "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing ran: no table, no progress
    assert captured.err == (
        f"{prog}: error: --out {path}: the same file as {flag} {path}, which it would overwrite\n"
    )
    assert path.read_text(encoding="utf-8") == content
    assert sorted(p.name for p in out.iterdir()) == ["results.json"]
