"""report.md: the study's results beside the paper's, every statement computed from the runs.

Verdict rule per paper cell (:func:`verdict`): *impossible under the model* when the printed
number violates a bound this run computes (distance below the actuator-limited distance, ISE of
a ratio above the stop's duration, ∫Tb² below (∫Tb dt)²/t_stop, a mean torque above the
lock-free torque); otherwise *reproduced* when ours is within :data:`TOLERANCE` of it, else *not
reproduced*. ISE and ∫Tb² are also compared under the reading the model fits (%²·s, ×10⁶),
the effective torque as a peak; their verdict then names both, the impossibility as printed
first whenever a bound shows it, whether or not the other reading is reproduced
(:func:`_rescaled`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from tools.common.metrics import RunMetrics
from tools.common.presets import TIMINGS
from tools.common.records import ABSENT
from tools.common.shown import shown_beside
from tools.study import (
    paper,
    report_ablation,
    report_car,
    report_chattering,
    report_control,
    report_security,
)
from tools.study.records import StudyResults, StudyRun, find_run
from tools.study.rows import FigureTrace

TOLERANCE = 0.10
"""Relative distance within which a paper number counts as reproduced."""

Row = StudyRun


def _difference_pct(ours: float, printed: float) -> float:
    """(ours − printed) ÷ printed, in % (a printed number is never 0)."""
    return 100.0 * (ours - printed) / printed


def _within(difference_pct: float, tol: float = TOLERANCE) -> bool:
    """The one rule of *reproduced*: a relative difference [%] within ``tol``."""
    return abs(difference_pct) <= 100.0 * tol


def close(ours: float, printed: float, tol: float = TOLERANCE) -> bool:
    """True when ``ours`` is within ``tol`` (relative) of ``printed``."""
    return _within(_difference_pct(ours, printed), tol)


def _rel(ours: float, printed: float) -> str:
    """(ours − printed) ÷ printed in %, beside the verdict of :func:`close`: whole per cent, or
    the decimals it takes to be within :data:`TOLERANCE` exactly when ours is (−10.4 % is not
    shown as −10 % beside *not reproduced*); both decide by :func:`_within` of the same
    difference, so they agree at the boundary too."""
    (text,) = shown_beside([_difference_pct(ours, printed)], _within, 0)
    return f"{'' if text.startswith('-') else '+'}{text} %"


def _rescaled(impossible: str, is_impossible: bool, reading: str, fits: bool) -> str:
    """The verdict of a number compared under another reading than printed (ISE in %²·s,
    ∫Tb² as ×10⁶, the effective torque as a peak): the impossibility as printed, when a bound
    shows it, always comes first, whether or not the other reading then fits."""
    compared = f"reproduced {reading}" if fits else "not reproduced"
    if not is_impossible:
        return compared
    return f"{impossible}; {compared if fits else f'not reproduced {reading}'}"


def verdict(item: paper.PaperValue, row: Row) -> tuple[str, str]:
    """(verdict, reason) of one printed number against our run ``row`` (see module docstring)."""
    p = item.value
    q = item.quantity
    m, b = row.metrics, row.bounds
    if q == "stopping_distance_m":
        ours, bound = m.stopping_distance_m, b.actuator_limit_distance_m
        if p < bound:
            return "impossible under the model", (
                f"{p:g} m < {bound:.1f} m, the shortest stop behind a τ = {row.tau_s:g} s "
                f"actuator (closed-form limit without actuator {b.limit_distance_m:.1f} m"
                "; the wheel's spin-down keeps the bound conservative; it neglects bearing drag, "
                "extra braking torque of about 6 N m at 80 km/h, with which it is a few cm "
                "shorter: plant.limits)"
            )
        ok = close(ours, p)
        return ("reproduced" if ok else "not reproduced"), f"ours {ours:.1f} m ({_rel(ours, p)})"
    if q == "ise":
        t_stop, ratio, pct = m.stopping_time_s, m.ise, m.ise_pct2_s
        head = ""
        if p > t_stop:
            head = f"as a ratio impossible ({p:g} > t_stop = {t_stop:.2f} s ≥ ISE); "
        word = _rescaled("impossible under the model (as a ratio)", p > t_stop,
                         "in %²·s", close(pct, p))  # fmt: skip
        return word, head + f"ours {ratio:.4g} s = {pct:.4g} %²·s ({_rel(pct, p)} in %²·s)"
    if q == "integral_torque_sq":
        ours, t_stop = m.integral_torque_sq, m.stopping_time_s
        floor = m.torque_impulse_nm_s**2 / t_stop
        printed = p * paper.TORQUE_SQ_PRINTED_SCALE
        alt = p * 10.0 * paper.TORQUE_SQ_PRINTED_SCALE
        head = ""
        if printed < floor:
            head = f"×10⁵ impossible: {printed:.3g} < (∫Tb dt)²/t_stop = {floor:.3g} N²m²s; "
        word = _rescaled("impossible as printed (×10⁵)", printed < floor, "as ×10⁶",
                         close(ours, alt))  # fmt: skip
        return word, head + f"ours {ours:.4g} N²m²s = {ours / alt * p:.3f} ×10⁶ ({_rel(ours, alt)})"
    # effective braking torque
    mean, peak, lock_free = m.mean_torque_nm, m.peak_torque_nm, b.lock_free_torque_nm
    figures = f"mean {mean:.0f} Nm, peak {peak:.0f} Nm"
    head = ""
    if p > lock_free:
        # Impossible as a mean whatever our mean is (a mean near it would itself be suspect):
        # the printed number can only be read as a peak.
        head = f"as a mean impossible ({p:.0f} Nm > lock-free {lock_free:.0f} Nm); "
    elif close(mean, p):
        return "reproduced (mean)", figures
    word = _rescaled("impossible as a mean", p > lock_free, "as peak", close(peak, p))
    return word, head + figures


def _core(rows: Sequence[Row], variant: str, road: str, tau: float, timing: str) -> Row | None:
    return find_run(rows, "core", variant, road, tau, timing)


def _ours(quantity: paper.Quantity, m: RunMetrics) -> tuple[str, str]:
    """Our value of ``quantity`` in the paper's units and in SI units (the table's two kinds of
    "ours" cells), the effective torque as the mean in the first and as mean and peak in the
    second."""
    if quantity == "ise":
        return f"{m.ise_pct2_s:.4g} (%²·s)", f"{m.ise:.4g} s (λ ratio)"
    if quantity == "integral_torque_sq":
        scaled = m.integral_torque_sq / paper.TORQUE_SQ_PRINTED_SCALE
        return f"{scaled:.3f} (×10⁵)", f"{m.integral_torque_sq:.4g} N²m²s"
    if quantity == "stopping_distance_m":
        return f"{m.stopping_distance_m:.1f}", f"{m.stopping_distance_m:.2f} m"
    mean, peak = m.mean_torque_nm, m.peak_torque_nm
    return f"{mean:.0f} (mean)", f"mean {mean:.0f} / peak {peak:.0f} Nm"


def _printed(item: paper.PaperValue) -> str:
    """The 'paper' cell: the number as printed, or a value the paper does not print marked as
    implied by its text, with how, to the precision of that text."""
    if not item.implied_by:
        return f"{item.value:g} {item.unit}"
    return f"≈ {item.value:.0f} {item.unit} (not printed; {item.implied_by})"


def _empty_reason(rows: Sequence[Row], road: str, taus: Sequence[float]) -> str:
    """Why :func:`paper_table` has no line for ``road``: the configuration lacks a run."""
    core = [r for r in rows if r.group == "core"]
    if not any(r.road == road for r in core):
        return f"the configuration's `roads` has no {road} road"
    on_road = [r for r in core if r.road == road]
    if not any(r.timing.name == "continuous" for r in on_road):
        return f"`core_timings` has no `continuous` timing (the {road} runs are all on the bus)"
    ref_tau = 0.3 if 0.3 in taus else taus[0]
    return (
        f"no continuous {road} run of `default-fbl` or `default-fblpid` at τ = {ref_tau:g} s "
        "(`core_variants`, `tau_s`)"
    )


def paper_table(rows: Sequence[Row], road: str, taus: Sequence[float]) -> list[str]:
    """Table 3 (dry) or 4 (icy) side by side with ours, one line per printed number.

    Without a run to compare (no continuous core run on ``road``), one line saying why instead.
    """
    if not taus:
        return ["*Nothing to compare: this study has no core runs.*"]
    ref_tau = 0.3 if 0.3 in taus else taus[0]
    other = [t for t in taus if t != ref_tau]
    head = f"| index | controller | paper | ours τ={ref_tau:g} s (paper units) | ours (SI) |"
    head += (
        "".join(f" ours τ={t:g} s |" for t in other) + f" verdict (τ = {ref_tau:g} s) | reason |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for item in paper.VALUES:
        if item.road != road:
            continue
        variant = "default-" + item.controller
        row = _core(rows, variant, road, ref_tau, "continuous")
        if row is None:
            continue
        word, reason = verdict(item, row)
        cells = [item.quantity, item.controller.upper(), _printed(item),
                 *_ours(item.quantity, row.metrics)]  # fmt: skip
        for t in other:
            alt = _core(rows, variant, road, t, "continuous")
            cells.append(_ours(item.quantity, alt.metrics)[1] if alt else "–")
        cells += [f"**{word}**", reason]
        lines.append("| " + " | ".join(cells) + " |")
    if len(lines) == 2:
        return [f"*Nothing to compare: {_empty_reason(rows, road, taus)}.*"]
    return lines


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def _metric_row(row: Row, label: str) -> str:
    m = row.metrics
    ct, cc = m.chattering_steady.torque, m.chattering_steady.command
    full = m.chattering.torque
    fr = row.frames
    return "| " + " | ".join([
        label, f"{m.stopping_distance_m:.2f}", f"{row.limit_ratio:.3f}",
        _fmt(m.ise_pct2_s), f"{m.mean_torque_nm:.0f}", f"{m.peak_torque_nm:.0f}",
        _fmt(full.rms_hf_hann_nm), _fmt(ct.rms_hf_hann_nm), _fmt(ct.tv_per_s),
        _fmt(ct.reversals_per_s), _fmt(cc.rms_hf_hann_nm), _fmt(cc.tv_per_s),
        f"{m.lock_fraction:.3f}",
        "–" if fr is None else str(fr.dropped),
        "–" if fr is None else f"{fr.rejected_ecu} · {fr.rejected_plant}",
    ]) + " |"  # fmt: skip


METRIC_HEAD = [
    "| run | distance m | ÷ limit | ISE %²·s | mean Nm | peak Nm | torque RMS>10Hz full Nm | "
    "steady: torque RMS>10Hz Nm | torque TV Nm/s | reversals/s | cmd RMS>10Hz Nm | "
    "cmd TV Nm/s | lock | dropped | rejected ECU · plant |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
]


DEFINITIONS = """\
- **stopping distance / time**: from 80 km/h (t = 0, brake applied, λd(0) = 0) to the instant
  the vehicle speed falls to 4 km/h (located inside the integration step).
