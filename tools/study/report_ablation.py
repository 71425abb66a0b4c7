"""report.md sections: where the bus's chattering comes from, and the dry-to-ice friction estimate.

The ablation sets, for each road, τ and sample period T, four runs of one controller side by side:
``continuous`` (1 ms, exact), ``zoh-T`` (sampled every T, held, exact measurements), ``zohq-T``
(the same on measurements rounded to the DBC's resolutions) and ``can-T`` (the simulated bus,
which adds the frames' transmission and processing delay and the PressureCmd resolution). The
ratios between neighbours attribute the change to sampling, quantisation and the bus.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from tools.study.records import Mechanism, StudyRun

Row = StudyRun

STEPS = (("zoh", "sampling"), ("zohq", "quantisation"), ("can", "bus"))
CONTROLLERS = (("default-fbl", "FBL"), ("default-fblpid", "FBL+PID"))


def _g(x: float) -> str:
    return f"{x:.3g}"


def _rms(row: Row) -> float:
    return float(row.metrics.chattering_steady.torque.rms_hf_hann_nm)


def _index(rows: Sequence[Row]) -> dict[tuple[str, str, float, str], Row]:
    return {(r.variant, r.road, r.tau_s, r.timing.name): r for r in rows
            if r.group in ("core", "ablation")}  # fmt: skip


@dataclass(frozen=True, slots=True)
class Chain:
    """One controller, road, τ and period T along continuous → zoh-T → zohq-T → can-T."""

    controller: str
    road: str
    tau_s: float
    period_ms: float
    rms: list[float]
    """Steady-window torque RMS above 10 Hz (Hann) of each link [Nm]."""
    distance: list[float]
    """Stopping distance of each link [m]."""


def ablation(rows: Sequence[Row]) -> list[Chain]:
    """One entry per (controller, road, τ, period) with all four runs present."""
    idx = _index(rows)
    periods = sorted({r.timing.period_s for r in rows if r.group == "ablation"})
    out = []
    for variant, label in CONTROLLERS:
        for road in ("dry", "icy", "dry-ice"):
            for tau in sorted({r.tau_s for r in rows}, reverse=True):
                for period in periods:
                    ms = f"{period * 1e3:g}ms"
                    chain = [idx.get((variant, road, tau, "continuous"))]
                    chain += [idx.get((variant, road, tau, f"{s}-{ms}")) for s, _ in STEPS]
                    if any(c is None for c in chain):
                        continue
                    runs = [c for c in chain if c is not None]
                    distance = [c.metrics.stopping_distance_m for c in runs]
                    out.append(Chain(label, road, tau, period * 1e3, [_rms(c) for c in runs],
                                     distance))  # fmt: skip
    return out


def _factor(a: float, b: float) -> float:
    return b / a if a > 0 else (1.0 if b == 0 else math.inf)


def _dominant(entry: Chain) -> str:
    rms = entry.rms
    factors = [abs(math.log(max(_factor(rms[i], rms[i + 1]), 1e-300))) for i in range(3)]
    return STEPS[max(range(3), key=lambda i: factors[i])][1]


def section_ablation(rows: Sequence[Row], mech: Mechanism | None) -> list[str]:
    """Sampling vs quantisation vs bus, and the quantum-gain mechanism."""
    entries = ablation(rows)
    if not entries:
        return []
    out = ["## Where the bus's chattering comes from: sampling, quantisation, bus", ""]
    out.append(
        "Steady-window torque RMS above 10 Hz (Hann) of the same controller along the chain "
        "continuous → zoh (direct loop sampled every T, zero-order hold, exact measurements) → "
        "zohq (the same, measurements rounded to the DBC resolutions) → can (the simulated bus: "
        "adds frame transmission and processing delay and the PressureCmd resolution). Factors "
        "are the ratio to the previous link; *dominant* is the link with the largest |log factor|."
    )
    out += ["", "| controller | road | τ s | T ms | continuous | zoh | zohq | can | × sampling |"
            " × quantisation | × bus | dominant | distance cont / can m |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for e in entries:
        r = e.rms
        f = [_factor(r[i], r[i + 1]) for i in range(3)]
        out.append("| " + " | ".join([
            e.controller, e.road, f"{e.tau_s:g}", f"{e.period_ms:g}",
            *[_g(x) for x in r], *[_g(x) for x in f], _dominant(e),
            f"{e.distance[0]:.2f} / {e.distance[3]:.2f}",
        ]) + " |")  # fmt: skip
    out.append("")
    for label in ("FBL", "FBL+PID"):
        sel = [e for e in entries if e.controller == label]
        if not sel:
            continue
        dom = [_dominant(e) for e in sel]
        parts = [f"{name} in {dom.count(name)}" for _, name in STEPS]
        total = [_factor(e.rms[0], e.rms[3]) for e in sel]
        q = [_factor(e.rms[1], e.rms[2]) for e in sel]
        out.append(
            f"- {label}: continuous → can changes the RMS by ×{_g(min(total))} to "
            f"×{_g(max(total))}; quantisation alone by ×{_g(min(q))} to ×{_g(max(q))}; the "
            f"dominant link is " + ", ".join(parts) + f" of {len(sel)} cases."
        )
    if mech:
        out += ["", *_mechanism(mech)]
    return out


def _mechanism(m: Mechanism) -> list[str]:
    dw = m.wheel_speed_resolution_rad_s
    gains = m.discrete_gain_nm_per_slip
    lines = [
        "### Mechanism: the PID's gain to one wheel-speed quantum", "",
        f"Eq. (23) at high frequency is Kp/ψ = {m.kp:g}/{m.psi:g} = "
        f"{m.hf_gain_nm_per_slip:.0f} Nm per unit slip (Table 1); its backward-Euler first-"
        "sample gain at step T is Kp(Td/T + 1)/(ψTd/T + 1) = "
        + ", ".join(f"{g:.0f} at {k} ms" for k, g in gains.items())
        + f". One WheelSpeed quantum (Δω = {dw:g} rad/s, DBC scale; VehicleSpeed "
        f"{m.vehicle_speed_resolution_m_s:g} m/s) is a slip step r·Δω/v "
        f"(r = {m.wheel_radius_m:g} m):", "",
        "| v m/s | slip quantum | Kp/ψ × quantum Nm | " + " | ".join(
            f"discrete T={k} ms Nm" for k in gains) + " |",
        "|---|---|---|" + "---|" * len(gains),
    ]  # fmt: skip
    for s in m.by_speed:
        lines.append(f"| {s.v_m_s:.2f} | {s.slip_quantum:.3g} | {s.nm_per_quantum:.3g} | "
                     + " | ".join(f"{x:.3g}" for x in s.nm_per_quantum_discrete.values())
                     + " |")  # fmt: skip
    lines += [
        "",
        "FBL's feedback term κe, through 1/g = Jv/r, turns the same quantum into "
        f"κ·J·Δω = {m.fbl_nm_per_quantum:.3g} Nm at every speed (κ = "
        f"{m.kappa_per_s:g} s⁻¹, J = {m.wheel_inertia_kg_m2:g} kg·m²).",
    ]
    return lines


def section_estimated(rows: Sequence[Row]) -> list[str]:
    """Nominal vs estimated friction on the dry-to-ice road."""
    est = [r for r in rows if r.group == "estimated"]
    if not est:
        return []
    out = ["## Dry-to-ice: the nominal friction model against the estimate", ""]
    out.append(
        "The ECU's nominal model keeps μ0 = 0.85 after the road turns to ice; `friction="
        '"estimated"` replaces μ(λ)·Fz in eq. (12) by the force estimated from the vehicle '
        "deceleration (`ecu.estimation`). Same road, timing and actuator in each pair."
    )
    out += ["", "| controller | τ s | timing | friction | distance m | lock | ISE %²·s | "
            "steady RMS>10 Hz Nm | mean Nm |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    lines = []
    for r in est:
        base_variant = "default-" + r.controller
        nom = next((x for x in rows if x.group == "core" and x.variant == base_variant
                    and x.road == r.road and x.tau_s == r.tau_s
                    and x.timing.name == r.timing.name), None)  # fmt: skip
        for row, word in ((nom, "nominal"), (r, "estimated")):
            if row is None:
                continue
            m = row.metrics
            out.append(f"| {row.controller.upper()} | {row.tau_s:g} | "
                       f"{row.timing.name} | {word} | {m.stopping_distance_m:.2f} | "
                       f"{m.lock_fraction:.3f} | {m.ise_pct2_s:.3g} | "
                       f"{_g(m.chattering_steady.torque.rms_hf_hann_nm)} | "
                       f"{m.mean_torque_nm:.0f} |")  # fmt: skip
        if nom is not None:
            a, b = nom.metrics, r.metrics
            d = a.stopping_distance_m - b.stopping_distance_m
            lines.append(
                f"- {r.controller.upper()}, τ = {r.tau_s:g} s, {r.timing.name}: the "
                f"nominal model locks the wheel {100 * a.lock_fraction:.0f} % of the stop "
                f"and stops in {a.stopping_distance_m:.1f} m; the estimate gives "
                f"{100 * b.lock_fraction:.0f} % and {b.stopping_distance_m:.1f} m: nominal "
                f"− estimated = {d:+.1f} m ({100 * d / b.stopping_distance_m:+.0f} %; positive: "
                "the mismatch costs distance the estimate recovers)."
            )
    return [*out, "", *lines]
