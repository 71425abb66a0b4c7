"""ECU receive supervision, qualified errors: single bad frames ride through, the window and
the timeout fail a message at exact boundaries, recovery, and the controller restart."""

from __future__ import annotations

from dataclasses import replace

import pytest

from dbc.codec import Decoded
from ecu.config import EcuConfig
from ecu.control import Measurement, make_controller
from ecu.control.fbl import FblState
from ecu.errors import ParameterError
from ecu.node import EcuNode
from ecu.reference import ReferenceModel
from ecu.status import EcuState
from ecu.supervision import Reason, RxSupervisor, SupervisionConfig
from tests.nodes.nodekit import CODEC, MS, Recorder, brake_demand, corrupt, wheel_speed

P = 10 * MS  # WHEEL_SPEED period (DBC)
FACTOR = EcuConfig().timeout_factor  # default receive timeout, in periods (4)
MAX_DELTA = EcuConfig().max_delta_counter  # default largest accepted counter step (3)


def ready(**config: object) -> tuple[EcuNode, Recorder]:
    """Valid BRAKE_DEMAND and WHEEL_SPEED (counter 0) at t = 0; one control step done.

    BRAKE_DEMAND is not on trial: its expected period is 1 s (timeout 4 s) unless given.
    """
    rec = Recorder()
    config.setdefault("brake_demand_period_ns", 1000 * MS)
    node = EcuNode(EcuConfig(controller="fbl", **config), controller=rec)  # type: ignore[arg-type]
    node.on_frame(brake_demand(0), 0)
    node.on_frame(wheel_speed(0), 0)
    node.on_tick(0)  # status sent: the next deadlines are the receive timeouts
    assert node.state is EcuState.STANDBY and len(rec.calls) == 1
    return node, rec


def decoded_ws(counter: int) -> Decoded:
    return CODEC.decode(wheel_speed(counter % 15))


def test_a_single_counter_jump_is_a_counted_rejection_and_control_continues() -> None:
    # A jump of MAX_DELTA + 1 (three lost frames); the frame after the rejected one is due
    # MAX_DELTA + 2 periods after the last valid frame, so a timeout of MAX_DELTA + 3 periods
    # puts only the counter rule on trial here (the default factor: below).
    node, rec = ready(timeout_factor=MAX_DELTA + 3)
    node.on_frame(wheel_speed(1), P)
    jump = 1 + MAX_DELTA + 1  # 2, 3 and 4 lost: delta 4
    assert node.on_frame(wheel_speed(jump, omega=1.0), jump * P) == []
    assert node.rejected == {**dict.fromkeys(Reason, 0), Reason.COUNTER: 1}
    assert node.state is EcuState.STANDBY and node.faults(jump * P) == set()
    assert len(rec.calls) == 2  # the jump frame updated nothing
    # resynchronised: delta 1
    assert node.on_frame(wheel_speed(jump + 1, omega=33.0), (jump + 1) * P) != []
    measurement, dt_s = rec.calls[-1]
    assert measurement.wheel_speed_rad_s == 33.0
    assert dt_s == pytest.approx(jump * P * 1e-9)  # from the last valid frame (0.05 s)


def test_by_default_a_lost_pair_rides_through_three_lost_frames_time_out_at_four_periods() -> None:
    """With the default timeout and counter step: two lost frames ride through, three time out."""
    node, rec = ready()
    node.on_frame(wheel_speed(1), P)
    last = 1 + MAX_DELTA  # 2 and 3 lost: delta 3, accepted 3 periods after the last valid
    assert node.on_frame(wheel_speed(last, omega=33.0), last * P) != []
    assert node.rejected_total == 0 and node.state is EcuState.STANDBY
    assert node.faults(last * P) == set()
    measurement, dt_s = rec.calls[-1]
    assert len(rec.calls) == 3 and measurement.wheel_speed_rad_s == 33.0
    assert dt_s == pytest.approx(MAX_DELTA * P * 1e-9)
    # Now three lost frames: the next one (delta 4) is due FACTOR periods after the last valid.
    threshold = last * P + FACTOR * P
    node.on_frame(wheel_speed(last + FACTOR), threshold - 1)  # early: rejected, not a FAULT
    assert node.rejected[Reason.COUNTER] == 1 and node.state is EcuState.STANDBY
    node.on_tick(threshold)  # 4 periods after the last valid frame, threshold included
    assert node.state is EcuState.FAULT
    assert node.faults(threshold) == {"FaultRxTimeout", "FaultCounter"}