- **ISE** ∫(λ − λd)² dt over [0, t_stop], trapezoidal on the plant's 1 ms samples, λ the true
  slip as a ratio (unit s) and ×10⁴ with λ in percent (%²·s). λd is eq. (24)'s closed form from
  t = 0 in every run (the desired trajectory, independent of when the ECU's own copy starts).
- **∫Tb² dt** (N²m²s), **mean torque** ∫Tb dt / t_stop and **peak torque** of the actuator's
  actual torque Tb.
- **impulse residual**: relative residual of ∫Tb dt = r[m(v0 − v_end) − C∫v² dt] − B∫ω dt +
  J(ω0 − ω_end) over the run (`plant.limits.torque_impulse_residual`).
- **chattering**, for the actual torque Tb and for the commanded torque (kb·Pb as the actuator
  receives it, a step signal), over two windows: *full* t ∈ [0.5 s, t_stop] and
  *steady* t ∈ [1.0 s, t_stop − 0.1 s]. The steady window leaves out the braking transient: λd
  is within 0.1 % of λc from ln(1000)/10 = 0.69 s, the τ = 0.3 s actuator's step response is
  down to e^(−1/0.3) = 3.6 % at 1 s (the time of each run's peak torque, its first overshoot, is
  printed with the headline), and the last 0.1 s holds the last, partial control period and the
  interpolated 4 km/h crossing. The signal is resampled to a uniform 1 ms grid (linear
  interpolation for Tb, zero-order hold for the command) and its least-squares line removed;
  **RMS above 10 Hz** = √(Σ over rFFT bins with f > 10 Hz of w·|X_k|²/(N² · mean(h²))) (Parseval,
  w = 2 except DC/Nyquist) after a **Hann taper h** (mean(h²) ≈ 3/8), so that the window's end
  discontinuities do not leak a slow transient above 10 Hz (sidelobes fall as 1/f³, not 1/f; the
  untapered value stays in results.json as `rms_hf_nm`); **TV/s** = Σ|ΔT| on the grid ÷ window
  length; **reversals/s** = direction changes whose swing from the previous turning point
  exceeds 5 Nm, ÷ window length. Metric tables show the full-window RMS and the steady-window
  rest.
- **lock**: fraction of [0, t_stop] with λ > 0.9.
- **÷ limit**: stopping distance ÷ the closed-form minimum with μ = μ0 and drag
  d = m/(2C)·ln[(μ0 m g + C v1²)/(μ0 m g + C v2²)]; on dry→ice piecewise at the change
  (15 m, by distance): the dry closed form inverted for the speed there, then the icy one
  (`plant.limits.road_min_stopping_distance_m`). The *actuator bound* additionally starts the
  torque at 0 behind τ (Tb ≤ 1200(1 − e^(−t/τ))), with the same change of surface.
- **lock-free torque**: the largest torque the wheel carries at the friction peak λ0 without
  running into lock, r μ0 Fz + J(1 − λ0)(μ0 Fz + C v²)/(m r) − B ω, maximised over the speeds of
  the stop and the surfaces of its road.
- **dropped**: frames of every message lost before the bus over the run (never sent:
  results.json's `sent` counts the transmissions); **rejected ECU · plant**: frames the ECU's
  receive supervision rejected · commands the plant's receive checks rejected (a command
  counter jump after lost commands is the plant's); continuous runs have no bus (–).
"""


def _timing_label(name: str) -> str:
    t = TIMINGS.get(name)
    if t is None or t.continuous:
        return name
    bits = [f"T={t.period_s * 1e3:g} ms"]
    if t.latency_s:
        bits.append(f"latency {t.latency_s * 1e3:g} ms")
    if t.jitter_s:
        bits.append(f"jitter ≤{t.jitter_s * 1e3:g} ms")
    if t.drop_rate:
        bits.append(f"loss {t.drop_rate * 100:g} %")
    if t.bus_load:
        bits.append(f"bus load {t.bus_load * 100:g} %")
    return f"{name} ({', '.join(bits)})"


def _section_paper(rows: Sequence[Row], taus: Sequence[float]) -> list[str]:
    out = ["## Tables 3 and 4 against this run", ""]
    out.append(
        f"Verdict rule: *impossible under the model* when the printed number breaks a bound "
        f"computed in this run (reason given); *reproduced* when ours is within "
        f"{TOLERANCE * 100:g} % of it; otherwise *not reproduced*. ISE and ∫Tb² are compared "
        f"in %²·s and as ×10⁶, the effective torque as a peak; when the printed reading "
        f"breaks a bound the verdict says so first, whether or not that other reading is "
        f"reproduced. Ours: continuous timing, default structure, λ0 and κ as in the "
        f"open-parameter section. 'Effective braking torque' is from the section 5 text (FBL "
        f"values implied by its '1 %'/'1.5 %')."
    )
    for road, title in (("dry", paper.TABLE_3), ("icy", paper.TABLE_4)):
        out += ["", f"### {title}", "", *paper_table(rows, road, taus)]
    out.append("")
    for road, label in (("dry", "high"), ("icy", "low")) if taus else ():
        p_fbl = paper.value("stopping_distance_m", "fbl", road)
        p_pid = paper.value("stopping_distance_m", "fblpid", road)
        ref_tau = 0.3 if 0.3 in taus else taus[0]
        a = _core(rows, "default-fbl", road, ref_tau, "continuous")
        b = _core(rows, "default-fblpid", road, ref_tau, "continuous")
        if p_fbl and p_pid and a and b:
            pg = 100 * (p_fbl.value - p_pid.value) / p_fbl.value
            da, db = a.metrics.stopping_distance_m, b.metrics.stopping_distance_m
            og = 100 * (da - db) / da
            out.append(
                f"- {label}-friction improvement of FBL+PID over FBL in stopping distance: paper "
                f"{pg:.1f} % (printed {p_fbl.value:g} → {p_pid.value:g} m), ours {og:.1f} % "
                f"(τ = {ref_tau:g} s)."
            )
    i3 = [paper.value("ise", c, "icy") for c in ("fbl", "fblpid")]
    if i3[0] and i3[1]:
        word = "lower" if i3[1].value < i3[0].value else "higher"
        out.append(
            f"- The paper's own Table 4 gives FBL+PID a {word} ISE than FBL "
            f"({i3[1].value:g} vs {i3[0].value:g}), while its text says the hybrid records lower "
            f"ISE values in both tables."
        )
    return out


def _section_timing(rows: Sequence[Row], taus: Sequence[float]) -> list[str]:
    out = ["## Timing sensitivity (core runs)", ""]
    ran = dict.fromkeys(r.timing.name for r in rows if r.group == "core")
    names = [n for n in TIMINGS if n in ran] + [n for n in ran if n not in TIMINGS]
    out.append("Timings: " + "; ".join(_timing_label(n) for n in names) + ".")
    out.append(
        "Latency and jitter apply to every message, so the sensor-to-actuator loop sees both the "
        "WHEEL_SPEED frame's and the BRAKE_PRESSURE_CMD frame's; loss is independent per frame "
        "of every message; the ECU is event-triggered (one step per WHEEL_SPEED)."
    )
    for road in ("dry", "icy", "dry-ice"):
        for tau in taus:
            sel = [r for r in rows if r.group == "core" and r.road == road and r.tau_s == tau]
            if not sel:
                continue
            out += ["", f"### {road}, τ = {tau:g} s", "", *METRIC_HEAD]
            for r in sel:
                out.append(_metric_row(r, f"{r.controller.upper()} {r.timing.name}"))
            worst = max(sel, key=lambda r: r.metrics.stopping_distance_m)
            out.append(
                f"\nLongest stop here: {worst.controller.upper()} at {worst.timing.name}"
                f", {worst.metrics.stopping_distance_m:.2f} m ({worst.limit_ratio:.3f} × limit)."
            )
    return out


#: The sections that list the runs of one matrix group as metric rows, in the report's order:
#: the group, the section's title and the note under it.
_GROUP_SECTIONS = (
    (
        "variant",
        "Variants and baselines",
        "printed-eq12: FBL built on eq. (12) as printed; structure-b/-c: PID replaces κe / is "
        "added to it in the virtual input; antiwindup: conditional integration; no-abs: the "
        "driver's 150 bar passes through; pi, rule: baselines.",
    ),
    (
        "sensitivity",
        "Open parameters: λ0 and κ (continuous timing)",
        "The paper gives neither λ0 (the friction peak's slip; default 0.2, applied to the road "
        "and to the ECU's model alike) nor κ (eq. 16; default 50 s⁻¹). PID structure: see "
        "structure-b/-c above.",
    ),
)


def _section_other(rows: Sequence[Row], group: str, title: str, note: str) -> list[str]:
    sel = [r for r in rows if r.group == group]
    if not sel:
        return []
    out = [f"## {title}", "", note, "", *METRIC_HEAD]
    for r in sel:
        label = f"{r.variant} {r.road} τ={r.tau_s:g} {r.timing.name}"
        if group == "sensitivity":
            label = f"{r.variant} {r.road} τ={r.tau_s:g} λ0={r.lambda0:g} κ={r.kappa:g}"
        out.append(_metric_row(r, label))
    return out


def _section_sanity(rows: Sequence[Row]) -> list[str]:
    worst = max(abs(r.impulse_residual) for r in rows)
    below = [r.key for r in rows if r.metrics.stopping_distance_m < r.bounds.limit_distance_m]
    unstopped = [r.key for r in rows if not r.stopped]
    return [
        "## Model checks", "",
        f"- Largest |torque impulse identity residual| over all {len(rows)} runs: {worst:.2e}.",
        f"- Runs shorter than the closed-form distance limit: {len(below)}"
        + (f" ({', '.join(below)})" if below else "") + ".",
        f"- Runs that did not reach 4 km/h within the time limit: {len(unstopped)}"
        + (f" ({', '.join(unstopped)})" if unstopped else "") + ".",
    ]  # fmt: skip


def render(
    doc: StudyResults,
    figure_files: Sequence[str],
    traces: Mapping[str, FigureTrace] | None = None,
    car_figures: Sequence[str] = (),
) -> str:
    """The whole report.md from a results document (results.json's content; the rows of
    ``brake-study --realtime`` have a section of their own, :mod:`tools.study.report_realtime`).

    ``traces`` (the runs' decimated traces by key) feed the control facts' chattering onset;
    without them that table makes its own four runs. ``car_figures``: the figures of the
    section 'A real car' (:func:`tools.study.figures_car.make_figures`), shown in it."""
    rows = [r for r in doc.runs if isinstance(r, StudyRun)]
    taus = sorted({r.tau_s for r in rows if r.group == "core"}, reverse=True)
    v = doc.versions
    lines = [
        "# Chattering study: FBL vs FBL+PID, continuous and behind a simulated CAN bus", "",
        f"{len(rows)} runs, seed {doc.seed}, wall time {doc.wall_time_s:.1f} s"
        + (" (--quick)" if doc.quick else "") + ". Versions: "
        + ", ".join(f"{k} {val}" for k, val in v.items()) + ".", "",
        "Paper: John & Pedro, Acta Polytechnica Hungarica 10(1), 2013, Tables 3–4, Figures 4–15. "
        "Model: the corrected one of docs/ERRATA.md (eq. 6 with +, corrected eq. 12, "
        "Pb = Tb*/kb).",
        "", "## Metrics", "", DEFINITIONS,
    ]  # fmt: skip
    lines += [*_section_paper(rows, taus), ""]
    lines += [*report_chattering.section_claim(rows), ""]
    lines += [*report_ablation.section_ablation(rows, doc.mechanism), ""]
    lines += [*_section_timing(rows, taus), ""]
    lines += [*report_ablation.section_estimated(rows), ""]
    for group, title, note in _GROUP_SECTIONS:
        lines += [*_section_other(rows, group, title, note), ""]
    lines += [*_section_sanity(rows), ""]
    if any(r.group == report_control.GROUP for r in rows):
        lines += [*report_control.section_control(rows, traces), ""]
    security = report_security.section(doc.security)
    if security:
        lines += [*security, ""]
    real_car = report_car.section(None if doc.real_car is ABSENT else doc.real_car, car_figures)
    if real_car:
        lines += [*real_car, ""]
    if figure_files:
        lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figure_files] + [""]
    return "\n".join(lines)


def headline(doc: StudyResults) -> list[str]:
    """A few lines for stderr: the paper's four stopping distances beside ours, the claim."""
    rows = [r for r in doc.runs if isinstance(r, StudyRun)]
    out = []
    for road in ("dry", "icy"):
        for ctrl in ("fbl", "fblpid"):
            item = paper.value("stopping_distance_m", ctrl, road)
            cells = []
            for tau in (0.3, 0.03):
                row = _core(rows, "default-" + ctrl, road, tau, "continuous")
                if row is not None:
                    cells.append(f"τ={tau:g}: {row.metrics.stopping_distance_m:.1f} m")
            if item and cells:
                out.append(
                    f"{road} {ctrl.upper()}: paper {item.value:g} m, ours " + ", ".join(cells)
                )
    out += report_chattering.headline(rows)
    out.append(report_chattering.conclusion(rows))
    return out


def render_partial(doc: StudyResults) -> str:
    """The report.md of a study cut short (``doc.stopped_by`` set): what stopped it, the runs
    that finished and those that did not, and no verdict, table or figure (they compare runs
    that did not all run). A complete study's report is :func:`render`."""
    how = f"an error ({doc.error})" if doc.stopped_by == "error" else str(doc.stopped_by)
    not_run = doc.runs_not_run if isinstance(doc.runs_not_run, list) else []
    rows = [r for r in doc.runs if isinstance(r, StudyRun)]
    lines = [
        f"# Chattering study: partial, stopped by {how}", "",
        f"The study was cut short: {len(rows)} runs finished, {len(not_run)} did not "
        f"(seed {doc.seed}" + (", --quick" if doc.quick else "") + "). results.json holds the "
        "finished runs, its `stopped_by` and `runs_not_run` say how it stopped and which runs "
        "are missing. This report draws no verdict: run the study to its end for one.", "",
        "## Finished runs", "",
        *(f"- `{r.key}`" for r in rows), *([] if rows else ["(none)"]), "",
        "## Not run", "",
        *(f"- `{key}`" for key in not_run), "",
    ]  # fmt: skip
    if doc.security.cases:
        lines += [f"{len(doc.security.cases)} attack cases finished (results.json).", ""]
    return "\n".join(lines)
