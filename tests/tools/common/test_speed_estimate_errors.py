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


def _estimate(t_ns: int, counter: int, speed_m_s: float, sample_counter: int) -> LoggedFrame:
    signals = {"ReferenceSpeedValid": 1, "WheelUsed": 1, "ReferenceSpeed": speed_m_s}
    signals |= {"AccelOffset": 0.0, "ExtrapolationTime": 0.0, "SampleCounter": sample_counter}
    return _entry(t_ns, "ECU_SPEED_ESTIMATE", signals, counter)


def _judged(log: list[LoggedFrame], samples: int, error_m_s: float) -> None:
    """``log``'s estimates are judged over ``samples`` samples, every error ``error_m_s``."""
    errors = speed_estimate_errors(log, CODEC)
    assert errors is not None
    rms, worst, judged = errors
    assert judged == samples
    assert rms == pytest.approx(error_m_s, abs=1e-9) and worst == pytest.approx(error_m_s, abs=1e-9)


def test_the_last_parked_estimate_is_not_judged_against_the_stops_first_truth() -> None:
    """Parked (0 m/s, no PLANT_STATE) until a stop starts 3 ms after the last parked sample:
    the estimate computed from that sample (0 m/s) has the stop's first PLANT_STATE (22.22 m/s)
    within half a cycle, but logged after the stop's first sample, so it is that sample's
    truth, not the parked one's. Before, the pair counted: an error of 22.22 m/s in a run
    whose estimate was exact (a real-bus test failed on it whenever the stop began less than
    5 ms after a parked sample)."""
    log = []
    for k, t_ms in enumerate((0, 10, 20)):  # parked
        log += [_sample(t_ms * MS, k, 0.0), _estimate(t_ms * MS + MS, k, 0.0, k)]
    for k, t_ms in enumerate((23, 33, 43)):  # the stop, each tick's truth after its sample
        speed = V0_M_S - 0.1 * k
        log += [_sample(t_ms * MS, 3 + k, speed / 0.3), _truth(t_ms * MS + 300_000, speed)]
        log.append(_estimate(t_ms * MS + MS, 3 + k, speed + 0.01, 3 + k))
    _judged(log, 3, 0.01)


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
        log.append(_estimate(t_ns + 500_000, k % 15, speed, k % 15))
    _judged(log, 4, 0.0)


def _stop_with_a_lagging_ecu(lag_samples: int) -> list[LoggedFrame]:
    """Parked three samples (0 m/s, no PLANT_STATE), then a stop of 30 samples at 10 m/s2,
    each tick's PLANT_STATE 4 ms after its sample (the plant preempted between its two
    frames); the ECU's estimate of each sample (exact but for +0.01 m/s) logged only after
    ``lag_samples`` more samples, as an ECU on a starved host sends it."""
    ticks: list[tuple[int, float | None]] = [(k * 10 * MS, None) for k in range(3)]
    ticks += [((30 + 10 * k) * MS, V0_M_S - 0.1 * k) for k in range(30)]
    log: list[LoggedFrame] = []
    for index, (t_ns, speed) in enumerate(ticks):
        wheel = 0.0 if speed is None else speed / 0.3
        log.append(_sample(t_ns, index % 15, wheel))
        if speed is not None:
            log.append(_truth(t_ns + 4 * MS, speed))
        source = index - lag_samples
        if source >= 0:
            source_speed = ticks[source][1]
            estimate = 0.0 if source_speed is None else source_speed + 0.01
            log.append(_estimate(t_ns + 6 * MS, source % 15, estimate, source % 15))
    return log


@pytest.mark.parametrize("lag_samples", [0, 1, 2, 5])
def test_a_lagging_ecu_and_a_preempted_plant_pair_each_estimate_with_its_own_sample(
    lag_samples: int,
) -> None:
    """By the counters and the log's order, not by time: an estimate logged samples after the
    one it came from is judged against that one's truth, a PLANT_STATE logged 4 ms after its
    sample (more than half its cycle) is still that sample's, and the parked samples' estimates
    (0 m/s, logged after the stop began) have no truth. Paired by time instead, the last
    parked estimate met the stop's first truth: an error of 22.22 m/s (a real-bus test failed
    on it when its host starved the ECU)."""
    # the last estimates are not yet logged
    _judged(_stop_with_a_lagging_ecu(lag_samples), 30 - lag_samples, 0.01)


def test_an_estimate_whose_sample_is_not_in_the_log_is_left_out() -> None:
    """Its sample dropped before the logger saw it (or one counter cycle back): no truth to
    judge it by, rather than a neighbour's."""
    log = _stop_with_a_lagging_ecu(0)
    dropped = next(i for i, e in enumerate(log) if e.frame.arbitration_id == 0xB0 and i > 20)
    del log[dropped]
    errors = speed_estimate_errors(log, CODEC)
    assert errors is not None
    assert errors[2] == 29


def test_a_truth_logged_after_the_estimate_is_still_its_samples() -> None:
    """The ECU's frames outrank PLANT_STATE on the bus, so the estimate can be logged between
    its sample and that sample's PLANT_STATE: still that sample's truth."""
    log = _stop_with_a_lagging_ecu(0)
    truth_id = CODEC.frame_id("PLANT_STATE")
    truths = [i for i, e in enumerate(log[:-1]) if e.frame.arbitration_id == truth_id]
    for index in truths:  # each followed by its sample's estimate
        log[index], log[index + 1] = log[index + 1], log[index]
    errors = speed_estimate_errors(log, CODEC)
    assert errors is not None
    assert errors[2] == 30 and errors[1] == pytest.approx(0.01, abs=1e-9)


@pytest.mark.parametrize("dropped_tick", [8, 20, 25, 32])
def test_a_dropped_sample_leaves_its_estimate_out_wherever_it_is(dropped_tick: int) -> None:
    """A sample missing from the log, any tick of the stop (the 15th sample back has the
    same counter: 150 ms off, an error of 1.49 m/s when it was taken for the dropped one's),
    the last one included: its estimate is left out, every other judged exactly."""
    log = _stop_with_a_lagging_ecu(0)
    samples = [
        i for i, e in enumerate(log) if e.frame.arbitration_id == CODEC.frame_id("WHEEL_SPEED")
    ]
    del log[samples[dropped_tick]]
    _judged(log, 29, 0.01)


def test_a_frame_that_fails_its_crc_is_no_sample_and_no_crash() -> None:
    log = _stop_with_a_lagging_ecu(0)
    index = next(
        i
        for i, e in enumerate(log)
        if e.frame.arbitration_id == CODEC.frame_id("WHEEL_SPEED") and i > 30
    )
    bad = log[index]
    corrupt = bytes([bad.frame.data[0] ^ 0xFF]) + bad.frame.data[1:]
    log[index] = LoggedFrame(bad.time_ns, "", Frame(bad.frame.arbitration_id, corrupt), bad.time_ns)
    errors = speed_estimate_errors(log, CODEC)
    assert errors is not None and errors[2] == 29
