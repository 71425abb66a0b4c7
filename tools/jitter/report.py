"""What ``brake-jitter`` shows of its rows: the stdout table (:func:`summary`) and the pass map
(:func:`pass_map`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tools.campaign import criteria, replicas
from tools.campaign.records import JitterRow
from tools.common.records import Absent
from tools.common.stop import BUS_PREFIX

NOT_JUDGED = "*"
"""Marks a table cell whose criterion does not apply to the case."""

WITH_ALLOWANCE = "+"
"""Marks a fault case's ``dist/lim``: judged against the limit plus the driver-fallback
allowance (``metrics.fallback_allowance_m``), not against ``distance_factor`` alone."""

STATUS_REFUSED = "!"
"""Marks a case judged on its ECU_STATUS frames while some of them were refused."""


def replica_cells(row: JitterRow) -> tuple[str, str]:
    """A case's ``fails`` and ``failed`` cells with replicas (``--replicas N``, N > 1):
    ``k/N``, the replicas that failed, and each criterion that failed in some replica with
    the number of replicas it failed in (``no_lock(2)``); ``-`` and replica 0's failed
    criteria for a row of one run."""
    if isinstance(row.replicas, Absent):
        return "-", ",".join(replicas.failed_criteria(row))
    outcome = row.replicas
    failed = ",".join(f"{name}({n})" for name, n in outcome.failed_criteria.items())
    return f"{outcome.failed}/{outcome.runs}", failed


def disagreeing(rows: Sequence[JitterRow]) -> list[JitterRow]:
    """The rows whose replicas disagree: some failed, some passed (``fails`` k/N, 0 < k < N)."""
    return [
        r
        for r in rows
        if not isinstance(r.replicas, Absent) and 0 < r.replicas.failed < r.replicas.runs
    ]


def judged_on_refused_status(row: JitterRow) -> bool:
    """``row`` was judged on its ECU_STATUS frames while some were refused (never a pass:
    :func:`tools.campaign.criteria.judged_on_refused_status`)."""
    return criteria.judged_on_refused_status(row.verdicts, row.metrics.status_refused)


def summary(rows: Sequence[JitterRow]) -> str:
    """The stdout table: one line per case, then the totals.

    A ``dist/lim`` the distance criterion did not judge (a fault case whose ECU never
    recovered) is marked :data:`NOT_JUDGED`, one judged with the driver-fallback allowance (a
    fault case) :data:`WITH_ALLOWANCE`, each with a legend under the table; so is a result
    judged on ECU_STATUS frames with some refused (:func:`judged_on_refused_status`,
    :data:`STATUS_REFUSED`). ``lock km/h`` is the highest speed of
    the locked time ``lock s`` counts: a lock only in a stop's last km/h reads differently
    from one at speed. Rows with replicas (``--replicas N``, N > 1) add a ``fails`` column,
    ``k/N`` (:func:`replica_cells`), their figures replica 0's, and the totals say how many
    cases the replicas disagree on (:func:`disagreeing`); a table of single runs has no
    ``fails`` column.
    """
    width = max([len("case"), *(len(r.case.key) for r in rows)])
    replicated = any(not isinstance(r.replicas, Absent) for r in rows)
    head = f"{'case':{width}} {'result':6} " + (f"{'fails':>7} " if replicated else "")
    head += f"{'lock s':>7} {'lock km/h':>9} {'dist/lim':>8} {'fault s':>7} {'recov s':>7}"
    head += "  failed"
    lines = [head, "-" * len(head)]

    def num(x: float | Absent | None, digits: int = 3) -> str:
        return "-" if x is None or isinstance(x, Absent) else f"{x:.{digits}f}"

    exempt_rows = 0
    allowed_rows = 0
    refused_rows = 0
    for r in rows:
        m = r.metrics
        fails, failed = replica_cells(r)
        exempt = r.verdicts.distance == "n/a"
        exempt_rows += exempt
        allowed = not isinstance(m.fallback_allowance_m, Absent)
        allowed_rows += allowed
        mark = NOT_JUDGED if exempt else WITH_ALLOWANCE if allowed else " "
        refused = judged_on_refused_status(r)
        refused_rows += refused
        result = ("PASS" if r.passed else "FAIL") + (STATUS_REFUSED if refused else "")
        lines.append(
            f"{r.case.key:{width}} {result:6} "
            + (f"{fails:>7} " if replicated else "")
            + f"{m.lock_s:7.3f} {num(m.lock_top_speed_kmh, 1):>9} "
            f"{m.distance_ratio:7.3f}{mark} "
            f"{num(m.fault_entry_s):>7} {num(m.recovery_s):>7}  {failed}"
        )
    if allowed_rows:
        lines.append(
            f"{WITH_ALLOWANCE} dist/lim of a fault case: allowed distance_factor x the limit plus "
            "the driver-fallback window coasting (metrics.fallback_allowance_m)"
        )
    if exempt_rows:
        lines.append(
            f"{NOT_JUDGED} dist/lim not judged: the ECU never reported its recovery, the driver "
            "braked alone from the fault on"
        )
    if any("fault_not_applied" in replicas.failed_criteria(r) for r in rows):
        lines.append(
            "fault_not_applied: not a pass: the stop ended before the fault window, so the "
            "fault hit no frame (metrics.faulted_frames 0) and the case tested nothing of it"
        )
    if refused_rows:
        lines.append(
            f"{STATUS_REFUSED} not a pass: judged on the ECU_STATUS frames believed while some "
            "were refused (a bad CRC, length or range, a stale alive counter: "
            "metrics.status_refused)"
        )
    n_pass = sum(r.passed for r in rows)
    if not replicated:
        lines.append(f"{n_pass}/{len(rows)} cases passed")
        return "\n".join(lines)
    counts = sorted({r.replicas.runs for r in rows if not isinstance(r.replicas, Absent)})
    runs = "/".join(map(str, counts))
    lines.append(
        "fails k/N: the case failed in k of its N replicas (replica k started k/N of the "
        "WHEEL_SPEED period later); its figures are replica 0's, failed(n): in n replicas"
    )
    lines.append(
        f"{n_pass}/{len(rows)} cases passed in every one of {runs} replicas; "
        f"{len(disagreeing(rows))} cases failed in some replicas only (0 < k < N)"
    )
    return "\n".join(lines)


PASS_COLOUR, FAIL_COLOUR, SOME_REPLICAS_COLOUR = "tab:green", "tab:red", "tab:orange"
"""The pass map's colours: every run passed; some case failed in all its runs; failures
in some replicas only."""


@dataclass(frozen=True, slots=True)
class PassCell:
    """The runs of the cases that fall in one cell of the pass map (a ``--sample`` draw rounds
    period and jitter, so several cases may).

    Attributes
    ----------
    runs
        Runs of those cases: one a case, N a case of ``--replicas N``.
    failed
        How many of those runs failed.
    failed_throughout
        Some case of the cell failed in every one of its runs.
    """

    runs: int
    failed: int
    failed_throughout: bool

    @property
    def colour(self) -> str:
        """Green: every run passed; red: some case failed in all its runs; orange: the
        failures are some replicas' only (the case's verdict is a draw of its start)."""
        return (PASS_COLOUR, SOME_REPLICAS_COLOUR, FAIL_COLOUR)[self.severity]

    @property
    def severity(self) -> int:
        """0 green, 1 orange, 2 red (:attr:`colour`): the order the map draws the squares in."""
        if self.failed == 0:
            return 0
        return 2 if self.failed_throughout else 1

    def with_row(self, row: JitterRow) -> PassCell:
        """The cell with ``row``'s runs added."""
        runs, failed = row_runs(row)
        return PassCell(
            self.runs + runs, self.failed + failed, self.failed_throughout or failed == runs
        )


