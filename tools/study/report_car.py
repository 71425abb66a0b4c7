"""report.md section "A real car": the factor matrix's rows and its verdict, in words computed
from the results.json ``real_car`` object, a :class:`tools.study.car_records.CarSection`
(:mod:`tools.study.car` states the verdict's rules)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from tools.study.car import CONTROLLERS
from tools.study.car_records import CarRow, CarSection, CarVerdict
from tools.study.car_verdict import outcome


def _label(variant: str) -> str:
    return dict(CONTROLLERS).get(variant, variant)


def _pct(x: float) -> str:
    return f"{100.0 * x:+.1f} %"


def _gains(per_road: Mapping[str, float], roads: Sequence[str]) -> str:
    return ", ".join(f"{rd} {_pct(per_road[rd])}" for rd in roads if rd in per_road)


def sentence(v: CarVerdict, labels: Mapping[str, str]) -> str:
    """The verdict of one comparison (:func:`tools.study.car_verdict.compare`) in words."""
    a, b = _label(v.a), _label(v.b)
    ideal, final = v.gains.get("ideal", {}), v.gains.get("all")
    survives = v.survives
    if survives == "nothing to survive":
        text = (
            f"{a} has no advantage over {b} to survive: in the ideal car the gains are "
            f"{_gains(ideal, list(ideal))}"
        )
        if final is not None:
            text += f"; with all factors {_gains(final, list(final))}"
        text += "."
    elif survives == "not tested":
        text = (
            f"{a}'s advantage over {b} (ideal car: {_gains(ideal, v.ideal_roads)}) is not "
            "tested together: no factor of *all* is available."
        )
    else:
        assert final is not None
        head = {
            "yes": "survives a real car",
            "in part": "survives a real car only in part",
            "no": "does not survive a real car",
        }[survives]
        text = f"**{a}'s advantage over {b} {head}**: ideal car {_gains(ideal, v.ideal_roads)}"
        text += f"; all factors {_gains(final, v.ideal_roads)}"
        if v.lost_on:
            text += f" (lost on {', '.join(v.lost_on)})"
        text += "."
    if final is not None and v.worse_on:
        text += (f" Where the ideal car has no advantage, all factors make {a} worse than {b}: "
                 f"{_gains(final, v.worse_on)}.")  # fmt: skip
    decisive = v.decisive
    if decisive is not None:
        loss = v.erosion[decisive]
        basis = ", ".join(v.ideal_roads) or "all roads"
        if loss <= 0.0:
            text += f" No single factor lowers the gain (mean over {basis})."
        else:
            text += (
                f" The factor that decides it: **{decisive}** ({labels.get(decisive, decisive)}"
                f"), lowering the gain by {100.0 * loss:.1f} points on average over {basis}"
            )
            ended = v.flips.get(decisive)
            text += f"; alone it ends the advantage on {', '.join(ended)}." if ended else "."
        others = [f for f in v.flips if f != decisive]
        if others:
            text += (
                " Alone, "
                + "; ".join(f"{f} ends it on {', '.join(v.flips[f])}" for f in others)
                + "."
            )
    return text


def _chattering(section: CarSection, conf: str, road: str) -> str:
    word = section.chattering.get(conf, {}).get(road)
    by = {r.variant: r for r in section.rows if (r.configuration, r.road) == (conf, road)}
    fbl, pid = by.get("default-fbl"), by.get("default-fblpid")
    if word is None or fbl is None or pid is None:
        return "–"
    return f"{word} ({pid.chattering_rms_nm:.3g} vs {fbl.chattering_rms_nm:.3g} Nm)"


def chattering_sentence(words: Mapping[str, Mapping[str, str]]) -> str:
    """How often FBL+PID's torque chatters less or more than FBL's, in the ideal car and with
    the real-car factors."""
    if not words:
        return "FBL+PID's chattering against FBL: not compared (either did not run)."
    parts = []
    for title, confs in (
        ("ideal car", ["ideal"]),
        ("with a real-car factor", [c for c in words if c != "ideal"]),
    ):
        cells = [w for c in confs for w in words.get(c, {}).values()]
        if cells:
            tally = ", ".join(f"{cells.count(w)} {w}" for w in dict.fromkeys(cells))
            parts.append(f"{title}: {tally} (of {len(cells)} roads × configurations)")
    return "FBL+PID's torque chattering against FBL's: " + "; ".join(parts) + "."


def _gain_table(section: CarSection) -> list[str]:
    verdicts = section.verdict
    head = (
        "| configuration | road |"
        + "".join(f" FBL+PID over {_label(v.b)} |" for v in verdicts)
        + " FBL+PID's chattering vs FBL |"
    )
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    roads = list(dict.fromkeys(r.road for r in section.rows))
    for conf in (c.name for c in section.configurations):
        for road in roads:
            cells = [conf, road]
            for v in verdicts:
                g = v.gains.get(conf, {}).get(road)
                cells.append("–" if g is None else f"{_pct(g)} ({outcome(g)})")
            cells.append(_chattering(section, conf, road))
            out.append("| " + " | ".join(cells) + " |")
    return out


def _cell(r: CarRow) -> str:
    text = f"{r.limit_ratio:.3f} · {r.lock_time_s:.2f} s · {100.0 * r.chattering_fraction:.1f} %"
    if r.estimation_rms_m_s is not None and r.estimation_worst_m_s is not None:
        text += f" · est. {r.estimation_rms_m_s:.2f}/{r.estimation_worst_m_s:.2f} m/s"
    return text if r.stopped else text + " (not stopped)"


def _road_table(section: CarSection, road: str) -> list[str]:
    variants = list(dict.fromkeys(r.variant for r in section.rows))
    head = "| configuration | " + " | ".join(_label(v) for v in variants) + " |"
    out = [head, "|" + "---|" * (len(variants) + 1)]
    for conf in (c.name for c in section.configurations):
        by = {r.variant: r for r in section.rows if (r.configuration, r.road) == (conf, road)}
        out.append(
            "| " + " | ".join([conf, *(_cell(by[v]) if v in by else "–" for v in variants)]) + " |"
        )
    return out


def section(doc_section: CarSection | None, figures: Sequence[str] = ()) -> list[str]:
    """The section's lines; none without a ``real_car`` object (an older results.json).

    ``figures``: the section's figure files (:func:`tools.study.figures_car.make_figures`),
    relative to the report."""
    if doc_section is None:
        return []
    rows = doc_section.rows
    labels = {c.name: c.label for c in doc_section.configurations}
    out = ["## A real car", ""]
    out.append(
        f"Every controller on every road behind the simulated CAN bus ({doc_section.timing}: "
        f"WHEEL_SPEED every 10 ms, event-triggered ECU) with the fast actuator "
        f"(τ = {doc_section.tau_s:g} s), in the ideal car of the reproduction and with each "
        "real-car factor alone, then together. Configurations:"
    )
    out += [""] + [f"- **{c.name}**: {c.label}" for c in doc_section.configurations]
    missing = doc_section.unavailable
    if missing:
        out += [
            "",
            "Not yet available in this build (the run builder has no "
            + ", ".join(f"`{f}`" for m in missing for f in m.fields)
            + "): "
            + "; ".join(m.label for m in missing)
            + ".",
        ]
    margin = doc_section.margin
    out += [
        "",
        "Mismatch cases: the plant on Burckhardt's tyre (dry asphalt, snow on ice, scaled to the "
        "paper's μ0, with its speed term) against the ECU's eq. (6) is the mismatch every real "
        "car has, so *all* includes it; the ECU's μ0 of the other surface is a wrong friction "
        "level both ways (on dry→ice every configuration's ECU already believes dry on the "
        "ice); kb, r and m are calibration errors run in both directions, none in *all* (a "
        "calibration does not know the sign of its error).",
        "",
        f"Verdict rule: the gain of FBL+PID over B is 1 − (distance ÷ limit of FBL+PID) ÷ "
        f"(that of B); an *advantage* at ≥ {100 * margin:g} %, a "
        f"*disadvantage* at ≤ −{100 * margin:g} %, *even* between. It survives "
        "a real car on a road where the ideal car has it and *all* keeps it; the deciding "
        "factor is the one whose configuration lowers the gain most on average over those "
        "roads (over all roads if there are none); roads without an advantage in the ideal car "
        "where *all* makes FBL+PID worse are named. Chattering: steady-window torque RMS above "
        "10 Hz (Hann), FBL+PID against FBL by the claim section's ±10 % rule.",
        "",
        "### Verdict",
        "",
    ]
    out += [f"- {sentence(v, labels)}" for v in doc_section.verdict]
    out.append(f"- {chattering_sentence(doc_section.chattering)}")
    out += ["", "### Gains", "", *_gain_table(doc_section)]
    out += [
        "",
        "Cells: distance ÷ limit · lock time (λ > 0.9) · torque chattering (steady RMS "
        "above 10 Hz ÷ mean torque)" + " · estimation error RMS/worst when estimated.",
    ]
    for road in dict.fromkeys(r.road for r in rows):
        out += ["", f"### {road}", "", *_road_table(doc_section, road)]
    if figures:
        out += [""] + [f"![{f}]({f})" for f in figures]
    return out
