"""The distance criterion judges fault cases too, the driver-fallback window accounted for: an
ECU that brakes weakly outside the window must not pass because its case has a fault.

The allowance is a closed form: a window of T seconds beginning at speed v in which nothing
brakes (the worst the driver braking alone can do) adds exactly v T to the shortest stop
(coast T, then brake at the peak from the same speed: v T + v²/2a against v²/2a).
In simulated time, :func:`tools.campaign.cases.run_sim`'s wiring against our ECU node, or
against it with its command capped.
"""

from __future__ import annotations

import numpy as np
import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.node import EcuNode
from tests.helpers.foreign_ecu import RewritingEcu, judge
from tools.campaign.cases import Case, Perturbation, run_sim
from tools.campaign.criteria import Criteria, evaluate, limit_distance_m
from tools.campaign.records import JitterRow
from tools.common.records import Absent
from tools.common.stop import Stop

CODEC = Codec()
CMD_ID = CODEC.frame_id("BRAKE_PRESSURE_CMD")
CAP_BAR = 20.0


def _case(road: str, speed_kmh: float, fault: str) -> Case:
    stop = Stop(road=road, speed_kmh=speed_kmh, controller="fblpid", tau_s=0.03)
    return Case(f"{road}_{speed_kmh:g}_{fault}", stop, Perturbation(fault=fault), 11)


class _Capped(RewritingEcu):
    """Our ECU, but its ``PressureCmd`` never above :data:`CAP_BAR` (a weak ECU: it stops the
    car, far later than it could)."""

    def __init__(self, case: Case) -> None:
        super().__init__(case, CODEC)

    def rewritten(self, frames: list[Frame], now_ns: int) -> list[Frame]:
        out = []
        for frame in frames:
            if frame.arbitration_id == CMD_ID:
                decoded = CODEC.decode(frame)
                capped = min(float(decoded.signals["PressureCmd"]), CAP_BAR)
                signals = {
                    k: v
                    for k, v in decoded.signals.items()
                    if k in ("AbsActive", "PressureCmdInvalid")
                }
                frame = CODEC.encode(
                    "BRAKE_PRESSURE_CMD", {**signals, "PressureCmd": capped}, decoded.counter
                )
            out.append(frame)
        return out


def _run(case: Case, ecu: EcuNode) -> JitterRow:
    return judge(case, ecu, CODEC)[0]


@pytest.mark.parametrize("fault", ["frozen-counter", "crc", "sensor-stop"])
def test_an_ecu_capped_at_20_bar_fails_the_distance_of_a_dry_fault_case(fault: str) -> None:
    # A fault does not exempt a case from the distance: this ECU stops at about 3.7x the
    # closed-form limit with or without one, and fails both.
    case = _case("dry", 80.0, fault)
    row = _run(case, _Capped(case))
    assert row.metrics.distance_ratio > 3.0  # it stops, far too late
    assert row.verdicts.distance == "fail" and not row.passed
    no_fault = _case("dry", 80.0, "none")
    assert _run(no_fault, _Capped(no_fault)).verdicts.distance == "fail"  # as without a fault


@pytest.mark.parametrize(
    ("road", "speed_kmh", "fault"),
    [("dry", 80.0, "crc"), ("icy", 50.0, "crc"), ("dry-ice", 50.0, "crc")],
)
def test_our_ecu_passes_the_distance_of_a_fault_case_within_the_allowance(
    road: str, speed_kmh: float, fault: str
) -> None:
    # The default grid's tightest fault cases (icy and dry-ice at 50 km/h: 1.43 and 1.65 x
    # the limit, the driver locking the wheel in the window): judged, and within it.
    case = _case(road, speed_kmh, fault)
    rec = run_sim(case)
    row = evaluate(case, rec, Criteria())
    assert row.verdicts.distance == "pass"
    crit = Criteria()
    allowance = row.metrics.fallback_allowance_m
    assert isinstance(allowance, float)
    # The allowance is the closed form: speed at the first bad frame x the window, which runs
    # to lock_grace_s after the first STANDBY/ACTIVE status after the fault.
    t_on = rec.injector.fault_times_ns[0] / 1e9
    t_off = case.perturbation.fault_at_s + case.perturbation.fault_s
    back = next(
        s.t_ns / 1e9
        for s in rec.injector.recording.status
        if s.t_ns / 1e9 >= t_off and s.state in ("STANDBY", "ACTIVE")
    )
    v_on = float(np.interp(t_on, rec.t_s, rec.v_m_s))
    assert allowance == pytest.approx(v_on * (back + crit.lock_grace_s - t_on), rel=1e-12)
    limit = limit_distance_m(case)
    assert rec.stopping_distance_m is not None
    assert limit < rec.stopping_distance_m <= crit.distance_factor * limit + allowance


def test_an_ecu_that_never_recovers_has_no_distance_judged() -> None:
    # Everything after the fault is the driver braking alone: nothing of the ECU's to judge
    # (its recovery fails instead).
    case = _case("dry", 80.0, "sensor-stop")
    case = Case(case.key, case.stop, Perturbation(fault="sensor-stop", fault_s=20.0), case.seed)
    row = evaluate(case, run_sim(case), Criteria())
    assert row.metrics.stopped
    assert row.verdicts.distance == "n/a"
    assert row.verdicts.recovery == "n/a"  # the car stopped before the fault ended
    assert isinstance(row.metrics.fallback_allowance_m, Absent)
