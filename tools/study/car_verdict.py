r"""The section 'A real car': its rows and the verdict computed from them.

The runs are :mod:`tools.study.car`'s (its factors, configurations, cells and their replicas);
this module turns their measured figures into :class:`tools.study.car_records.CarRow`\ s (the
medians over a cell's replicas, each replica kept), compares FBL+PID with FBL and with the
rule-based ECU per configuration and road, replica pair by replica pair, and builds the
results.json ``real_car`` object, a :class:`tools.study.car_records.CarSection` (the rule is
stated in :mod:`tools.study.car`'s docstring).
"""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tools.study import report_chattering
from tools.study.car import MARGIN, TAU_S, TIMING, CarConfig, Cell, unavailable
from tools.study.car_records import (
    CarConfiguration,
    CarReplica,
    CarRow,
    CarSection,
    CarUnavailable,
    CarVerdict,
    ChatteringWord,
    Outcome,
    Survival,
)

Measured = Mapping[str, Sequence[Mapping[str, Any]]]
"""{spec key: the measured figures of its replicas (:func:`tools.study.car.execute`), in index
order}."""

_REPLICA = tuple(f.name for f in dataclasses.fields(CarReplica))
_CELL = ("configuration", "factor", "variant", "controller", "road")
_SPREAD = ("stopping_distance_m", "stopping_distance_min_m", "stopping_distance_max_m")
_MEDIANS = tuple(
    f.name
    for f in dataclasses.fields(CarRow)
    if f.name not in (*_CELL, *_SPREAD, "key", "stopped", "replicas")
)
"""The row's figures that are the medians of its replicas' (the distance's are set apart)."""


def _median(values: Sequence[Any]) -> Any:
    """The median of the replicas' values; None if any is None (a figure not measured)."""
    if any(v is None for v in values):
        return None
    return float(statistics.median(values))


def make_rows(cells: Sequence[Cell], measured: Measured) -> list[CarRow]:
    """The rows of ``cells`` from their runs' replicas (by spec key)."""
    rows = []
    for c in cells:
        runs = measured[c.spec.key]
        if [m["index"] for m in runs] != list(range(len(runs))) or not runs:
            raise ValueError(f"{c.spec.key}: replicas missing or out of order")
        distances = [float(m["stopping_distance_m"]) for m in runs]
        figures = {k: _median([m[k] for m in runs]) for k in _MEDIANS}
        if figures["limit_distance_m"] != runs[0]["limit_distance_m"]:
            raise ValueError(f"{c.spec.key}: replicas of another limit")
        rows.append(
            CarRow(
                configuration=c.configuration.name,
                factor=c.configuration.factor,
                variant=c.variant,
                controller=str(c.spec.stop.controller),
                road=c.road,
                key=c.spec.key,
                stopped=all(bool(m["stopped"]) for m in runs),
                stopping_distance_m=_median(distances),
                stopping_distance_min_m=min(distances),
                stopping_distance_max_m=max(distances),
                replicas=[CarReplica(**{k: m[k] for k in _REPLICA}) for m in runs],
                **figures,
            )
        )
    return rows


def _ratios(rows: Sequence[CarRow], configuration: str, variant: str, road: str) -> list[float]:
    for r in rows:
        if (r.configuration, r.variant, r.road) == (configuration, variant, road):
            return [rep.limit_ratio for rep in r.replicas]
    return []


def replica_gains(
    rows: Sequence[CarRow], configuration: str, road: str, a: str, b: str
) -> list[float] | None:
    """1 − ratio(a) ÷ ratio(b) in ``configuration`` on ``road``, per replica pair (the same
    index for both); None without both runs or with unequal replica counts."""
    ra, rb = (_ratios(rows, configuration, v, road) for v in (a, b))
    if not ra or len(ra) != len(rb):
        return None
    return [1.0 - x / y for x, y in zip(ra, rb, strict=True)]


def outcome(gains: float | Sequence[float]) -> Outcome:
    """``advantage`` (every gain ≥ :data:`MARGIN`), ``disadvantage`` (every gain ≤
    −:data:`MARGIN`), ``even`` (every gain between) or ``within the spread`` (none of these);
    a single gain is one replica."""
    values = [gains] if isinstance(gains, float) else list(gains)
    if min(values) >= MARGIN:
        return "advantage"
    if max(values) <= -MARGIN:
        return "disadvantage"
    if all(-MARGIN < g < MARGIN for g in values):
        return "even"
    return "within the spread"


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if values else 0.0