def test_a_single_duplicate_is_dropped_counted_and_control_continues() -> None:
    node, rec = ready()
    node.on_frame(wheel_speed(1, omega=60.0), P)
    assert node.on_frame(wheel_speed(1, omega=60.0), P + 200_000) == []  # bus-level repeat
    assert node.rejected[Reason.REPEATED] == 1 and node.rejected_total == 1
    assert node.state is EcuState.STANDBY and node.faults(P + 200_000) == set()
    assert len(rec.calls) == 2
    node.on_frame(wheel_speed(2, omega=50.0), 2 * P)
    assert [m.wheel_speed_rad_s for m, _ in rec.calls] == [70.0, 60.0, 50.0]
    assert rec.calls[-1][1] == pytest.approx(0.01)  # dt from the valid frame, not the repeat


def test_a_single_bad_crc_is_counted_and_control_continues() -> None:
    node, rec = ready()
    node.on_frame(wheel_speed(1), P)
    assert node.on_frame(corrupt(wheel_speed(2, omega=1.0)), 2 * P) == []
    assert node.rejected[Reason.CRC] == 1 and node.state is EcuState.STANDBY
    assert node.faults(2 * P) == set()
    node.on_frame(wheel_speed(3, omega=44.0), 3 * P)  # delta 2 from the last read counter
    measurement, dt_s = rec.calls[-1]
    assert len(rec.calls) == 3 and measurement.wheel_speed_rad_s == 44.0
    assert dt_s == pytest.approx(0.02)


def test_duplicates_alone_never_qualify() -> None:
    node, _ = ready()
    for k in range(1, 25):  # a repeat storm inside one period
        node.on_frame(wheel_speed(0), k * 100_000)
    assert node.rejected[Reason.REPEATED] == 24 and node.state is EcuState.STANDBY
    node.on_frame(wheel_speed(1), P)
    assert node.rejected_total == 24 and node.state is EcuState.STANDBY


def three_crcs(node: EcuNode, bad: tuple[int, ...]) -> list[EcuState]:
    """WHEEL_SPEED k = 1..max(bad)+1 every period, corrupted at ``bad``; state after each."""
    states = []
    for k in range(1, max(bad) + 2):
        frame = wheel_speed(k)
        node.on_frame(corrupt(frame) if k in bad else frame, k * P)
        node.on_frame(brake_demand(k), k * P + 1)
        states.append(node.state)
    return states


def test_three_bad_crcs_within_ten_frames_fault_at_exactly_the_third() -> None:
    node, _ = ready()
    # Window at frame 8: frames 0..8 (nine), errors at 2, 5, 8.
    states = three_crcs(node, (2, 5, 8))
    assert all(s is EcuState.STANDBY for s in states[:7])  # frames 1..7, two errors
    assert states[7] is EcuState.FAULT  # frame 8: the third error
    assert node.faults(8 * P) == {"FaultCrc"} and node.rejected[Reason.CRC] == 3


def test_three_bad_crcs_spread_beyond_the_window_do_not_fault() -> None:
    node, _ = ready()
    # At frame 19 the window holds frames 10..19: the error of frame 1 has left it.
    states = three_crcs(node, (1, 10, 19))
    assert all(s is EcuState.STANDBY for s in states) and node.rejected[Reason.CRC] == 3


def test_the_window_boundary_exactly() -> None:
    sup = RxSupervisor(SupervisionConfig(P, error_window_frames=10, max_errors_in_window=2))
    for reason in (Reason.CRC, Reason.CRC):
        sup.reject(reason)
    for k in range(7):  # window: E E + 7 good = 9 frames
        assert sup.accept(decoded_ws(k), k, wheel_speed(k % 15).data) is None
    sup.reject(Reason.CRC)  # tenth frame: three errors in the window
    assert sup.failed and sup.faults == {Reason.CRC}
    sup = RxSupervisor(SupervisionConfig(P, error_window_frames=10, max_errors_in_window=2))
    sup.reject(Reason.CRC)
    sup.reject(Reason.CRC)
    for k in range(8):  # E E + 8 good: the next frame pushes the first error out
        sup.accept(decoded_ws(k), k, wheel_speed(k % 15).data)
    sup.reject(Reason.CRC)
    assert not sup.failed and sup.window_errors == 2


