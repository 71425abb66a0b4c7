"""`tools.common.runs.speed_estimate_errors`: each logged estimate against the ground truth of
the sample it was computed from, and no other."""

from __future__ import annotations

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from tools.common.runs import speed_estimate_errors
from vbus.result import LoggedFrame

CODEC = Codec()
MS = 1_000_000
V0_M_S = 22.22


def _entry(
    t_ns: int, name: str, signals: dict[str, float | int | str], counter: int
) -> LoggedFrame:
    frame: Frame = CODEC.encode(name, signals, counter if CODEC.is_protected(name) else None)
    return LoggedFrame(t_ns, "", frame, t_ns)


def _sample(t_ns: int, counter: int, wheel_rad_s: float) -> LoggedFrame:
    signals = {"WheelSpeed": wheel_rad_s, "VehicleSpeed": 0.0}
    return _entry(
        t_ns, "WHEEL_SPEED", signals | {"WheelSpeedValid": 1, "VehicleSpeedValid": 0}, counter
    )


def _truth(t_ns: int, speed_m_s: float) -> LoggedFrame:
    signals = {"TrueSlip": 0.0, "BrakeTorque": 0.0, "Distance": 0.0, "RoadMu": 0.8}
    return _entry(t_ns, "PLANT_STATE", signals | {"TrueVehicleSpeed": speed_m_s}, 0)


def _estimate(t_ns: int, counter: int, speed_m_s: float) -> LoggedFrame:
    signals = {"ReferenceSpeedValid": 1, "WheelUsed": 1, "ReferenceSpeed": speed_m_s}
    signals |= {"AccelOffset": 0.0, "ExtrapolationTime": 0.0}
    return _entry(t_ns, "ECU_SPEED_ESTIMATE", signals, counter)


def test_the_last_parked_estimate_is_not_judged_against_the_stops_first_truth() -> None:
    """Parked (0 m/s, no PLANT_STATE) until a stop starts 3 ms after the last parked sample:
    the estimate computed from that sample (0 m/s) has the stop's first PLANT_STATE (22.22 m/s)
    within half a cycle, but logged after the stop's first sample, so it is that sample's
    truth, not the parked one's. Before, the pair counted: an error of 22.22 m/s in a run
    whose estimate was exact (a real-bus test failed on it whenever the stop began less than
    5 ms after a parked sample)."""
    log = []
    for k, t_ms in enumerate((0, 10, 20)):  # parked
        log += [_sample(t_ms * MS, k, 0.0), _estimate(t_ms * MS + MS, k, 0.0)]
    for k, t_ms in enumerate((23, 33, 43)):  # the stop, each tick's truth after its sample
        speed = V0_M_S - 0.1 * k
        log += [_sample(t_ms * MS, 3 + k, speed / 0.3), _truth(t_ms * MS + 300_000, speed)]
        log.append(_estimate(t_ms * MS + MS, 3 + k, speed + 0.01))
    errors = speed_estimate_errors(log, CODEC)
    assert errors is not None
    rms, worst, samples = errors
    assert samples == 3
    assert rms == pytest.approx(0.01, abs=1e-9) and worst == pytest.approx(0.01, abs=1e-9)


def test_with_samples_faster_than_the_truth_only_the_samples_with_their_own_are_judged() -> None:
    """WHEEL_SPEED every 1 ms, PLANT_STATE every 10 ms (each right after its tick's sample):
    a sample judged against a neighbour's truth, before or after it, would be off by the
    deceleration over the gap; only the samples of the PLANT_STATE ticks are judged, exactly."""
    log = []
    for k in range(40):
        t_ns = k * MS
        speed = V0_M_S - 0.01 * k  # 10 m/s2
        log.append(_sample(t_ns, k % 15, speed / 0.3))
        if k % 10 == 0:
            log.append(_truth(t_ns + 100_000, speed))
        log.append(_estimate(t_ns + 500_000, k % 15, speed))
    errors = speed_estimate_errors(log, CODEC)
    assert errors is not None
    rms, worst, samples = errors
    assert samples == 4
    assert rms == pytest.approx(0.0, abs=1e-9) and worst == pytest.approx(0.0, abs=1e-9)
