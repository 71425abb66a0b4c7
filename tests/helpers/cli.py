"""A command line's usage error, run in-process: what the tests of every CLI check of it."""

from __future__ import annotations

from collections.abc import Callable, Sequence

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
