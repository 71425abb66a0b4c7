"""Bus attacks (tools/campaign/attacks.py): what each does with E2E only, and that SecOC refuses it.

Without SecOC the attacker knows everything a receiver checks (E2E Profile 1's CRC and alive
counter are public), so what is accepted follows from the counter rule alone: a frame is
accepted when its counter is 1..max_delta_counter (3) ahead of the receiver's reference.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from functools import cache
from pathlib import Path

import pytest

from tools.campaign.attacks import (
    ATTACK_KINDS,
    REPLAY_AGES,
    SECURED,
    Attack,
    AttackCase,
    attack_cases,
    run_attack_case,
)
from tools.campaign.criteria import Criteria
from tools.campaign.records import AttackRow
from tools.common.stop import Stop

SCENARIO = Stop(road="dry", speed_kmh=80.0, controller="fblpid")
MAX_DELTA_COUNTER = 3  # the plant's and the ECU's default
MODULUS = 15  # E2E Profile 1: counters 0..14


@cache
def _row(name: str, secoc: bool) -> AttackRow:
    case = next(
        c for c in attack_cases([SCENARIO], seed=3, modes=(secoc,)) if c.attack.name == name
    )
    return run_attack_case(case, Criteria())


def test_without_secoc_a_forged_release_is_taken_but_its_conflicts_hand_the_brake_back() -> None:
    row = _row("forge-cmd-release", False)
    m = row.metrics
    assert row.verdict == "held off" and m.plant_holdoffs > 50
    # Every forged command follows a genuine one with the next counter: all are accepted.
    assert m.forged_accepted == m.attacker_frames_received > 100
    # The genuine commands after them arrive on their counters: repeats where the ECU's
    # command is the forged one's bytes (0 bar, as when it dumps), else conflicts.
    rejected = m.victim_rejected
    assert rejected["repeated"] + rejected["conflict"] >= m.forged_accepted - 1
    assert rejected["conflict"] > 50
    # A conflict lets no command set the brake for the next five: the driver brakes while the
    # attack lasts, so the car stops within the limit (without the rule it never stopped).
    assert m.stopped and m.distance_ratio < Criteria().distance_factor


def test_without_secoc_a_forged_driver_demand_is_believed() -> None:
    row = _row("forge-demand", False)
    assert row.metrics.forged_accepted > 50
    assert row.verdict == "taken over"


@pytest.mark.parametrize("age", REPLAY_AGES)
def test_without_secoc_replays_follow_the_counter_rule(age: int) -> None:
    """A replay at age a, right after the genuine frame, has counter delta (-a) mod 15: it is
    accepted iff that is in 1..3, i.e. a in 12..14; at other ages it is a wrong sequence that
    resynchronises the reference, so the genuine frame after it is rejected too (a = 1, 2:
    the genuine frame then steps by a + 1 <= 3 and is still accepted)."""
    row = _row(f"replay-cmd{age}", False)
    m = row.metrics
    delta = (-age) % MODULUS
    # A replay every period puts a counter error (or a conflict) in every other command the
    # plant judges: its sequence window trips and holds the brake off, the driver brakes.
    assert m.plant_holdoffs > 0
    if 1 <= delta <= MAX_DELTA_COUNTER:
        assert m.forged_accepted >= 0.9 * m.attacker_frames_received
        assert row.verdict == "held off"
    else:
        # At most a stray one (a replay landing where the genuine sender paused).
        assert m.forged_accepted <= 2
        assert m.victim_rejected["counter"] >= m.attacker_frames_received - 2
        # The genuine frame after a replay steps by age + 1 from the replayed counter: a
        # second counter error, or (ages 1, 2) accepted; either way the window holds off.
        genuine_step = age + 1
        assert row.verdict == "denial of service"
        if genuine_step > MAX_DELTA_COUNTER:
            assert m.genuine_rejected > 100
        else:
            assert m.genuine_rejected == 0


def test_without_secoc_racing_ahead_is_taken_and_then_conflicts() -> None:
    row = _row("race-ahead-cmd", False)
    m = row.metrics
    assert m.forged_accepted >= 0.9 * m.attacker_frames_received
    # The genuine frame arrives with the counter the forged one already used: a repeat of the
    # same bytes, or a conflict, which hands the brake to the driver for five commands.
    rejected = m.victim_rejected
    assert rejected["repeated"] + rejected["conflict"] >= 0.9 * m.forged_accepted
    assert rejected["conflict"] > 50 and m.stopped


def test_without_secoc_a_crc_flood_switches_abs_off() -> None:
    row = _row("crc-flood", False)
    m = row.metrics
    assert m.forged_accepted == 0
    assert m.victim_rejected["crc"] == m.attacker_frames_received > 0
    assert m.fault_share > 0.5
    assert row.verdict == "denial of service"


def test_cases_cover_every_attack_and_age_in_both_modes() -> None:
    cases = attack_cases([SCENARIO])
    names = {(c.attack.name, c.stop.secoc) for c in cases}
    assert len(names) == len(cases)
    for secoc in (False, True):
        assert {f"replay-cmd{a}" for a in REPLAY_AGES} <= {n for n, s in names if s is secoc}
    assert len({c.key for c in cases}) == len(cases)


def test_attack_validation() -> None:
    with pytest.raises(ValueError, match="unknown attack"):
        Attack("nonsense")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="replay age"):
        Attack("replay-cmd", age=15)
    with pytest.raises(ValueError, match="age is for replay-cmd"):
        Attack("crc-flood", age=2)
    with pytest.raises(ValueError, match="unknown attack"):
        attack_cases([SCENARIO], kinds=("forge-everything",))
    case = AttackCase("k", Stop(controller=None, friction=None), Attack("crc-flood"), 1)
    with pytest.raises(ValueError, match="our own ECU"):
        run_attack_case(case, Criteria())


def test_distance_ratio_is_finite_for_a_stop() -> None:
    m = _row("crc-flood", False).metrics
    assert m.stopped and math.isfinite(m.distance_ratio) and m.distance_ratio >= 1.0


def _unattacked(secoc: bool) -> AttackRow:
    return run_attack_case(
        AttackCase("none", replace(SCENARIO, secoc=secoc), Attack(), 3), Criteria()
    )


def test_secoc_changes_no_physical_result_of_an_unattacked_stop() -> None:
    """The same stop within the bus's own effect: a secured frame carries other bytes in 4-7
    than zeros, so its stuff bits, hence its transmission time on the bit-accurate simulated
    bus, differ by a few bit times, and the command reaches the plant microseconds earlier or
    later (the distances differ by well under a millimetre)."""
    plain, secured = _unattacked(False).metrics, _unattacked(True).metrics
    assert secured.stopping_distance_m == pytest.approx(plain.stopping_distance_m, rel=1e-4)
    assert plain.lock_s == secured.lock_s == 0.0


@pytest.mark.parametrize(
    "name",
    [k for k in ATTACK_KINDS if k != "replay-cmd"] + [f"replay-cmd{a}" for a in REPLAY_AGES],
)
def test_with_secoc_no_attacker_frame_on_a_secured_message_is_accepted(name: str) -> None:
    row = _row(name, True)
    m = row.metrics
    target = next(c for c in attack_cases([SCENARIO], modes=(True,)) if c.attack.name == name)
    if target.attack.target not in SECURED:
        # WHEEL_SPEED carries no MAC: a forgery is taken, and the row says so, unjudged.
        assert row.passed is None
        if name == "forge-wheel":
            assert m.forged_accepted > 100 and row.verdict == "taken over (not secured)"
        else:  # crc-flood-wheel: its garbage still counts in WHEEL_SPEED's error window
            assert m.forged_accepted == 0 and m.fault_share > 0.5
            assert row.verdict == "denial of service (not secured)"
        return
    assert m.attacker_frames_received > 50
    assert m.forged_accepted == 0
    assert row.passed is True and row.verdict == "refused"
    # Nothing else changed either: the ECU never left control, the stop is the unattacked one
    # within the bus time the attacker's frames take from the genuine ones.
    assert m.fault_share == 0.0 and m.genuine_rejected == 0
    reference = _unattacked(True).metrics.stopping_distance_m
    assert m.stopping_distance_m == pytest.approx(reference, rel=0.01)


def test_brake_jitter_attacks_from_the_command_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tools.jitter import cli as jitter

    out = tmp_path / "att"
    log = tmp_path / "att.log"
    code = jitter.main(
        ["--attacks", "forge-cmd-release,crc-flood", "--out", str(out), "--log", str(log)]
    )
    table = capsys.readouterr().out
    # Every SecOC case refused: exit 0, although the E2E-only ones were taken over.
    assert code == 0
    doc = json.loads((out / "results.json").read_text())
    rows = {r["key"]: r for r in doc["cases"]}
    assert doc["cases_run"] == doc["cases_requested"] == 4
    assert rows["fblpid_dry_80kmh_e2e_forge-cmd-release"]["verdict"] == "held off"
    assert rows["fblpid_dry_80kmh_secoc_forge-cmd-release"]["passed"] is True
    assert "2/2 SecOC cases refused every attacker frame" in table
    assert not (out / "passmap.png").exists()
    # The attacker's frames are on the bus, so in the logs.
    logs = sorted(tmp_path.glob("att-*.log"))
    assert len(logs) == 4
    attacked = logs[0].read_text()
    # A forged command after each genuine one (one genuine command per WHEEL_SPEED) once the
    # attack has started.
    forged = rows["fblpid_dry_80kmh_e2e_forge-cmd-release"]["metrics"]["attacker_frames_received"]
    assert attacked.count(" 0A0#") - attacked.count(" 0B0#") >= 0.9 * forged > 100


def test_a_campaign_that_judged_no_case_is_not_a_pass(capsys: pytest.CaptureFixture[str]) -> None:
    # WHEEL_SPEED carries no MAC: neither mode of forge-wheel is judged. The forged speeds take
    # the ECU over (a wheel locked 5 s, 2.1 x the limit) and the exit code was 0, 'every case
    # passed', with no case judged.
    from tools.jitter import cli as jitter

    code = jitter.main(["--attacks", "forge-wheel"])
    captured = capsys.readouterr()
    assert "taken over (not secured)" in captured.out
    assert code == 1
    assert "none of the 2 cases was judged" in captured.err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--attacks", "nonsense"], "unknown attack"),
        (["--attacks", "--target", "bus", "-i", "virtual"], "sim target only"),
        (["--attacks", "--sample", "3"], "choose one"),
    ],
)
def test_brake_jitter_attacks_argument_errors(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from tools.jitter import cli as jitter

    try:
        code = jitter.main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = int(exc.code or 0)
    assert code != 0
    assert message in capsys.readouterr().err


def test_the_study_report_has_the_security_section(tmp_path: Path) -> None:
    from tools.study import cli as study

    assert study.main(["--quick", "--no-figures", "--workers", "1", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "results.json").read_text())
    rows = doc["security"]["cases"]
    assert {(r["attack"]["kind"], r["secoc"]) for r in rows} >= {
        ("forge-cmd-release", False),
        ("forge-cmd-release", True),
    }
    report = (tmp_path / "report.md").read_text()
    section = report[report.index("## Security") :]
    judged = [r for r in rows if r["passed"] is not None]
    refused = sum(bool(r["passed"]) for r in judged)
    assert f"with SecOC {refused}/{len(judged)} attacks" in section
    assert "| forge-cmd-release | held off |" in section


def test_a_secured_case_whose_frames_never_reached_the_receiver_is_not_refused() -> None:
    # An attacker that sent nothing the receiver saw (it had nothing to build on, or its
    # frames were lost or came after the stop) proves nothing: 'refused' would be a verdict
    # on frames that were never tried.
    import numpy as np

    from dbc.codec import Codec
    from plant.config import PlantConfig
    from plant.node import PlantNode
    from tools.campaign.attacks import AttackRun, judge
    from tools.campaign.cases import RunRecord
    from tools.campaign.inject import FaultInjector

    case = next(
        c for c in attack_cases([SCENARIO], modes=(True,)) if c.attack.name == "forge-cmd-full"
    )
    t = np.linspace(0.0, 2.0, 201)
    codec = Codec()
    injector = FaultInjector(PlantNode(PlantConfig(), codec=codec), codec, seed=1)
    record = RunRecord(
        t, np.linspace(22.0, 1.0, 201), np.zeros(201), np.zeros(201), np.zeros(201),
        stopped=True, stopping_distance_m=30.0, injector=injector,
    )  # fmt: skip
    run = AttackRun(
        record, attacker_sent=0, attacker_frames_received=0, attacker_accepted=0,
        attacker_rejected=0, victim_rejected={"auth": 0},
    )  # fmt: skip
    row = judge(case, run, Criteria())
    assert row.passed is False
    assert row.verdict == "not delivered"
