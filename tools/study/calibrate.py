"""``python -m tools.study.calibrate``: the grid search behind the baselines' calibrations.

For each actuator (the fast brake, τ = 0.03 s; the valve plant, its equivalent first-order τ
:data:`ecu.control.calibration.VALVES_BUILD_TAU_S` capping the PI's gain) and baseline (PI,
rule-based) it runs the dry, the icy and the dry→ice stop of the study (the μ jump at 15 m: a
calibration must hold through it) on its bus (``can-10ms``) for every point of the grid and
prints J = mean(stopping distance ÷ friction limit + 10·lock fraction) (inf if a stop does not
finish) per point, and the argmin: the entry of the calibration table
(:mod:`ecu.control.calibration`, whose values outside the grid, the valves' dump rate, are
taken from there). About 4 minutes on 2 cores (132 stops).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from ecu.control.calibration import CALIBRATIONS, VALVES_BUILD_TAU_S
from plant.instruments import Hydraulics
from tools.common.presets import ICE_CHANGE_M, TIMINGS
from tools.common.stop import RunSpec, Stop
from tools.study.rows import execute

ACTUATOR_TAU_S = {"fast": 0.03, "valves": VALVES_BUILD_TAU_S}
GRIDS: dict[str, dict[str, tuple[float, ...]]] = {
    "pi": {"loop_gain_s": (2.0, 8.0, 16.0, 32.0, 64.0), "ti_s": (0.03, 0.1, 0.3, 1.0)},
    "rule": {"reapply_time_s": (0.2, 0.3, 0.45, 0.6)},
}
"""The searched values; the PI's loop gains only up to the actuator's corner 1/τ, the rule's
wheel-pressure time constant over the brake's own τ and Table 2's (see :func:`grid_points`)."""
LOCK_WEIGHT = 10.0
ROADS = ("dry", "icy", "dry-ice")


def criterion(rows: Sequence[dict[str, Any]]) -> float:
    """J of one grid point from its rows of :data:`ROADS`."""
    if not all(r["stopped"] for r in rows):
        return math.inf
    return sum(r["limit_ratio"] + LOCK_WEIGHT * r["lock_fraction"] for r in rows) / len(rows)


Job = tuple[str, str, float, str, tuple[tuple[str, Any], ...]]
"""(actuator, controller, its τ, road, options): one stop of the search."""


def _run(job: Job) -> dict[str, Any]:
    actuator, controller, tau, road, options = job
    # The valves are searched on the valve plant itself (their lag τ only caps the PI's gain).
    hydraulics: Hydraulics = "valves" if actuator == "valves" else "lag"
    change_m = ICE_CHANGE_M if road == "dry-ice" else None  # where the study's road changes
    stop = Stop(
        road=road,
        controller=controller,
        tau_s=tau,
        options=dict(options),
        hydraulics=hydraulics,
        change_m=change_m,
    )
    spec = RunSpec("calibration", f"{controller}-{actuator}", stop, TIMINGS["can-10ms"])
    row, _ = execute(spec, 1, Path("."))
    return {"stopped": row.stopped, "limit_ratio": row.limit_ratio,
            "lock_fraction": row.metrics.lock_fraction}  # fmt: skip


def grid_points(controller: str, actuator: str) -> list[tuple[tuple[str, Any], ...]]:
    """Every grid point as options: the grid's values over the entry's fixed ones."""
    grid = dict(GRIDS[controller])
    tau = ACTUATOR_TAU_S[actuator]
    if controller == "rule":
        grid["pressure_model_time_constant_s"] = (tau, 0.3)
    else:
        # The PI's design rule (ecu.control.pi): the crossover Kp·g stays below the
        # actuator's corner 1/τ, where the lag would take the phase margin.
        grid["loop_gain_s"] = tuple(g for g in grid["loop_gain_s"] if g <= 1.0 / tau)
    fixed = {k: v for k, v in CALIBRATIONS[actuator][controller].items() if k not in grid}
    return [tuple({**fixed, **dict(zip(grid, values, strict=True))}.items())
            for values in itertools.product(*grid.values())]  # fmt: skip


def grid_jobs() -> list[Job]:
    """Every stop of the search: each actuator, baseline and grid point on each of ROADS."""
    return [
        (actuator, controller, tau, road, point)
        for actuator, tau in ACTUATOR_TAU_S.items()
        for controller in GRIDS
        for point in grid_points(controller, actuator)
        for road in ROADS
    ]


def build_parser() -> argparse.ArgumentParser:
    """The command line (no options: the grids are the module's, the table is the code's)."""
    return argparse.ArgumentParser(
        prog="python -m tools.study.calibrate",
        description="The grid search behind ecu.control.calibration: the PI and rule-based "
        "ECUs on the fast brake and on the valves, dry, icy and dry-ice stops on can-10ms; "
        f"prints J per grid point and the argmin ({len(grid_jobs())} stops, minutes on 2 "
        "workers).",
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the grids (2 workers) and print them with their argmin."""
    build_parser().parse_args(argv)
    jobs = grid_jobs()
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(_run, jobs))
    by_point: dict[tuple[str, str, tuple[tuple[str, Any], ...]], list[dict[str, Any]]] = {}
    for job, row in zip(jobs, results, strict=True):
        by_point.setdefault((job[0], job[1], job[4]), []).append(row)
    best: dict[tuple[str, str], tuple[float, dict[str, Any]]] = {}
    for (actuator, controller, point), rows in by_point.items():
        j = criterion(rows)
        parts = " ".join(f"{r['limit_ratio']:.4f}/{r['lock_fraction']:.3f}" for r in rows)
        print(
            f"{actuator:6s} {controller:4s} {dict(point)} J={j:.4f} "
            f"({', '.join(ROADS)} ratio/lock {parts})"
        )
        if j < best.get((actuator, controller), (math.inf, {}))[0]:
            best[(actuator, controller)] = (j, dict(point))
    for (actuator, controller), (j, chosen) in best.items():
        print(f"argmin {actuator} {controller}: {chosen} J={j:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