def _most(losses: Mapping[str, Sequence[float]], k: int) -> str | None:
    """The factor of the largest loss in replica ``k`` (the first of equal ones); None when
    no factor's loss there is positive (none lowers the gain: each leaves or raises it)."""
    factor = max(losses, key=lambda f: losses[f][k])
    return factor if losses[factor][k] > 0.0 else None


def _survival(
    ideal_roads: Sequence[str], has_all: bool, survives_on: Sequence[str], lost_on: Sequence[str]
) -> Survival:
    if not ideal_roads:
        return "nothing to survive"
    if not has_all:
        return "not tested"
    if len(survives_on) == len(ideal_roads):
        return "yes"
    if survives_on:
        return "in part"
    return "no" if len(lost_on) == len(ideal_roads) else "within the spread"


def compare(rows: Sequence[CarRow], a: str, b: str) -> CarVerdict:
    """The verdict of ``a`` against ``b`` (variants) over the rows (module docstring).

    Its ``gains`` are the medians over the replica pairs, ``gain_ranges`` their lowest and
    highest, ``outcomes`` the outcome of each cell's replica gains (:func:`outcome`);
    ``ideal_roads`` the roads with the advantage in the ideal car (``ideal_unsettled``: within
    the spread there), ``survives_on`` / ``lost_on`` / ``unsettled_on`` those of them where
    *all* keeps it, ends it, or is within the spread (empty without an *all*), ``worse_on`` the
    other roads, where *all* turns it into a disadvantage, ``survives`` ``yes``, ``in part``
    (it survives on some), ``no`` (lost on every one), ``within the spread`` (lost on none for
    sure, kept on none), ``nothing to survive`` or ``not tested`` (no *all*), ``decisive`` the
    factor lowering the median gain most (None when none lowers it, or no factor alone ran)
    and ``decisive_per_replica`` the one lowering each replica's (None where none does),
    ``erosion`` {factor: mean loss of median gain} (``erosion_ranges`` over the replicas),
    ``flips`` {factor: roads where it alone surely ends an advantage of the ideal
    car}.
    """
    configs = list(dict.fromkeys(r.configuration for r in rows))
    roads = list(dict.fromkeys(r.road for r in rows))
    per_replica: dict[str, dict[str, list[float]]] = {}
    for conf in configs:
        found = {road: replica_gains(rows, conf, road, a, b) for road in roads}
        per_replica[conf] = {k: g for k, g in found.items() if g is not None}
    gains = {c: {rd: float(statistics.median(g)) for rd, g in per.items()}
             for c, per in per_replica.items()}  # fmt: skip
    ranges = {c: {rd: [min(g), max(g)] for rd, g in per.items()} for c, per in per_replica.items()}
    outcomes = {c: {rd: outcome(g) for rd, g in per.items()} for c, per in per_replica.items()}
    ideal = outcomes.get("ideal", {})
    ideal_roads = [rd for rd, o in ideal.items() if o == "advantage"]
    final = outcomes.get("all")

    def under_all(road: str, *words: Outcome) -> bool:
        return final is not None and final.get(road) in words

    survives_on = [rd for rd in ideal_roads if under_all(rd, "advantage")]
    lost_on = [rd for rd in ideal_roads if under_all(rd, "even", "disadvantage")]
    unsettled_on = [rd for rd in ideal_roads if under_all(rd, "within the spread")]
    worse_on = [rd for rd, o in (final or {}).items()
                if rd not in ideal_roads and o == "disadvantage"]  # fmt: skip
    basis = ideal_roads or list(ideal)
    erosion: dict[str, float] = {}
    by_replica: dict[str, list[float]] = {}
    flips: dict[str, list[str]] = {}
    ideal_gains, ideal_replicas = gains.get("ideal", {}), per_replica.get("ideal", {})
    for conf, by_road in gains.items():
        if conf in ("ideal", "all"):
            continue
        on = [rd for rd in basis if rd in by_road]
        erosion[conf] = _mean([ideal_gains[rd] - by_road[rd] for rd in on])
        counts = {len(per_replica[conf][rd]) for rd in on} | {len(ideal_replicas[rd]) for rd in on}
        n = counts.pop() if len(counts) == 1 else 0
        by_replica[conf] = [
            _mean([ideal_replicas[rd][k] - per_replica[conf][rd][k] for rd in on]) for k in range(n)
        ]
        ended = [rd for rd in ideal_roads if outcomes[conf].get(rd) in ("even", "disadvantage")]
        if ended:
            flips[conf] = ended
    decisive = max(erosion, key=lambda k: erosion[k]) if erosion else None
    if decisive is not None and erosion[decisive] <= 0.0:
        decisive = None  # no factor lowers the gain: none decides it
    n_replicas = min((len(v) for v in by_replica.values()), default=0)
    decisive_per_replica = [_most(by_replica, k) for k in range(n_replicas)]
    return CarVerdict(
        a=a,
        b=b,
        gains=gains,
        gain_ranges=ranges,
        outcomes=outcomes,
        ideal_roads=ideal_roads,
        ideal_unsettled=[rd for rd, o in ideal.items() if o == "within the spread"],
        survives_on=survives_on,
        lost_on=lost_on,
        unsettled_on=unsettled_on,
        worse_on=worse_on,
        survives=_survival(ideal_roads, final is not None, survives_on, lost_on),
        decisive=decisive,
        decisive_per_replica=decisive_per_replica,
        erosion=erosion,
        erosion_ranges={c: [min(v), max(v)] for c, v in by_replica.items() if v},
        flips=flips,
    )


