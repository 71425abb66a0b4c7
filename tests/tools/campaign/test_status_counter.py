"""The injector believes an ``ECU_STATUS`` only if its alive counter follows the stream's, as
brake-plant's readiness does: a stranger replaying or forging statuses with a valid CRC but a
stale counter must not make an ECU pass a criterion it fails.

In simulated time, :func:`tools.campaign.cases.run_sim`'s wiring against our ECU node whose
status stream is rewritten (an ECU that does not report its FAULT, or one that never
recovers), with a stranger's frame after each of its statuses: what it wants the criterion to
read, with the counter of the ECU's status just before (a replayed counter) or an older one.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.node import EcuNode
from tests.helpers.foreign_ecu import RewritingEcu, judge
from tools.campaign.cases import Case, Perturbation, ecu_config
from tools.campaign.inject import FaultInjector
from tools.campaign.records import JitterRow
from tools.common.stop import Stop
from tools.jitter.report import STATUS_REFUSED, summary

CODEC = Codec()
STATUS_ID = CODEC.frame_id("ECU_STATUS")
MODULUS = 15  # the counter's DBC range 0..14, plus one

CASE = Case(
    "fblpid_dry_80kmh_T10_J0_frozen-counter",
    Stop(road="dry", speed_kmh=80.0, controller="fblpid", tau_s=0.03),
    Perturbation(fault="frozen-counter"),
    3,
)
FAULT_ON_NS = round(CASE.perturbation.fault_at_s * 1e9)
FAULT_OFF_NS = round((CASE.perturbation.fault_at_s + CASE.perturbation.fault_s) * 1e9)

Signals = dict[str, Any]


def _healthy(signals: Signals, now_ns: int) -> Signals:
    """A status that reports no FAULT, whatever the ECU is in: an ECU blind to its input."""
    del now_ns
    state = "STANDBY" if signals["EcuState"] == "FAULT" else signals["EcuState"]
    faults = {k: 0 for k in signals if k.startswith("Fault")}
    return {**signals, **faults, "EcuState": state}


def _never_recovering(signals: Signals, now_ns: int) -> Signals:
    """From the fault on, every status says FAULT: an ECU that does not recover."""
    return {**signals, "EcuState": "FAULT"} if now_ns >= FAULT_ON_NS else signals


def _forged_fault(signals: Signals, now_ns: int) -> Signals | None:
    """During the fault window, a status saying FAULT (what fault_entry looks for)."""
    if not FAULT_ON_NS <= now_ns < FAULT_OFF_NS:
        return None
    return {**signals, "EcuState": "FAULT", "FaultSinceLastStatus": 1, "FaultCounter": 1}


def _forged_recovery(signals: Signals, now_ns: int) -> Signals | None:
    """After the fault, a status saying STANDBY (what recovery looks for)."""
    if now_ns < FAULT_OFF_NS:
        return None
    faults = {k: 0 for k in signals if k.startswith("Fault")}
    return {**signals, **faults, "EcuState": "STANDBY"}


def _never_counting(signals: Signals, now_ns: int) -> Signals:
    """RejectedFrames 0 throughout: an ECU that counts no rejection."""
    del now_ns
    return {**signals, "RejectedFrames": 0}


def _forged_count(signals: Signals, now_ns: int) -> Signals | None:
    """After the fault, a status showing every bad frame counted (what rejections_counted
    looks for at the last status)."""
    return None if now_ns < FAULT_OFF_NS else {**signals, "RejectedFrames": 1000}


class _Forged(RewritingEcu):
    """Our ECU with its statuses rewritten by ``rewrite``, each followed (in the same step:
    the bus sends it right after) by a stranger's frame of ``forge``'s signals whose counter is
    the ECU's ``age`` frames back (0: the one just sent, a repeat; 1 or more: older)."""

    def __init__(
        self,
        rewrite: Callable[[Signals, int], Signals],
        forge: Callable[[Signals, int], Signals | None] | None,
        age: int = 0,
    ) -> None:
        super().__init__(CASE, CODEC)
        self._rewrite = rewrite
        self._forge = forge
        self._age = age
        self.forged = 0

    def rewritten(self, frames: list[Frame], now_ns: int) -> list[Frame]:
        out = []
        for frame in frames:
            if frame.arbitration_id != STATUS_ID:
                out.append(frame)
                continue
            decoded = CODEC.decode(frame)
            assert decoded.counter is not None
            signals = self._rewrite(dict(decoded.signals), now_ns)
            out.append(CODEC.encode("ECU_STATUS", signals, decoded.counter))
            forged = None if self._forge is None else self._forge(signals, now_ns)
            if forged is not None:
                stale = (decoded.counter - self._age) % MODULUS
                out.append(CODEC.encode("ECU_STATUS", forged, stale))
                self.forged += 1
        return out


