r"""The section 'A real car': its rows and the verdict computed from them.

The runs are :mod:`tools.study.car`'s (its factors, configurations and cells); this module turns
their measured figures into :class:`tools.study.car_records.CarRow`\ s, compares FBL+PID with FBL
and with the rule-based ECU per configuration and road, and builds the results.json
``real_car`` object, a :class:`tools.study.car_records.CarSection` (the rule is stated in
:mod:`tools.study.car`'s docstring).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from tools.study import report_chattering
from tools.study.car import MARGIN, TAU_S, TIMING, CarConfig, Cell, unavailable
from tools.study.car_records import (
    CarConfiguration,
    CarRow,
    CarSection,
    CarUnavailable,
    CarVerdict,
    ChatteringWord,
    Survival,
)


def make_rows(cells: Sequence[Cell], measured: Mapping[str, Mapping[str, Any]]) -> list[CarRow]:
    """The rows of ``cells`` from the runs measured by :func:`execute` (by spec key)."""
    rows = []
    for c in cells:
        m = measured[c.spec.key]
        rows.append(
            CarRow(
                configuration=c.configuration.name,
                factor=c.configuration.factor,
                variant=c.variant,
                controller=str(c.spec.stop.controller),
                road=c.road,
                **{k: m[k] for k in _MEASURED},
            )
        )
    return rows


_MEASURED = tuple(
    f.name
    for f in dataclasses.fields(CarRow)
    if f.name not in ("configuration", "factor", "variant", "controller", "road")
)


def _ratio(rows: Sequence[CarRow], configuration: str, variant: str, road: str) -> float | None:
    for r in rows:
        if (r.configuration, r.variant, r.road) == (configuration, variant, road):
            return r.limit_ratio
    return None


def gain(rows: Sequence[CarRow], configuration: str, road: str, a: str, b: str) -> float | None:
    """1 − ratio(a) ÷ ratio(b) in ``configuration`` on ``road`` (None without both runs)."""
    ra, rb = (_ratio(rows, configuration, v, road) for v in (a, b))
    if ra is None or rb is None:
        return None
    return 1.0 - ra / rb


def outcome(value: float) -> str:
    """``advantage``, ``disadvantage`` or ``even`` (see :data:`MARGIN`)."""
    if value >= MARGIN:
        return "advantage"
    if value <= -MARGIN:
        return "disadvantage"
    return "even"


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values)) if values else 0.0


def compare(rows: Sequence[CarRow], a: str, b: str) -> CarVerdict:
    """The verdict of ``a`` against ``b`` (variants) over the rows (module docstring).

    Its ``gains`` are {configuration: {road: gain}}, ``ideal_roads`` the roads with the
    advantage in the ideal car, ``survives_on`` / ``lost_on`` those of them that keep or lose it
    under *all* (both empty without an *all*), ``worse_on`` the other roads, where *all* turns
    it into a disadvantage, ``survives`` ``yes``, ``in part``, ``no``, ``nothing to survive`` or
    ``not tested`` (no *all*), ``decisive`` the factor lowering the gain most, ``erosion``
    {factor: mean loss of gain}, ``flips`` {factor: roads where it alone ends an advantage of
    the ideal car}.
    """
    configs = list(dict.fromkeys(r.configuration for r in rows))
    roads = list(dict.fromkeys(r.road for r in rows))
    gains: dict[str, dict[str, float]] = {}
    for conf in configs:
        per_road = {road: gain(rows, conf, road, a, b) for road in roads}
        gains[conf] = {k: g for k, g in per_road.items() if g is not None}
    ideal = gains.get("ideal", {})
    ideal_roads = [rd for rd, g in ideal.items() if outcome(g) == "advantage"]
    final = gains.get("all")
    survives_on = [
        rd for rd in ideal_roads if final and outcome(final.get(rd, -1.0)) == "advantage"
    ]
    lost_on = [rd for rd in ideal_roads if final is not None and rd not in survives_on]
    worse_on = [rd for rd, g in (final or {}).items()
                if rd not in ideal_roads and outcome(g) == "disadvantage"]  # fmt: skip
    survives: Survival
    if not ideal_roads:
        survives = "nothing to survive"
    elif final is None:
        survives = "not tested"
    else:
        survives = "yes" if not lost_on else "in part" if survives_on else "no"
    basis = ideal_roads or list(ideal)
    erosion: dict[str, float] = {}
    flips: dict[str, list[str]] = {}
    for conf, by_road in gains.items():
        if conf in ("ideal", "all"):
            continue
        erosion[conf] = _mean([ideal[rd] - by_road[rd] for rd in basis if rd in by_road])
        ended = [rd for rd in ideal_roads if outcome(by_road.get(rd, -1.0)) != "advantage"]
        if ended:
            flips[conf] = ended
    decisive = max(erosion, key=lambda k: erosion[k]) if erosion else None
    return CarVerdict(
        a=a,
        b=b,
        gains=gains,
        ideal_roads=ideal_roads,
        survives_on=survives_on,
        lost_on=lost_on,
        worse_on=worse_on,
        survives=survives,
        decisive=decisive,
        erosion=erosion,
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
    ``b``'s by the claim section's rule (:func:`tools.study.report_chattering.compare`:
    ``less``, ``more``, ``similar`` within ±10 %, ``both ≈ 0``)."""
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


def section_doc(
    config: CarConfig, cells: Sequence[Cell], measured: Mapping[str, Mapping[str, Any]]
) -> CarSection:
    """The results.json ``real_car`` object: configuration, factors, rows and verdict."""
    rows = make_rows(cells, measured)
    confs = list({c.configuration.name: c.configuration for c in cells}.values())
    return CarSection(
        config=config.as_record(),
        timing=TIMING,
        tau_s=TAU_S,
        margin=MARGIN,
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
