"""The output directory of a command (``--out``): judged before, created when the run starts."""

from __future__ import annotations

import os
from pathlib import Path

from vbus.errors import VbusError
from vbus.log import check_output_dir, check_output_file

OUTPUT_FILES = ("results.json", "report.md")
"""The files every mode writes directly in ``--out``."""


def make_output_dir(out: str | os.PathLike[str], *subdirs: str) -> Path:
    """Create ``--out`` and its ``subdirs``, once the run is about to start, or fail in one line.

    Judges the path first with :func:`vbus.log.check_output_dir`, which creates nothing. Some
    paths only fail when made (``/proc/x`` passes the permission check as root; a full disk), so
    the creation is reported in the same ``--out PATH: ...`` form. The files written directly in
    it (:data:`OUTPUT_FILES`) are then checked with :func:`vbus.log.check_output_file`.

    Raises
    ------
    VbusError
        ``"--out /proc/x: cannot create it (No such file or directory)"`` and the like.
    """
    check_output_dir(out, "--out")
    base = Path(out)
    for target in (base, *(base / sub for sub in subdirs)):
        try:
            target.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            what = "it" if target == base else str(target)
            raise VbusError(
                f"--out {os.fspath(out)}: cannot create {what} ({exc.strerror or exc})"
            ) from exc
    for name in OUTPUT_FILES:
        check_output_file(base / name, "--out")
    return base
