"""The report states what the results hold: the timings the core runs ran, the attacks on
unsecured messages the security table has, and the actuator bound's reason as plant.limits
gives it."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from tests.tools.study.test_report import _row
from tools.study import paper, report, report_security

_CAN = {"name": "can-10ms", "period_s": 0.01, "bus": True, "quantized": True}


def test_the_timings_line_lists_the_timings_the_core_runs_ran() -> None:
    rows = [_row(), _row(timing=_CAN), _row(group="ablation", timing={"name": "zoh-10ms"})]
    timings = [line for line in report._section_timing(rows, [0.3]) if line.startswith("Timings:")]
    assert timings == ["Timings: continuous; can-10ms (T=10 ms)."]


def _attack(kind: str, secoc: bool) -> Any:
    """An attack row as the security section reads it."""
    attack = SimpleNamespace(kind=kind, age=0)
    metrics = SimpleNamespace(distance_ratio=1.1, forged_accepted=0, lock_s=0.0)
    return SimpleNamespace(case=SimpleNamespace(attack=attack, secoc=secoc), passed=None,
                           verdict="refused", metrics=metrics)  # fmt: skip


def _security(*kinds: str) -> str:
    rows = [_attack(k, s) for k in kinds for s in (False, True)]
    return "\n".join(report_security.section(SimpleNamespace(cases=rows)))  # type: ignore[arg-type]


def test_the_security_text_names_only_the_wheel_attacks_its_table_has() -> None:
    quick = _security("forge-cmd-release", "crc-flood")
    assert "forge-wheel" not in quick and "crc-flood-wheel" not in quick
    assert "WHEEL_SPEED" not in quick
    one = _security("crc-flood", "forge-wheel")
    assert "`forge-wheel` attacks WHEEL_SPEED" in one and "crc-flood-wheel" not in one
    assert "a forged wheel speed is still taken" in one and "(the row not judged" in one
    assert "drives the ECU to FAULT" not in one
    both = _security("crc-flood-wheel", "forge-wheel")  # the text's order, not the rows'
    assert (
        "`forge-wheel` and `crc-flood-wheel` attack WHEEL_SPEED, which carries no MAC (two of its "
        "eight bytes are free, Profile 1 needs four): a forged wheel speed is still taken with "
        "SecOC on, and its bad-CRC frames still count against it, so a flood still drives the ECU "
        "to FAULT (both rows not judged; a real system would move WHEEL_SPEED to CAN FD or add an "
        "authenticator PDU). On the secured messages"
    ) in both


def test_the_actuator_bound_reason_is_plant_limits() -> None:
    fbl = paper.value("stopping_distance_m", "fbl", "dry")
    assert fbl is not None
    word, why = report.verdict(fbl, _row())
    assert word == "impossible under the model"
    assert "angular momentum" not in why and "spin-down keeps the bound conservative" in why
    assert "neglects bearing drag" in why