EMPTY_CELL = PassCell(runs=0, failed=0, failed_throughout=False)


def row_runs(row: JitterRow) -> tuple[int, int]:
    """``(runs, failed)`` of a case: its replicas', or ``(1, 0 or 1)`` for a single run."""
    if isinstance(row.replicas, Absent):
        return 1, int(not row.passed)
    return row.replicas.runs, row.replicas.failed


def pass_cells(rows: Sequence[JitterRow]) -> dict[str, dict[tuple[float, float], PassCell]]:
    """{scenario: {(period ms, jitter ms): cell}} of the cases without a content fault; a cell
    several cases fall in is the sum of their runs, so that a later case passing never paints
    over one that failed."""
    cells: dict[str, dict[tuple[float, float], PassCell]] = {}
    for r in rows:
        p, s = r.case.perturbation, r.case.scenario
        if p.fault != "none":
            continue
        name = f"{s.controller or BUS_PREFIX} {s.road} {s.speed_kmh:g} km/h"
        panel = cells.setdefault(name, {})
        cell = (p.period_ms, p.jitter_ms)
        panel[cell] = panel.get(cell, EMPTY_CELL).with_row(r)
    return cells


_SQUARE_PT2 = 220.0
"""A cell's square on the pass map of a grid, its area in pt² (matplotlib's marker size)."""

