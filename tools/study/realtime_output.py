"""The real-bus study's place in the output directory: the rows it adds to results.json
(earlier real-bus rows replaced, every other row kept) and its section of report.md.

Both files are read before the first case (:func:`existing_results`, :func:`existing_report`),
so that a file the run could not merge with never costs the rows of a whole run.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from tools.common.records import RESULTS_MAX_BYTES
from tools.study import report_realtime
from tools.study.realtime_timing import RealtimeError
from tools.study.records import RealtimeMeta, RealtimeRun, RealtimeSimRun
from vbus.input_file import NotTextError, read_regular_text


def existing_results(path: Path) -> dict[str, Any]:
    """The results document at ``path`` that :func:`merge_results` adds to ({} if none).

    Raises
    ------
    RealtimeError
        It cannot be read (or is not a regular file: a FIFO would block; or is larger than
        :data:`tools.common.records.RESULTS_MAX_BYTES`), is not JSON, not a JSON object, or its
        ``runs`` is not a list of objects: :func:`run` checks it before the first case, so
        that a file it could not merge with never costs the rows of a whole run.
    """
    if not path.exists():
        return {}
    try:
        text = read_regular_text(path, RESULTS_MAX_BYTES)
    except NotTextError:
        raise RealtimeError(f"{path}: is not UTF-8: not a results file; move it away") from None
    except OSError as exc:
        raise RealtimeError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as exc:  # (nested too deeply)
        raise RealtimeError(
            f"{path}: is not JSON ({exc}): not a results file; move it away"
        ) from None
    if not isinstance(doc, dict):
        raise RealtimeError(f"{path}: is not a JSON object: not a results file; move it away")
    runs = doc.get("runs", [])
    if not (isinstance(runs, list) and all(isinstance(row, dict) for row in runs)):
        raise RealtimeError(
            f"{path}: 'runs' is not a list of objects: not a results file; move it away"
        )
    return doc


def existing_report(path: Path) -> str:
    """The report at ``path`` that the run's section is spliced into ("" if none).

    Raises
    ------
    RealtimeError
        It cannot be read (or is not a regular file, or is larger than
        :data:`tools.common.records.RESULTS_MAX_BYTES`) or is not UTF-8: :func:`run` checks it
        before the first case, as :func:`existing_results`.
    """
    if not path.exists():
        return ""
    try:
        return read_regular_text(path, RESULTS_MAX_BYTES)
    except NotTextError:
        raise RealtimeError(f"{path}: is not UTF-8: not a report; move it away") from None
    except OSError as exc:
        raise RealtimeError(f"{path}: cannot read it ({exc.strerror or exc})") from None


def merge_results(
    path: Path, rows: Sequence[RealtimeRun | RealtimeSimRun], meta: RealtimeMeta
) -> dict[str, Any]:
    """results.json with earlier realtime rows replaced by ``rows`` (a new file if none).

    The document stays the file's own JSON: it may come from ``brake-study`` (a
    :class:`tools.study.records.StudyResults`) or from an earlier ``--realtime`` alone, which
    holds only ``runs``, ``realtime`` and ``seed``."""
    doc = existing_results(path)
    kept = [r for r in doc.get("runs", []) if r.get("group") not in ("realtime", "realtime-sim")]
    doc["runs"] = kept + [row.to_json() for row in rows]
    doc["realtime"] = meta.to_json()
    doc.setdefault("seed", meta.seed)
    return doc


def realtime_rows(doc: Mapping[str, Any]) -> list[RealtimeRun | RealtimeSimRun]:
    """The real-bus rows of a results document, read as their records (a row that does not
    match them is a :class:`tools.common.records.RecordError` naming it)."""
    out: list[RealtimeRun | RealtimeSimRun] = []
    for i, row in enumerate(doc.get("runs", [])):
        group = row.get("group")
        if group in ("realtime", "realtime-sim"):
            record = RealtimeRun if group == "realtime" else RealtimeSimRun
            out.append(record.from_json(row, f"runs[{i}]"))
    return out


def splice_section(text: str, section: str, heading: str = report_realtime.HEADING) -> str:
    """``text`` with its ``heading`` section (to the next ``## `` heading) replaced by
    ``section``, or ``section`` appended."""
    lines = text.splitlines()
    if heading in lines:
        start = lines.index(heading)
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")),
                   len(lines))  # fmt: skip
        lines[start:end] = [*section.rstrip("\n").splitlines(), ""]
        return "\n".join(lines).rstrip("\n") + "\n"
    return (text.rstrip("\n") + "\n\n" if text.strip() else "") + section.rstrip("\n") + "\n"
