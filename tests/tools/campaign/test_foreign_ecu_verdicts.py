"""The jitter suite's verdicts on an ECU that is not ours: what a device under test sends
through the protocol it speaks must not make a criterion pass that it did not meet.

In simulated time: the case's plant behind the suite's injector, exactly as
:func:`tools.campaign.cases.run_sim` builds it, against a scripted ECU (our node with one
thing wrong about it).
"""

from __future__ import annotations

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.node import EcuNode
from tests.helpers.foreign_ecu import RewritingEcu, judge
from tools.campaign.cases import Case, Perturbation, ecu_config
from tools.campaign.criteria import REJECTED_FRAMES_MAX
from tools.campaign.records import JitterRow
from tools.common.stop import Stop

CODEC = Codec()
STATUS_ID = CODEC.frame_id("ECU_STATUS")


def _run(case: Case, ecu: EcuNode) -> JitterRow:
    """``case`` judged against ``ecu``."""
    return judge(case, ecu, CODEC)[0]


class _StuckRejectedCount(RewritingEcu):
    """Our ECU, but its ``ECU_STATUS`` says ``RejectedFrames`` = ``stuck`` whatever it
    rejected (a counter that is stuck, or left from an earlier run)."""

    def __init__(self, case: Case, stuck: int) -> None:
        super().__init__(case, CODEC)
        self.stuck = stuck

    def rewritten(self, frames: list[Frame], now_ns: int) -> list[Frame]:
        out = []
        for frame in frames:
            if frame.arbitration_id == STATUS_ID:
                decoded = CODEC.decode(frame)
                signals = {**decoded.signals, "RejectedFrames": self.stuck}
                frame = CODEC.encode("ECU_STATUS", signals, decoded.counter)
            out.append(frame)
        return out


CRC_CASE = Case(
    "fblpid_dry_80kmh_T10_J0_crc",
    Stop(road="dry", speed_kmh=80.0, controller="fblpid", tau_s=0.03),
    Perturbation(fault="crc"),
    7,
)


@pytest.mark.parametrize("stuck", [0, 1000])
def test_an_ecu_whose_rejected_count_does_not_move_fails_rejections_counted(stuck: int) -> None:
    # A count that never moves must fail: judged at the first status showing the largest
    # RejectedFrames, it would be judged before the fault, against 0 bad frames, and an ECU
    # that counted nothing (RejectedFrames 0 throughout) would pass, as would one reporting
    # 1000 from the start (or an ECU on a bus, which runs on across a campaign's cases, on the
    # earlier cases' count).
    honest = _run(CRC_CASE, EcuNode(ecu_config(CRC_CASE), codec=CODEC))
    assert honest.verdicts.rejections_counted == "pass"
    expected = honest.metrics.rejections_expected_at_least
    assert isinstance(expected, int) and expected >= 15  # 20 frames in the 0.2 s window
    assert honest.metrics.max_rejected_reported >= expected

    row = _run(CRC_CASE, _StuckRejectedCount(CRC_CASE, stuck))
    assert row.metrics.max_rejected_reported == stuck
    assert row.verdicts.rejections_counted == "fail" and not row.passed
    # The count is judged from where it stood before the fault, at the last status: every bad
    # frame delivered is expected on top of it.
    assert row.metrics.rejections_expected_at_least == stuck + row.metrics.faulted_frames


def test_rejections_counted_before_the_fault_are_not_the_faults() -> None:
    # An ECU that had counted 30 rejections before the fault began (a bus ECU's earlier cases)
    # and counts each bad frame of this one: judged on what it added.
    class _Offset(_StuckRejectedCount):
        def rewritten(self, frames: list[Frame], now_ns: int) -> list[Frame]:
            self.stuck = min(30 + self.rejected_total, 65535)
            return super().rewritten(frames, now_ns)

    row = _run(CRC_CASE, _Offset(CRC_CASE, 30))
    honest = _run(CRC_CASE, EcuNode(ecu_config(CRC_CASE), codec=CODEC))
    assert row.verdicts.rejections_counted == "pass"
    assert row.metrics.max_rejected_reported == 30 + honest.metrics.max_rejected_reported
    expected = honest.metrics.rejections_expected_at_least
    assert isinstance(expected, int)
    assert row.metrics.rejections_expected_at_least == 30 + expected


def test_a_count_that_stops_part_way_through_the_fault_fails() -> None:
    """Our ECU, but its count freezes at the first status that shows a rejection: it is judged
    at the last status, against every bad frame delivered before that, not only against those
    before the status where the count stopped."""

    class _Freezing(_StuckRejectedCount):
        def rewritten(self, frames: list[Frame], now_ns: int) -> list[Frame]:
            if (
                self.stuck < 0
                and self.rejected_total > 0
                and any(f.arbitration_id == STATUS_ID for f in frames)
            ):
                self.stuck = self.rejected_total  # what this status shows, and every later one
            return super().rewritten(frames, now_ns) if self.stuck >= 0 else frames

    row = _run(CRC_CASE, _Freezing(CRC_CASE, -1))
    frozen = row.metrics.max_rejected_reported
    assert 0 < frozen < row.metrics.faulted_frames  # it did stop part way
    assert row.metrics.rejections_expected_at_least == row.metrics.faulted_frames
    assert row.verdicts.rejections_counted == "fail" and not row.passed


def test_a_count_saturated_before_the_fault_is_no_evidence() -> None:
    """An ECU whose ``RejectedFrames`` sits at its saturation value from the start cannot show
    the fault's rejections: not judged (n/a), neither a pass nor a fail."""
    row = _run(CRC_CASE, _StuckRejectedCount(CRC_CASE, REJECTED_FRAMES_MAX))
    assert row.metrics.faulted_frames > 0
    assert row.verdicts.rejections_counted == "n/a"
    assert row.metrics.rejections_expected_at_least == REJECTED_FRAMES_MAX