_SAMPLED_SQUARE_PT2 = 50.0
"""A cell's square on the pass map of a ``--sample`` campaign, whose cells lie anywhere:
smaller, so that near cells overlap less."""


def _label_pt(label: str, square_pt2: float = _SQUARE_PT2) -> float:
    """The font size [pt] at which ``label`` (digits and a slash) fits a cell's square of
    ``square_pt2``: 6 pt at most, smaller for a label of more characters ("12/20",
    "100/100"). A character of this font is at most 0.62 of its size wide; the square's side
    is √(area)."""
    return min(6.0, math.sqrt(square_pt2) * 0.9 / (0.62 * len(label)))


def pass_map(rows: Sequence[JitterRow], path: Path, *, sampled: bool = False) -> bool:
    """PNG of pass/fail over period × jitter, one panel per scenario (:func:`pass_cells`;
    False: nothing to map). With replicas (``--replicas N``, N > 1) a cell that failed in some
    runs only is orange and every cell with a failed run reads ``k/N``, its failed runs of its
    runs; a map of single runs is green and red only, without text. ``sampled``: the cases of
    a ``--sample`` campaign, drawn anywhere in the envelope, get smaller squares."""
    cells = pass_cells(rows)
    if not cells:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    replicated = any(not isinstance(r.replicas, Absent) for r in rows)
    square_pt2 = _SAMPLED_SQUARE_PT2 if sampled else _SQUARE_PT2
    fig, axes = plt.subplots(1, len(cells), figsize=(3.2 * len(cells), 3.0), squeeze=False)
    for ax, (name, grid_cells) in zip(axes[0], cells.items(), strict=True):
        # Squares of near cells overlap (``--sample`` draws off the grid) and a square covers
        # those drawn before it: the failed ones go last, so that no pass hides a failure.
        for (period, jit), cell in sorted(grid_cells.items(), key=lambda item: item[1].severity):
            ax.scatter(period, jit, marker="s", s=square_pt2, c=cell.colour)
            if replicated and cell.failed:
                label = f"{cell.failed}/{cell.runs}"
                size_pt = _label_pt(label, square_pt2)
                ax.annotate(label, (period, jit), ha="center", va="center", fontsize=size_pt)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("WHEEL_SPEED period [ms]")
        ax.set_ylabel("jitter bound [ms]")
        ax.margins(0.2)
    title = "brake-jitter: pass (green) / fail (red)"
    if replicated:
        # One short line each: the title is the map's only legend, and one panel is 3.2
        # inches wide (a single line of it at 8 pt is twice that, cut off at both sides).
        title += "\nfailed in some replicas only (orange)\nk/N: failed runs of all runs"
    fig.suptitle(title, fontsize=10 if not replicated else 8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True