def _run(ecu: EcuNode) -> tuple[JitterRow, FaultInjector]:
    """``CASE`` judged against ``ecu``, and the injector that recorded it."""
    return judge(CASE, ecu, CODEC)


@pytest.mark.parametrize(
    ("criterion", "rewrite", "forge"),
    [
        ("fault_entry", _healthy, _forged_fault),
        ("recovery", _never_recovering, _forged_recovery),
        ("rejections_counted", _never_counting, _forged_count),
    ],
)
@pytest.mark.parametrize("age", [0, 1, 5])
def test_a_forged_status_with_a_stale_counter_does_not_make_a_criterion_pass(
    criterion: str,
    rewrite: Callable[[Signals, int], Signals],
    forge: Callable[[Signals, int], Signals | None],
    age: int,
) -> None:
    # A forged FAULT (or STANDBY) frame with a repeated or older counter after each of the
    # ECU's statuses is refused, so the criterion the ECU fails alone still fails.
    alone, _ = _run(_Forged(rewrite, None))
    assert getattr(alone.verdicts, criterion) == "fail"

    ecu = _Forged(rewrite, forge, age)
    row, injector = _run(ecu)
    assert ecu.forged >= 2
    assert getattr(row.verdicts, criterion) == "fail" and not row.passed
    # Every forged frame was refused for its counter, and the ECU's own stream with it: after
    # a forged frame, Profile 1 takes its counter as the reference, and the ECU's next frame
    # steps 1 + age from it (refused only beyond the largest step, 3).
    recording = injector.recording
    assert recording.status_out_of_sequence >= ecu.forged
    assert recording.bad_status == 0
    assert row.metrics.status_refused == recording.status_out_of_sequence
    assert row.metrics.status_frames == len(recording.status)
    # None of the statuses believed says what the forger said.
    forged_content = {
        "fault_entry": lambda s: s.state == "FAULT",
        "recovery": lambda s: s.t_ns >= FAULT_OFF_NS and s.state in ("STANDBY", "ACTIVE"),
        "rejections_counted": lambda s: s.rejected > 0,
    }[criterion]
    assert not any(forged_content(s) for s in recording.status)
    # The table says the verdict was judged on the statuses believed, some being refused.
    line = next(x for x in summary([row]).splitlines() if x.startswith(CASE.key))
    assert line.split()[1] == f"FAIL{STATUS_REFUSED}"
    assert f"{STATUS_REFUSED} not a pass: judged on the ECU_STATUS frames believed" in summary(
        [row]
    )


@pytest.mark.parametrize(
    ("rewrite", "forge"),
    [
        (_healthy, _forged_fault),
        (_never_recovering, _forged_recovery),
        (_never_counting, _forged_count),
    ],
)
@pytest.mark.parametrize("age", range(15))
def test_a_forged_status_of_any_age_never_makes_the_case_pass(
    rewrite: Callable[[Signals, int], Signals],
    forge: Callable[[Signals, int], Signals | None],
    age: int,
) -> None:
    # Profile 1's counter runs 0..14, so a frame 12 to 14 statuses old steps 1 to 3 from the
    # latest and is fresh by the counter rule: believed, and the ECU's own next frame refused.
    # Whichever way the counter rule falls, a case judged on statuses with any refused is not
    # a pass.
    ecu = _Forged(rewrite, forge, age)
    row, injector = _run(ecu)
    assert ecu.forged >= 2
    assert injector.recording.status_out_of_sequence > 0
    assert not row.passed
    line = next(x for x in summary([row]).splitlines() if x.startswith(CASE.key))
    assert line.split()[1] == f"FAIL{STATUS_REFUSED}"


def test_an_honest_ecu_has_no_status_refused() -> None:
    # The simulated bus does not impair ECU_STATUS: our ECU's stream is whole, nothing refused,
    # and the row carries no status_refused (the simulated target's rows stay as they were).
    row, injector = _run(EcuNode(ecu_config(CASE), codec=CODEC))
    assert injector.recording.status_out_of_sequence == 0
    assert injector.recording.bad_status == 0
    assert row.passed
    assert "status_refused" not in row.to_json()["metrics"]
    assert STATUS_REFUSED not in summary([row])