def test_mixed_errors_qualify_and_report_every_reason() -> None:
    node, _ = ready()
    node.on_frame(corrupt(wheel_speed(1)), P)
    node.on_frame(wheel_speed(4), 2 * P)  # counter jump (delta 4): resynchronised to 4
    assert node.state is EcuState.STANDBY
    node.on_frame(wheel_speed(5, wvalid=0), 2 * P + 1)
    assert node.state is EcuState.FAULT
    assert node.faults(2 * P + 1) == {"FaultCrc", "FaultCounter", "FaultRange"}


def test_a_frozen_counter_faults_exactly_at_the_timeout_after_the_last_valid_frame() -> None:
    node, rec = ready()
    node.on_frame(wheel_speed(1), P)  # the last valid frame
    for k in range(2, 1 + FACTOR):
        node.on_frame(wheel_speed(1), k * P)  # the sender froze: its last frame, again
    threshold = P + FACTOR * P
    node.on_frame(wheel_speed(1), threshold - 1)
    assert node.state is EcuState.STANDBY and node.faults(threshold - 1) == set()
    assert node.next_deadline_ns() == threshold
    node.on_frame(wheel_speed(1), threshold)
    assert node.state is EcuState.FAULT
    assert node.faults(threshold) == {"FaultRxTimeout", "FaultCounter"}
    assert node.rejected[Reason.REPEATED] == FACTOR + 1 and len(rec.calls) == 2


def test_a_sensor_that_stops_faults_at_the_timeout() -> None:
    node, _ = ready()
    node.on_frame(wheel_speed(1), P)
    threshold = P + FACTOR * P
    assert node.next_deadline_ns() == threshold
    node.on_tick(threshold - 1)
    assert node.state is EcuState.STANDBY
    node.on_tick(threshold)
    assert node.state is EcuState.FAULT and node.faults(threshold) == {"FaultRxTimeout"}
    assert node.rejected_total == 0


def faulted(**config: object) -> tuple[EcuNode, Recorder]:
    """A node put in FAULT by three bad WHEEL_SPEED CRCs at 10, 11, 12 ms (counter read: 0)."""
    node, rec = ready(**config)
    for k in range(3):
        node.on_frame(corrupt(wheel_speed(1)), P + k * MS)
    assert node.state is EcuState.FAULT
    return node, rec


def test_recovery_after_recovery_frames_good_frames() -> None:
    node, rec = faulted()
    for k in range(1, 5):  # four good frames: still FAULT, driver pressure through
        assert len(node.on_frame(wheel_speed(k), (k + 1) * P)) == 1
        node.on_frame(brake_demand(k), (k + 1) * P + 1)
        assert node.state is EcuState.FAULT and node.last_command is not None
        assert node.last_command.pressure_bar == 150.0 and not node.last_command.abs_active
    assert len(rec.calls) == 1
    node.on_frame(wheel_speed(5), 6 * P)  # the fifth: recovered, the controller steps again
    assert node.state is EcuState.STANDBY and len(rec.calls) == 2
    assert node.faults(6 * P) == set()
    node.on_frame(corrupt(wheel_speed(6)), 7 * P)  # the window restarted: one error is nothing
    assert node.state is EcuState.STANDBY


def test_an_error_restarts_recovery_a_duplicate_does_not() -> None:
    node, _ = faulted()
    node.on_frame(wheel_speed(1), 2 * P)
    node.on_frame(wheel_speed(2), 3 * P)
    node.on_frame(wheel_speed(2), 3 * P + 1)  # duplicate: the streak stays at 2
    node.on_frame(wheel_speed(3), 4 * P)
    node.on_frame(wheel_speed(3), 4 * P + 1)  # duplicate: still 3
    node.on_frame(corrupt(wheel_speed(4)), 5 * P)  # error: the streak restarts
    for k in range(5, 9):
        node.on_frame(wheel_speed(k), (k + 1) * P)
    assert node.state is EcuState.FAULT  # four good since the error
    node.on_frame(wheel_speed(9), 10 * P)
    assert node.state is EcuState.STANDBY


