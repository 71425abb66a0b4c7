"""The security section: every attack of :mod:`tools.campaign.attacks`, E2E only beside SecOC.

The study runs the attack cases of one panic stop (FBL+PID, dry road, 80 km/h, the fast
actuator) in simulated time, each once with E2E Profile 1 only and once with E2E + SecOC, and
keeps their rows in ``results.json`` under ``security``. This module renders them as one table
with a row per attack and the two protections side by side.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast

from tools.campaign.attacks import SECURED, Attack, AttackCase, AttackKind, attack_cases
from tools.campaign.criteria import Criteria
from tools.campaign.records import AttackRow
from tools.common.stop import Stop
from tools.study.records import SecurityResults

Row = AttackRow

SCENARIO = Stop(road="dry", speed_kmh=80.0, controller="fblpid")
"""The stop the study attacks."""


QUICK_ATTACKS = ("forge-cmd-release", "replay-cmd13", "race-ahead-cmd", "crc-flood")
"""The attacks of ``brake-study --quick`` (one of each family)."""


def cases(seed: int, quick: bool = False) -> list[AttackCase]:
    """The study's attack cases: every attack on :data:`SCENARIO`, E2E only and with SecOC
    (``quick``: only :data:`QUICK_ATTACKS`)."""
    every = attack_cases([SCENARIO], seed)
    return [c for c in every if c.attack.name in QUICK_ATTACKS] if quick else every


def _cell(row: Row | None) -> str:
    if row is None:
        return "- | - | - | -"
    m = row.metrics
    ratio = m.distance_ratio
    dist = "no stop" if not math.isfinite(ratio) else f"{ratio:.2f}"
    return f"{row.verdict} | {m.forged_accepted} | {dist} | {m.lock_s:.2f}"


#: What an attack on WHEEL_SPEED (no MAC) still does with SecOC on, by attack.
_UNSECURED_EFFECT = {
    "forge-wheel": "a forged wheel speed is still taken with SecOC on",
    "crc-flood-wheel": "its bad-CRC frames still count against it, so a flood still drives the "
    "ECU to FAULT",
}


def _target(row: Row) -> str | None:
    """The message the row's attack sends (None: no attack)."""
    attack = row.case.attack
    return Attack(cast(AttackKind, attack.kind), age=attack.age).target


def _unsecured(rows: Sequence[Row]) -> str:
    """The sentence on the rows of attacks on messages SecOC does not protect (none: none)."""
    ran = dict.fromkeys(r.case.attack.kind for r in rows if _target(r) not in SECURED)
    ran.pop("none", None)  # the unattacked reference sends nothing
    kinds = [k for k in _UNSECURED_EFFECT if k in ran] + [
        k for k in ran if k not in _UNSECURED_EFFECT
    ]
    if not kinds:
        return ""
    targets = ", ".join(sorted({str(_target(r)) for r in rows if r.case.attack.kind in kinds}))
    named = " and ".join(f"`{k}`" for k in kinds)
    effects = ", and ".join(_UNSECURED_EFFECT[k] for k in kinds if k in _UNSECURED_EFFECT)
    rows_word = "both rows" if len(kinds) == 2 else ("the row" if len(kinds) == 1 else "the rows")
    return (
        f"{named} attack{'s' if len(kinds) == 1 else ''} {targets}, which carries no MAC (two of "
        f"its eight bytes are free, Profile 1 needs four){': ' + effects if effects else ''} "
        f"({rows_word} not judged; a real system would move {targets} to CAN FD or add an "
        "authenticator PDU). "
    )


def section(security: SecurityResults | None) -> list[str]:
    """The Markdown lines of the section (nothing if the study ran no attack)."""
    if security is None or not security.cases:
        return []
    rows: Sequence[Row] = security.cases
    by_attack: dict[str, dict[bool, Row]] = {}
    for row in rows:
        attack = row.case.attack
        name = f"{attack.kind}{attack.age if attack.kind == 'replay-cmd' else ''}"
        by_attack.setdefault(name, {})[row.case.secoc] = row
    judged = [r for r in rows if r.passed is not None]
    refused = sum(bool(r.passed) for r in judged)
    s = SCENARIO
    out = [
        "## Security: attacks on the bus, E2E only and E2E + SecOC",
        "",
        f"One panic stop ({s.controller.upper() if s.controller else '?'}, {s.road}, "
        f"{s.speed_kmh:g} km/h, {s.actuator} actuator) per attack and protection; the attacker "
        "knows the DBC (E2E Profile 1's CRC and counter are public) but not the SecOC key. "
        "Attacks (tools/campaign/attacks.py): forged commands (0 bar, full pressure), a forged "
        "driver demand, the command replayed at every counter distance 1-14, frames that race "
        "ahead of the genuine sender with its next counter, and floods of bad-CRC or bad-MAC "
        "frames. "
        "`forged ok`: the attacker's frames the receiver accepted; `dist/lim`: stopping "
        "distance over the closed-form limit; `lock s`: time with a locked wheel. "
        "`denial of service`: no frame of the attacker was taken, but genuine frames were "
        "rejected because of it or the ECU went to FAULT (the driver brakes alone).",
        "",
        f"**Verdict: with SecOC {refused}/{len(judged)} attacks on the secured messages "
        "(BRAKE_PRESSURE_CMD, BRAKE_DEMAND) had no frame accepted.** Without SecOC the table "
        f"shows what each attack does. {_unsecured(rows)}On the secured "
        "messages garbage no longer counts once SecOC is on: only their timeout fails them.",
        "",
        "| attack | E2E: verdict | forged ok | dist/lim | lock s "
        "| SecOC: verdict | forged ok | dist/lim | lock s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, pair in by_attack.items():
        out.append(f"| {name} | {_cell(pair.get(False))} | {_cell(pair.get(True))} |")
    return out


def criteria() -> Criteria:
    """The criteria the attack rows are measured with (the jitter suite's defaults)."""
    return Criteria()
