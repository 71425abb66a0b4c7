"""PNG figures of the "A real car" section (matplotlib, Agg backend, as :mod:`tools.study.figures`).

- ``car_distance.png``: per road, stopping distance ÷ the closed-form limit of every controller
  under each configuration (grouped bars at the median over the replicas, whiskers from the
  lowest to the highest replica; a locked run's bar is hatched).
- ``car_gain.png``: per comparison of the verdict (FBL+PID against FBL, against the rule-based
  ECU), the gain 1 − ratio(FBL+PID) ÷ ratio(other) per configuration and road (the median over
  the replica pairs, whiskers from the lowest to the highest), with the band ±margin inside
  which the two count as even.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tools.study.car import CONTROLLERS
from tools.study.car_records import CarSection
from tools.study.figures import pyplot

LOCKED_S = 0.1
"""Lock time [s] above which a bar is hatched."""


def _labels() -> dict[str, str]:
    return dict(CONTROLLERS)


def _distance_figure(section: CarSection, path: Path) -> bool:
    rows = section.rows
    roads = list(dict.fromkeys(r.road for r in rows))
    confs = [c.name for c in section.configurations]
    variants = list(dict.fromkeys(r.variant for r in rows))
    if not rows:
        return False
    plt = pyplot()
    fig, axes = plt.subplots(len(roads), 1, figsize=(12, 3.2 * len(roads)), squeeze=False)
    width = 0.8 / max(len(variants), 1)
    x = np.arange(len(confs))
    for ax, road in zip(axes[:, 0], roads, strict=True):
        for i, variant in enumerate(variants):
            by_conf = {r.configuration: r for r in rows if r.road == road and r.variant == variant}
            ratios = np.array([by_conf[c].limit_ratio if c in by_conf else np.nan for c in confs])
            low = np.array([by_conf[c].stopping_distance_min_m / by_conf[c].limit_distance_m
                            if c in by_conf else np.nan for c in confs])  # fmt: skip
            high = np.array([by_conf[c].stopping_distance_max_m / by_conf[c].limit_distance_m
                             if c in by_conf else np.nan for c in confs])  # fmt: skip
            bars = ax.bar(
                x + (i - (len(variants) - 1) / 2) * width,
                ratios,
                width,
                yerr=np.vstack([ratios - low, high - ratios]) if section.replicas > 1 else None,
                error_kw={"elinewidth": 0.6, "capsize": 1.5},
                label=_labels().get(variant, variant),
            )
            for bar, c in zip(bars, confs, strict=True):
                if c in by_conf and by_conf[c].lock_time_s > LOCKED_S:
                    bar.set_hatch("//")
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set_xticks(x, confs, fontsize=8)
        ax.set_ylabel("distance ÷ limit", fontsize=8)
        spread = (
            f"median of {section.replicas} replicas, whiskers lowest–highest; "
            if section.replicas > 1
            else ""
        )
        ax.set_title(
            f"{road}: stopping distance ÷ closed-form limit ({spread}hatched: locks > "
            f"{LOCKED_S:g} s)",
            fontsize=9,
        )
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7, ncol=len(variants))
    fig.tight_layout()
    fig.savefig(path, dpi=75)
    plt.close(fig)
    return True


def _gain_figure(section: CarSection, path: Path) -> bool:
    verdicts = section.verdict
    if not verdicts:
        return False
    plt = pyplot()
    confs = [c.name for c in section.configurations]
    margin = float(section.margin)
    fig, axes = plt.subplots(1, len(verdicts), figsize=(6.5 * len(verdicts), 3.6), squeeze=False)
    labels = _labels()
    for ax, v in zip(axes[0], verdicts, strict=True):
        roads = list(dict.fromkeys(rd for per in v.gains.values() for rd in per))
        x = np.arange(len(confs))
        for road in roads:
            ys = np.array([100.0 * v.gains.get(c, {}).get(road, np.nan) for c in confs])
            spans = [v.gain_ranges.get(c, {}).get(road, [np.nan, np.nan]) for c in confs]
            low = np.array([100.0 * lo for lo, _ in spans])
            high = np.array([100.0 * hi for _, hi in spans])
            yerr = np.vstack([ys - low, high - ys]) if section.replicas > 1 else None
            ax.errorbar(x, ys, yerr=yerr, fmt="-o", ms=4, capsize=2, elinewidth=0.8, label=road)
        ax.axhspan(-100.0 * margin, 100.0 * margin, color="0.85")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_xticks(x, confs, rotation=45, ha="right", fontsize=8)
        ax.set_ylabel("gain in distance ÷ limit [%]", fontsize=8)
        spread = (
            f" (median, whiskers over {section.replicas} replicas)" if section.replicas > 1 else ""
        )
        ax.set_title(f"{labels.get(v.a, v.a)} against {labels.get(v.b, v.b)}{spread}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=75)
    plt.close(fig)
    return True


def make_figures(section: CarSection, out: Path) -> list[str]:
    """Write the section's figures into ``out``; their paths relative to ``out``'s parent."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, draw in (("car_distance.png", _distance_figure), ("car_gain.png", _gain_figure)):
        if draw(section, out / name):
            written.append(f"{out.name}/{name}")
    return written
