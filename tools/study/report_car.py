"""report.md section "A real car": the factor matrix's rows and its verdict, in words computed
from the results.json ``real_car`` object, a :class:`tools.study.car_records.CarSection`
(:mod:`tools.study.car` states the verdict's rules)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from tools.study.car import CONTROLLERS
from tools.study.car_records import CarRow, CarSection, CarVerdict


def _label(variant: str) -> str:
    return dict(CONTROLLERS).get(variant, variant)


def _pct(x: float) -> str:
    return f"{100.0 * x:+.1f} %"


def _gain(v: CarVerdict, conf: str, road: str, replicas: int) -> str:
    """The median gain, with its lowest and highest over more than one replica."""
    text = _pct(v.gains[conf][road])
    if replicas > 1:
        low, high = v.gain_ranges[conf][road]
        text += f" [{100.0 * low:+.1f} … {100.0 * high:+.1f}]"
    return text


def _gains(v: CarVerdict, conf: str, roads: Sequence[str], replicas: int) -> str:
    per_road = v.gains.get(conf, {})
    return ", ".join(f"{rd} {_gain(v, conf, rd, replicas)}" for rd in roads if rd in per_road)


_HEADS = {
    "yes": "survives a real car",
    "in part": "survives a real car only in part",
    "no": "does not survive a real car",
    "within the spread": "is neither kept nor lost in a real car beyond the replicas' spread",
}
"""The verdict's words for a :data:`tools.study.car_records.Survival` with something to
survive."""


def sentence(v: CarVerdict, labels: Mapping[str, str], replicas: int = 1) -> str:
    """The verdict of one comparison (:func:`tools.study.car_verdict.compare`) in words: the
    median gains, with their lowest and highest over ``replicas`` > 1, and where a result is
    within the spread of the replicas."""
    a, b = _label(v.a), _label(v.b)
    ideal, final = v.gains.get("ideal", {}), v.gains.get("all")
    survives = v.survives
    if survives == "nothing to survive":
        text = (
            f"{a} has no advantage over {b} to survive: in the ideal car the gains are "
            f"{_gains(v, 'ideal', list(ideal), replicas)}"
        )
        if v.ideal_unsettled:
            text += f" (within the spread on {', '.join(v.ideal_unsettled)})"
        if final is not None:
            text += f"; with all factors {_gains(v, 'all', list(final), replicas)}"
        text += "."
    elif survives == "not tested":
        text = (
            f"{a}'s advantage over {b} (ideal car: {_gains(v, 'ideal', v.ideal_roads, replicas)})"
            " is not tested together: no factor of *all* is available."
        )
    else:
        assert final is not None
        text = (
            f"**{a}'s advantage over {b} {_HEADS[survives]}**: ideal car "
            f"{_gains(v, 'ideal', v.ideal_roads, replicas)}; all factors "
            f"{_gains(v, 'all', v.ideal_roads, replicas)}"
        )
        notes = [f"lost on {', '.join(v.lost_on)}"] if v.lost_on else []
        if v.unsettled_on:
            notes.append(f"within the spread on {', '.join(v.unsettled_on)}")
        text += (f" ({'; '.join(notes)})" if notes else "") + "."
    if final is not None and v.worse_on:
        text += (f" Where the ideal car has no advantage, all factors make {a} worse than {b}: "
                 f"{_gains(v, 'all', v.worse_on, replicas)}.")  # fmt: skip
    return text + _decisive(v, labels, replicas)


def _decisive(v: CarVerdict, labels: Mapping[str, str], replicas: int) -> str:
    """The sentences on the factor that decides the verdict (none without one)."""
    decisive = v.decisive
    if not v.erosion:
        return ""  # no factor alone ran
    basis = ", ".join(v.ideal_roads) or "all roads"
    if decisive is None:
        text = f" No single factor lowers the gain (mean over {basis})."
    else:
        text = _decider(v, decisive, labels.get(decisive, decisive), basis, replicas)
    flipped = [f for f in v.flips if f != decisive]
    if flipped:
        text += (
            " Alone, " + "; ".join(f"{f} ends it on {', '.join(v.flips[f])}" for f in flipped) + "."
        )
    unsettled = {
        conf: roads
        for conf, per in v.outcomes.items()
        if conf not in ("ideal", "all")
        and (roads := [rd for rd in v.ideal_roads if per.get(rd) == "within the spread"])
    }
    if unsettled:
        text += (
            " Within the spread alone: "
            + "; ".join(f"{f} on {', '.join(roads)}" for f, roads in unsettled.items())
            + "."
        )
    return text


def _decider(v: CarVerdict, decisive: str, label: str, basis: str, replicas: int) -> str:
    """The sentence on the factor lowering the median gain most, settled or within the
    spread (:attr:`tools.study.car_records.CarVerdict.decisive_per_replica`)."""
    amount = f"{100.0 * v.erosion[decisive]:.1f} points"
    if replicas > 1 and decisive in v.erosion_ranges:
        low, high = v.erosion_ranges[decisive]
        amount += f" [{100.0 * low:.1f} … {100.0 * high:.1f}]"
    others = [d for d in v.decisive_per_replica if d != decisive]
    if not others:
        text = (
            f" The factor that decides it: **{decisive}** ({label}), lowering the gain by "
            f"{amount} on average over {basis}"
        )
    else:
        tally = ", ".join(f"{d or 'none'} in {others.count(d)}" for d in dict.fromkeys(others))
        text = (
            f" The factor lowering the median gain most: **{decisive}** ({label}), by {amount} "
            f"on average over {basis}, but that is within the spread: it lowers the gain most in "
            f"{len(v.decisive_per_replica) - len(others)} of {len(v.decisive_per_replica)} "
            f"replicas ({tally})"
        )
    ended = v.flips.get(decisive)
    return text + (f"; alone it ends the advantage on {', '.join(ended)}." if ended else ".")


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
    verdicts, replicas = section.verdict, section.replicas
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
                if road in v.gains.get(conf, {}):
                    word = v.outcomes[conf][road]
                    cells.append(f"{_gain(v, conf, road, replicas)} ({word})")
                else:
                    cells.append("–")
            cells.append(_chattering(section, conf, road))
            out.append("| " + " | ".join(cells) + " |")
    return out


def _cell(r: CarRow) -> str:
    text = f"{r.limit_ratio:.3f} · {r.lock_time_s:.2f} s · {100.0 * r.chattering_fraction:.1f} %"
    if len(r.replicas) > 1:
        text = (
            f"{r.stopping_distance_m:.1f} m [{r.stopping_distance_min_m:.1f}–"
            f"{r.stopping_distance_max_m:.1f}] · {text}"
        )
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
    margin, replicas = doc_section.margin, doc_section.replicas
    out += [
        "",
        f"Replicas: every cell runs {replicas} time(s), the replicas differing in what a real "
        "car does not control: replica k of N starts the plant's frames k/N of the WHEEL_SPEED "
        "period after the pedal and seeds the accelerometer's noise (and the bus) k further "
        "(replica 0 is the unshifted run). Behind the valve modulator a stop's distance spreads "
        "by some ±10 % over such differences (its pulse train flips, and FBL+PID without "
        "anti-windup amplifies a late wheel lock), behind the first-order lag by well under 1 %. "
        "Figures are medians over the replicas, with [lowest – highest] where there are more "
        "than one.",
        "",
        "Mismatch cases: the plant on Burckhardt's tyre (dry asphalt, snow on ice, scaled to the "
        "paper's μ0, with its speed term) against the ECU's eq. (6) is the mismatch every real "
        "car has, so *all* includes it; the ECU's μ0 of the other surface is a wrong friction "
        "level both ways (on dry→ice every configuration's ECU already believes dry on the "
        "ice); kb, r and m are calibration errors run in both directions, none in *all* (a "
        "calibration does not know the sign of its error).",
        "",
        f"Verdict rule: the gain of FBL+PID over B is 1 − (distance ÷ limit of FBL+PID) ÷ "
        "(that of B), per replica pair (the same k for both); an *advantage* when it is "
        f"≥ {100 * margin:g} % in every replica, a *disadvantage* when ≤ −{100 * margin:g} % in "
        f"every replica, *even* when within ±{100 * margin:g} % in every replica, *within the "
        "spread* otherwise. It survives a real car on a road where the ideal car has it and "
        "*all* keeps it; the deciding factor is the one whose configuration lowers the median "
        "gain most on average over those roads (over all roads if there are none), settled "
        "only if it lowers the gain most in every replica; roads without an advantage in the "
        "ideal car where *all* makes FBL+PID worse are named. Chattering: steady-window torque "
        "RMS above 10 Hz (Hann), FBL+PID against FBL by the claim section's ±10 % rule.",
        "",
        "### Verdict",
        "",
    ]
    out += [f"- {sentence(v, labels, replicas)}" for v in doc_section.verdict]
    out.append(f"- {chattering_sentence(doc_section.chattering)}")
    out += ["", "### Gains", "", *_gain_table(doc_section)]
    out += [
        "",
        "Cells: "
        + ("stopping distance [lowest–highest] · " if replicas > 1 else "")
        + "distance ÷ limit · lock time (λ > 0.9) · torque chattering (steady RMS "
        "above 10 Hz ÷ mean torque) · estimation error RMS/worst when estimated"
        + (" (medians over the replicas)." if replicas > 1 else "."),
    ]
    for road in dict.fromkeys(r.road for r in rows):
        out += ["", f"### {road}", "", *_road_table(doc_section, road)]
    if figures:
        out += [""] + [f"![{f}]({f})" for f in figures]
    return out