PAIRS: tuple[tuple[str, str], ...] = (
    ("default-fblpid", "default-fbl"),
    ("default-fblpid", "rule"),
)
"""The comparisons of the verdict: FBL+PID against FBL and against the rule-based ECU."""


def verdict(rows: Sequence[CarRow]) -> list[CarVerdict]:
    """:func:`compare` for each pair of :data:`PAIRS` whose controllers both ran."""
    ran = {r.variant for r in rows}
    return [compare(rows, a, b) for a, b in PAIRS if a in ran and b in ran]


RMS_FLOOR_NM = next(f for key, _, f, _ in report_chattering.METRICS if key == "rms_hf_hann_nm")
"""Torque RMS at or below which a run counts as not chattering (the claim section's floor)."""


def chattering_words(
    rows: Sequence[CarRow], a: str, b: str
) -> dict[str, dict[str, ChatteringWord]]:
    """{configuration: {road: word}}: ``a``'s steady-window torque RMS above 10 Hz against
    ``b``'s (medians over the replicas) by the claim section's rule
    (:func:`tools.study.report_chattering.compare`: ``less``, ``more``, ``similar`` within
    ±10 %, ``both ≈ 0``)."""
    by = {(r.configuration, r.road, r.variant): r for r in rows}
    out: dict[str, dict[str, ChatteringWord]] = {}
    for (conf, road, variant), row in by.items():
        other = by.get((conf, road, b))
        if variant == a and other is not None:
            word = report_chattering.compare(
                other.chattering_rms_nm, row.chattering_rms_nm, RMS_FLOOR_NM
            )
            out.setdefault(conf, {})[road] = word
    return out


def section_doc(config: CarConfig, cells: Sequence[Cell], measured: Measured) -> CarSection:
    """The results.json ``real_car`` object: configuration, factors, rows and verdict."""
    rows = make_rows(cells, measured)
    confs = list({c.configuration.name: c.configuration for c in cells}.values())
    return CarSection(
        config=config.as_record(),
        timing=TIMING,
        tau_s=TAU_S,
        margin=MARGIN,
        replicas=config.replicas,
        configurations=[
            CarConfiguration(
                name=c.name, factor=c.factor, label=c.label, parts=[p.name for p in c.parts]
            )
            for c in confs
        ],
        unavailable=[
            CarUnavailable(name=f.name, label=f.label, fields=list(f.fields)) for f in unavailable()
        ],
        rows=rows,
        verdict=verdict(rows),
        chattering=chattering_words(rows, "default-fblpid", "default-fbl"),
    )


def group_replicas(runs: Sequence[Mapping[str, Any]]) -> dict[str, list[Mapping[str, Any]]]:
    """{spec key: its replicas' figures in index order} of the runs of
    :func:`tools.study.car.execute`, in any order."""
    out: dict[str, list[Mapping[str, Any]]] = {}
    for run in sorted(runs, key=lambda r: (r["key"], r["index"])):
        out.setdefault(str(run["key"]), []).append(run)
    return out
