"""PNG figures of the study (matplotlib, Agg backend).

- ``traces_<road>_tau<τ>_<timing>.png``: like the paper's Figures 4–15 for FBL (left) and FBL+PID
  (right): vehicle deceleration (dashed) and wheel deceleration r·dω/dt (solid), slip against
  λd (dashed), actual and commanded braking torque.
- ``timing_tau<τ>.png``: per road (dry, icy) a row of torque chattering (steady-window RMS
  above 10 Hz, Hann, log scale; the continuous run sits at period 0) and a row of stopping
  distance, against sample period, latency, jitter and frame loss.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tools.common.presets import TIMINGS
from tools.study.records import StudyRun
from tools.study.rows import FigureTrace

WHEEL_RADIUS_M = 0.3
CONTROLLERS = (("fbl", "FBL"), ("fblpid", "FBL+PID"))


def pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _trace_figure(traces: Mapping[str, FigureTrace], title: str, path: Path) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex="col")
    for col, (ctrl, label) in enumerate(CONTROLLERS):
        tr = traces.get(ctrl)
        if tr is None:
            continue
        t = np.asarray(tr.t_s)
        v = np.asarray(tr.v_m_s)
        wheel = WHEEL_RADIUS_M * np.asarray(tr.omega_rad_s)
        ax = axes[0][col]
        ax.plot(t, -np.gradient(v, t), "--", label="vehicle −dv/dt")
        ax.plot(t, -np.gradient(wheel, t), "-", lw=0.8, label="wheel −r dω/dt")
        ax.set_ylabel("deceleration [m/s²]")
        ax.set_title(f"{label}: {title}")
        ax.legend(fontsize=8)
        ax = axes[1][col]
        ax.plot(t, tr.slip, "-", lw=0.9, label="slip λ")
        ax.plot(t, tr.lambda_d, "--", label="λd (eq. 24)")
        ax.set_ylabel("slip [-]")
        ax.set_ylim(0.0, max(0.4, min(1.05, float(np.max(tr.slip)) + 0.05)))
        ax.legend(fontsize=8)
        ax = axes[2][col]
        ax.plot(t, tr.command_nm, "-", lw=0.6, color="0.6", label="commanded kb·Pb")
        ax.plot(t, tr.torque_nm, "-", lw=1.0, label="actual Tb")
        ax.set_ylabel("braking torque [Nm]")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=8)
    for row in axes[:2]:
        for ax in row:
            ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


_AXES = (
    ("period", "sample period [ms]", ("continuous", "can-1ms", "can-5ms", "can-10ms", "can-20ms")),
    ("latency", "latency per frame [ms]", ("can-10ms", "can-10ms-lat2ms", "can-10ms-lat5ms")),
    ("jitter", "jitter bound [ms]", ("can-10ms", "can-10ms-jit1ms", "can-10ms-jit2ms")),
    ("loss", "frame loss [%]", ("can-10ms", "can-10ms-loss1", "can-10ms-loss5")),
)


def _x(kind: str, name: str) -> float:
    t = TIMINGS[name]
    return {
        "period": t.period_s * 1e3,
        "latency": t.latency_s * 1e3,
        "jitter": t.jitter_s * 1e3,
        "loss": t.drop_rate * 100.0,
    }[kind]


def _points(
    rows: Sequence[StudyRun],
    kind: str,
    names: Sequence[str],
    ctrl: str,
    road: str,
    tau: float,
) -> list[tuple[float, StudyRun]]:
    pts = []
    for name in names:
        for r in rows:
            got = (r.group, r.variant, r.road, r.tau_s, r.timing.name)
            if got == ("core", "default-" + ctrl, road, tau, name):
                pts.append((_x(kind, name), r))
    return pts


def _timing_figure(rows: Sequence[StudyRun], tau: float, path: Path) -> bool:
    """Rows per road (dry, icy): steady-window torque RMS above 10 Hz (log) and distance."""
    plt = pyplot()
    roads = [rd for rd in ("dry", "icy") if any(r.road == rd for r in rows)]
    if not roads:
        return False
    fig, axes = plt.subplots(2 * len(roads), 4, figsize=(15, 3.3 * 2 * len(roads)), squeeze=False)
    drew = False
    for i, road in enumerate(roads):
        top, bottom = axes[2 * i], axes[2 * i + 1]
        for col, (kind, xlabel, names) in enumerate(_AXES):
            for ctrl, label in CONTROLLERS:
                pts = _points(rows, kind, names, ctrl, road, tau)
                if len(pts) < 2:
                    continue
                drew = True
                xs = [p[0] for p in pts]
                rms = [max(r.metrics.chattering_steady.torque.rms_hf_hann_nm, 1e-7) for _, r in pts]
                top[col].semilogy(xs, rms, "-o", label=label)
                distance = [r.metrics.stopping_distance_m for _, r in pts]
                bottom[col].plot(xs, distance, "-o", label=label)
            top[col].set_title(f"{road}, τ = {tau:g} s: against {kind}", fontsize=9)
            top[col].set_ylabel("steady Tb RMS>10 Hz [Nm]", fontsize=8)
            bottom[col].set_ylabel("stopping distance [m]", fontsize=8)
            bottom[col].set_xlabel(xlabel, fontsize=8)
            for ax in (top[col], bottom[col]):
                ax.grid(alpha=0.3)
                if ax.get_legend_handles_labels()[0]:
                    ax.legend(fontsize=7)
    fig.tight_layout()
    if drew:
        fig.savefig(path, dpi=75)
    plt.close(fig)
    return drew


def make_figures(
    rows: Sequence[StudyRun],
    traces: Mapping[str, FigureTrace],
    out: Path,
) -> list[str]:
    """Write every figure into ``out``; returns their paths relative to ``out``'s parent."""
    out.mkdir(parents=True, exist_ok=True)
    written: list[str] = []
    groups: dict[tuple[str, float, str], dict[str, FigureTrace]] = {}
    for r in rows:
        tr = traces.get(r.key)
        if tr is None:
            continue
        key = (r.road, r.tau_s, r.timing.name)
        groups.setdefault(key, {})[r.controller] = tr
    for (road, tau, timing), by_ctrl in sorted(groups.items()):
        name = f"traces_{road}_tau{tau:g}_{timing}.png"
        _trace_figure(by_ctrl, f"{road}, τ = {tau:g} s, {timing}", out / name)
        written.append(f"{out.name}/{name}")
    for tau in sorted({r.tau_s for r in rows if r.group == "core"}, reverse=True):
        name = f"timing_tau{tau:g}.png"
        if _timing_figure(rows, tau, out / name):
            written.append(f"{out.name}/{name}")
    return written
