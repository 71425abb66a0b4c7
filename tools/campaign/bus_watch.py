"""The warnings of ``brake-jitter --target bus`` (:func:`tools.campaign.bus.report_bus_faults`):
one line per kind for the cases it picks, and those of what the plant watches besides the
physics (:mod:`tools.common.plant_watch`): another sender on its ids, its own schedule late,
the ECU's commands timing out."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import cast

from tools.campaign.records import JitterRow, WallStats
from tools.campaign.runner import Row
from tools.common.plant_watch import foreign_frames_detail, schedule_late_detail
from tools.common.records import Absent


def warn_cases(
    rows: Sequence[Row], applies: Callable[[JitterRow], bool], says: Callable[[JitterRow], str]
) -> None:
    """One warning line for the bus cases ``applies`` picks: how many, and what ``says`` of
    the first (``"case(s) ..."`` follows the count)."""
    picked = [r for r in rows if isinstance(r, JitterRow) and applies(r)]
    if picked:
        print(f"brake-jitter: warning: {len(picked)} {says(picked[0])}", file=sys.stderr)


def report_plant_watch(rows: Sequence[Row]) -> None:
    """One warning each for the bus cases in which another sender used the plant's ids, in
    which the plant's own schedule was late (:func:`tools.common.plant_watch.schedule_late`:
    the case's injected jitter is not what the ECU saw) and in which the ECU's commands timed
    out after it had commanded (it went silent or late: the driver braked meanwhile), and in
    which the commands it took never set the brake (all of them FAULT or STANDBY ones)."""

    def foreign(r: JitterRow) -> str:
        wall = cast(WallStats, r.wall)
        forgotten = wall.echoes_forgotten
        return f"case(s) with frames of another sender on our ids, the first {r.case.key}: " + (
            foreign_frames_detail(
                cast(int, wall.foreign_on_own_ids), forgotten if isinstance(forgotten, int) else 0
            )
        )

    warn_cases(rows, lambda r: _wall_count(r, "foreign_on_own_ids") > 0, foreign)

    def late(r: JitterRow) -> str:
        w = cast(WallStats, r.wall)
        period_ns = round(r.case.perturbation.period_ms * 1e6)
        return (
            f"case(s) whose plant schedule was late, the first {r.case.key}: "
            f"{schedule_late_detail(cast(int, w.lateness_p90_ns), period_ns)}; its injected "
            f"{r.case.perturbation.jitter_ms:g} ms jitter is not what the ECU saw"
        )

    warn_cases(rows, lambda r: _wall_count(r, "schedule_late") > 0, late)

    def timed_out(r: JitterRow) -> str:
        w = cast(WallStats, r.wall)
        return (
            f"case(s) in which the ECU's commands timed out (it went silent or late), the first "
            f"{r.case.key}: {w.command_timeouts} timeout(s), driver fallback "
            f"{cast(float, w.driver_fallback_s):.3f} s, ECU in control "
            f"{cast(float, w.ecu_control_s):.3f} s after {r.metrics.commands_accepted} commands "
            "taken"
        )

    warn_cases(
        rows,
        lambda r: _wall_count(r, "command_timeouts") > 0 and r.metrics.commands_accepted != 0,
        timed_out,
    )

    def never(r: JitterRow) -> str:
        rejected = r.metrics.commands_rejected
        conflicts = rejected.get("conflict", 0) if isinstance(rejected, dict) else 0
        why = (
            f"held off by {conflicts} conflicts (commands repeating an alive counter with "
            "other bytes: a second sender of BRAKE_PRESSURE_CMD), or each with AbsActive 0 or "
            "PressureCmdInvalid 1"
            if conflicts
            else "each with AbsActive 0 or PressureCmdInvalid 1 (an ECU in FAULT or STANDBY, or "
            "one with no ABS)"
        )
        return (
            f"case(s) in which the ECU's commands never set the brake, the first {r.case.key}: "
            f"{r.metrics.commands_accepted} commands taken, {why}: ECU in control 0.000 s, the "
            "driver braked alone"
        )

    warn_cases(
        rows,
        lambda r: (
            r.metrics.commands_accepted != 0
            and not isinstance(r.wall, Absent)
            and r.wall.ecu_control_s == 0.0
        ),
        never,
    )


def _wall_count(row: JitterRow, name: str) -> int:
    """The bus row's ``wall.<name>`` as a count (a flag: 0 or 1), 0 where it has none."""
    value = None if isinstance(row.wall, Absent) else getattr(row.wall, name)
    return int(value) if isinstance(value, int) else 0