@pytest.mark.parametrize("first", ["timeout", "crc"])
def test_a_timeout_during_recovery_restarts_it_whatever_failed_first(first: str) -> None:
    # Failed (by a timeout, or by bad CRCs), one good frame, then silence past the timeout
    # again: the message has timed out anew, so recovery needs recovery_frames good frames
    # from there, whether or not the failure already had the timeout among its reasons.
    node, _ = ready()
    if first == "timeout":
        t = FACTOR * P
        node.on_tick(t)  # no WHEEL_SPEED since 0: timed out
    else:
        for k in range(3):
            node.on_frame(corrupt(wheel_speed(1)), P + k * MS)
        t = P + 2 * MS
    assert node.state is EcuState.FAULT
    t += P
    node.on_frame(wheel_speed(1), t)  # good frame 1 of recovery_frames
    t += FACTOR * P
    node.on_tick(t)  # timed out again
    assert node.faults(t) >= {"FaultRxTimeout"}
    for k in range(2, 6):  # four more good frames: not consecutive with the first
        t += P
        node.on_frame(wheel_speed(k), t)
    assert node.state is EcuState.FAULT
    t += P
    node.on_frame(wheel_speed(6), t)  # the fifth since the second timeout
    assert node.state is EcuState.STANDBY


def test_duplicates_do_not_delay_recovery() -> None:
    node, _ = faulted()
    for k in range(1, 5):
        node.on_frame(wheel_speed(k), (k + 1) * P)
        node.on_frame(wheel_speed(k), (k + 1) * P + 1)
    node.on_frame(wheel_speed(5), 6 * P)
    assert node.state is EcuState.STANDBY


MEAS = {"omega": 59.0, "v": 20.0}  # slip 0.115 at 150 bar: the FBL is active


def on_the_wire() -> Measurement:
    """MEAS and 150 bar as the ECU decodes them (DBC quantisation)."""
    ws = CODEC.decode(wheel_speed(0, **MEAS)).signals
    bd = CODEC.decode(brake_demand(0)).signals
    return Measurement(
        float(ws["WheelSpeed"]), float(ws["VehicleSpeed"]), float(bd["DriverPressure"])
    )


@pytest.mark.parametrize("keep", [True, False])
def test_the_controller_restarts_with_the_reference_kept_or_not(keep: bool) -> None:
    node = EcuNode(EcuConfig(controller="fbl", recovery_keeps_reference=keep))
    ctl = make_controller("fbl")
    meas = on_the_wire()
    dt_s = P * 1e-9  # as the node computes it
    node.on_frame(brake_demand(0), 0)
    node.on_frame(wheel_speed(0, **MEAS), 0)
    state = ctl.initial_state()
    state, _ = ctl.step(state, meas, dt_s)
    for k in range(1, 6):  # ABS active for 50 ms: λd has left 0
        node.on_frame(brake_demand(k), k * P - 1)
        node.on_frame(wheel_speed(k, **MEAS), k * P)
        state, want = ctl.step(state, meas, dt_s)
        assert node.last_command == want and node.state is EcuState.ACTIVE
    assert isinstance(state, FblState) and state.lambda_d > 0.0
    fault_ns = 5 * P + 3 * MS
    for j in range(3):
        node.on_frame(corrupt(wheel_speed(6)), fault_ns - 2 * MS + j * MS)
    assert node.state is EcuState.FAULT
    for k in range(6, 11):
        node.on_frame(brake_demand(k), k * P - 1)
        node.on_frame(wheel_speed(k, **MEAS), k * P)
    assert node.state is EcuState.ACTIVE  # recovered on the fifth frame, at 100 ms
    lambda_d = ReferenceModel().step(state.lambda_d, (10 * P - fault_ns) * 1e-9)
    restart = replace(ctl.initial_state(), lambda_d=lambda_d) if keep else ctl.initial_state()
    _, want = ctl.step(restart, meas, dt_s)
    assert node.last_command == want


def test_a_reference_that_never_started_stays_at_zero() -> None:
    node = EcuNode(EcuConfig(controller="fbl"))
    ctl = make_controller("fbl")
    slow = {"omega": 0.5, "v": 0.5}  # below 4 km/h: handed back, λd = 0
    node.on_frame(brake_demand(0), 0)
    node.on_frame(wheel_speed(0, **slow), 0)
    for j in range(3):
        node.on_frame(corrupt(wheel_speed(1)), 2 * MS + j)
    for k in range(1, 6):
        node.on_frame(wheel_speed(k, **MEAS), k * P)
    _, want = ctl.step(ctl.initial_state(), on_the_wire(), P * 1e-9)
    assert node.state is EcuState.ACTIVE and node.last_command == want


def test_supervision_config_validates_the_window() -> None:
    with pytest.raises(ParameterError):
        SupervisionConfig(P, error_window_frames=0)
    with pytest.raises(ParameterError):
        SupervisionConfig(P, error_window_frames=3, max_errors_in_window=3)
    with pytest.raises(ParameterError):
        EcuNode(EcuConfig(max_errors_in_window=-1))
