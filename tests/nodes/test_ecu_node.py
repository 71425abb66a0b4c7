"""ECU node: supervision at exact boundaries, state machine, status, ignored frames, triggers."""

from __future__ import annotations

import pytest

from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState, StatusEncoder
from ecu.supervision import Reason
from tests.nodes.nodekit import (
    CODEC,
    MS,
    Recorder,
    brake_demand,
    command,
    corrupt,
    out_of_range,
    wheel_speed,
)


def ready_node(recorder: Recorder | None = None, **config: object) -> tuple[EcuNode, Recorder]:
    """An ECU that has received one valid BRAKE_DEMAND then one WHEEL_SPEED at t = 0."""
    rec = recorder if recorder is not None else Recorder()
    node = EcuNode(EcuConfig(controller="fbl", **config), controller=rec)  # type: ignore[arg-type]
    assert node.on_frame(brake_demand(0), 0) == []
    node.on_frame(wheel_speed(0), 0)
    return node, rec


def decode_cmd(frames: list[Frame]) -> dict[str, object]:
    (frame,) = frames
    decoded = CODEC.decode(frame)
    assert decoded.name == "BRAKE_PRESSURE_CMD"
    return decoded.signals


def test_init_until_every_consumed_message_arrived_and_no_command_meanwhile() -> None:
    rec = Recorder()
    node = EcuNode(EcuConfig(controller="fbl"), controller=rec)
    assert node.state is EcuState.INIT
    assert node.on_frame(wheel_speed(0), 0) == []  # no driver demand known yet
    assert node.state is EcuState.INIT and rec.calls == []
    node.on_frame(brake_demand(0), 1)
    assert node.state is EcuState.STANDBY
    assert decode_cmd(node.on_frame(wheel_speed(1), 10 * MS)) == {
        "PressureCmd": 150.0,
        "AbsActive": 0,
        "PressureCmdInvalid": 0,
    }


def default_timeout_ns(message: str) -> int:
    """The default receive timeout of `message`: the default factor x its DBC period."""
    period = CODEC.period_ns(message)
    assert period is not None
    return EcuConfig().timeout_factor * period


@pytest.mark.parametrize("message", ["WHEEL_SPEED", "BRAKE_DEMAND"])
def test_timeout_at_threshold_not_one_ns_before(message: str) -> None:
    threshold_ns = default_timeout_ns(message)
    node, _ = ready_node()
    # Keep the other message alive so only `message` can time out.
    other = brake_demand if message == "WHEEL_SPEED" else wheel_speed
    for k in range(1, threshold_ns // (10 * MS)):
        node.on_frame(other(k), k * 10 * MS)
    node.on_tick(threshold_ns - 1)
    assert node.state is not EcuState.FAULT
    assert "FaultRxTimeout" not in node.faults(threshold_ns - 1)
    node.on_tick(threshold_ns)
    assert node.state is EcuState.FAULT
    assert node.faults(threshold_ns) == {"FaultRxTimeout"}


def test_timeout_is_a_stated_multiple_of_an_overridden_period() -> None:
    factor = EcuConfig().timeout_factor + 1  # not the default: the stated factor is on trial
    node, _ = ready_node(wheel_speed_period_ns=2 * MS, timeout_factor=factor)
    node.on_tick(factor * 2 * MS - 1)
    assert node.state is EcuState.STANDBY
    node.on_tick(factor * 2 * MS)
    assert node.state is EcuState.FAULT


def bad_frames() -> list[tuple[str, Frame, Reason, str]]:
    ok = {"WheelSpeed": 70.0, "VehicleSpeed": 22.0, "WheelSpeedValid": 1, "VehicleSpeedValid": 1}
    return [
        ("crc", corrupt(wheel_speed(1, omega=1.0)), Reason.CRC, "FaultCrc"),
        (
            "length",
            Frame(wheel_speed(1).arbitration_id, wheel_speed(1).data[:7]),
            Reason.LENGTH,
            "FaultCrc",
        ),
        (
            "range",
            out_of_range("WHEEL_SPEED", {**ok, "WheelSpeed": 500.0}, 1),
            Reason.RANGE,
            "FaultRange",
        ),
        ("repeated", wheel_speed(0), Reason.REPEATED, "FaultCounter"),  # the same bytes again
        # The same counter with other bytes: a second sender (a spoofer ahead of the genuine).
        ("conflict", wheel_speed(0, omega=1.0), Reason.CONFLICT, "FaultCounter"),
        ("jump", wheel_speed(4, omega=1.0), Reason.COUNTER, "FaultCounter"),
        ("wheel invalid", wheel_speed(1, omega=1.0, wvalid=0), Reason.INVALID, "FaultRange"),
        ("speed invalid", wheel_speed(1, omega=1.0, vvalid=0), Reason.INVALID, "FaultRange"),
    ]


@pytest.mark.parametrize(
    ("label", "frame", "reason", "bit"), bad_frames(), ids=[b[0] for b in bad_frames()]
)
def test_an_invalid_frame_updates_nothing_and_is_counted(
    label: str, frame: Frame, reason: Reason, bit: str
) -> None:
    node, rec = ready_node()
    deadline = node.next_deadline_ns()
    assert node.on_frame(frame, 5 * MS) == []
    assert len(rec.calls) == 1  # no control step on a bad frame
    assert node.rejected[reason] == 1 and node.rejected_total == 1
    # One bad frame is not a qualified error (test_ecu_qualification.py): no FAULT.
    assert node.state is EcuState.STANDBY and node.faults(5 * MS) == set()
    assert node.next_deadline_ns() == deadline  # the receive time (timeout) did not move
    # The next good frame sees the measurement and dt of the last *valid* one.
    node.on_frame(wheel_speed(2 if reason is not Reason.COUNTER else 5), 10 * MS)
    measurement, dt_s = rec.calls[-1]
    assert measurement.wheel_speed_rad_s == 70.0
    assert dt_s == pytest.approx(0.010)


@pytest.mark.parametrize(
    ("label", "frame", "reason", "bit"), bad_frames(), ids=[b[0] for b in bad_frames()]
)
def test_each_error_reports_its_fault_bit_when_it_qualifies(
    label: str, frame: Frame, reason: Reason, bit: str
) -> None:
    # max_errors_in_window = 0: the first error qualifies, a duplicate never does by itself.
    node, _ = ready_node(max_errors_in_window=0)
    node.on_frame(frame, 5 * MS)
    if reason is Reason.REPEATED:
        assert node.state is EcuState.STANDBY and node.faults(5 * MS) == set()
    else:
        assert node.state is EcuState.FAULT and node.faults(5 * MS) == {bit}


def test_a_replayed_frame_is_rejected() -> None:
    node, rec = ready_node()
    old = wheel_speed(1, omega=60.0)
    node.on_frame(old, 10 * MS)
    node.on_frame(wheel_speed(2, omega=50.0), 20 * MS)
    node.on_frame(old, 25 * MS)  # exact bytes of an earlier frame
    assert node.rejected[Reason.COUNTER] == 1
    node.on_frame(old, 26 * MS)  # and once more, now a repeat
    assert node.rejected[Reason.REPEATED] == 1
    assert [m.wheel_speed_rad_s for m, _ in rec.calls] == [70.0, 60.0, 50.0]


def test_two_lost_frames_are_tolerated_a_jump_of_four_is_a_counter_error() -> None:
    node, _ = ready_node()
    max_delta = EcuConfig().max_delta_counter  # 3: two lost frames
    last = max_delta * 10 * MS
    node.on_frame(wheel_speed(max_delta), last)  # delta 3: frames 1 and 2 lost
    assert node.rejected_total == 0 and node.state is EcuState.STANDBY
    # delta 4, one ns before the timeout (so only the counter rule is on trial)
    node.on_frame(wheel_speed(2 * max_delta + 1), last + default_timeout_ns("WHEEL_SPEED") - 1)
    assert node.rejected[Reason.COUNTER] == 1


def test_counter_wraps_at_the_dbc_modulus() -> None:
    node, _ = ready_node()
    for k in range(1, 40):
        node.on_frame(wheel_speed(k), k * 10 * MS)
        node.on_frame(brake_demand(k), k * 10 * MS)
    assert node.rejected_total == 0


def test_state_machine_walks_every_transition() -> None:
    rec = Recorder()
    node = EcuNode(EcuConfig(controller="fbl", recovery_frames=5), controller=rec)
    assert node.state is EcuState.INIT
    node.on_frame(brake_demand(0, 120.0), 0)
    node.on_frame(wheel_speed(0), 0)
    assert node.state is EcuState.STANDBY
    rec.active = True
    assert decode_cmd(node.on_frame(wheel_speed(1), 10 * MS)) == {
        "PressureCmd": 42.0,
        "AbsActive": 1,
        "PressureCmdInvalid": 0,
    }
    assert node.state is EcuState.ACTIVE
    for k in range(3):  # the third error in the window qualifies
        assert node.state is EcuState.ACTIVE
        node.on_frame(corrupt(brake_demand(1, 10.0)), 15 * MS + k)
    assert node.state is EcuState.FAULT
    # FAULT with BRAKE_DEMAND failed: hand back (AbsActive = 0) and no claim of the driver's
    # pressure (PressureCmd 0, PressureCmdInvalid 1) until BRAKE_DEMAND has recovered, although
    # its frames are valid again; no controller step.
    steps = len(rec.calls)
    for k in range(2, 6):  # four good WHEEL_SPEED frames: not yet recovered
        assert decode_cmd(node.on_frame(wheel_speed(k), k * 10 * MS)) == {
            "PressureCmd": 0.0,
            "AbsActive": 0,
            "PressureCmdInvalid": 1,
        }
        node.on_frame(brake_demand(k, 120.0), k * 10 * MS + 1)
    assert node.state is EcuState.FAULT and len(rec.calls) == steps
    node.on_frame(brake_demand(6, 120.0), 60 * MS + 1)  # fifth good BRAKE_DEMAND
    assert node.state is EcuState.STANDBY
    node.on_frame(wheel_speed(6), 60 * MS + 2)
    assert node.state is EcuState.ACTIVE
    rec.active = False
    node.on_frame(wheel_speed(7), 70 * MS)
    assert node.state is EcuState.STANDBY


def test_low_speed_handback_with_the_real_controller() -> None:
    node = EcuNode(EcuConfig(controller="fbl"))
    node.on_frame(brake_demand(0, 150.0), 0)
    node.on_frame(wheel_speed(0, omega=60.0, v=20.0), 0)
    signals = decode_cmd(node.on_frame(wheel_speed(1, omega=59.0, v=20.0), 10 * MS))
    assert signals["AbsActive"] == 1 and node.state is EcuState.ACTIVE
    slow = 3.9 / 3.6
    signals = decode_cmd(node.on_frame(wheel_speed(2, omega=slow / 0.3 * 0.9, v=slow), 20 * MS))
    assert signals == {"PressureCmd": 150.0, "AbsActive": 0, "PressureCmdInvalid": 0}
    assert node.state is EcuState.STANDBY


def test_ecu_status_content_and_schedule() -> None:
    node, _ = ready_node(recorder=Recorder(active=True))
    assert node.next_deadline_ns() == 0
    (status,) = node.on_tick(0)
    decoded = CODEC.decode(status)
    assert decoded.name == "ECU_STATUS" and decoded.counter == 0
    node.on_frame(wheel_speed(1), 10 * MS)
    node.on_frame(corrupt(wheel_speed(2)), 20 * MS)
    node.on_frame(wheel_speed(0), 21 * MS)  # a stale counter
    ws_timeout = 10 * MS + default_timeout_ns("WHEEL_SPEED")  # from the 10 ms frame
    bd_timeout = default_timeout_ns("BRAKE_DEMAND")  # from t = 0
    assert ws_timeout < bd_timeout < 100 * MS  # both before the next status
    assert node.next_deadline_ns() == ws_timeout
    node.on_tick(ws_timeout)  # FAULT: from here BRAKE_PRESSURE_CMD goes out every cycle too
    cmd_period = CODEC.period_ns("BRAKE_PRESSURE_CMD")
    assert cmd_period is not None
    deadlines = []
    while (t := node.next_deadline_ns()) < 100 * MS:
        deadlines.append(t)
        node.on_tick(t)
    expected = sorted({*range(ws_timeout + cmd_period, 100 * MS, cmd_period), bd_timeout})
    assert deadlines == expected
    assert node.next_deadline_ns() == 100 * MS
    frames = node.on_tick(100 * MS)
    assert sorted(CODEC.decode(f).name for f in frames) == ["BRAKE_PRESSURE_CMD", "ECU_STATUS"]
    (status,) = [f for f in frames if f.arbitration_id == CODEC.frame_id("ECU_STATUS")]
    decoded = CODEC.decode(status)
    assert decoded.counter == 1
    assert decoded.signals == {
        "EcuState": "FAULT",
        "Controller": "FBL",
        "FaultRxTimeout": 1,
        "FaultCrc": 1,
        "FaultCounter": 1,
        "FaultRange": 0,
        "RejectedFrames": 2,
        "SlipEstimate": 0.125,
        "AuthFailures": 0,
        "FaultSinceLastStatus": 1,
    }


def test_late_status_tick_sends_one_frame_and_returns_to_schedule() -> None:
    node, _ = ready_node()
    node.on_tick(0)
    status_id = CODEC.frame_id("ECU_STATUS")
    # 350 ms without input is also a FAULT, so a FAULT command goes out with the status.
    late = node.on_tick(350 * MS)
    assert [f.arbitration_id for f in late].count(status_id) == 1
    status_times = []
    while (t := node.next_deadline_ns()) <= 400 * MS:
        if any(f.arbitration_id == status_id for f in node.on_tick(t)):
            status_times.append(t)
    assert status_times == [400 * MS]


def test_rejected_frames_saturate_at_the_signal_maximum() -> None:
    encoder = StatusEncoder(CODEC, "fblpid")
    frame = encoder.encode(EcuState.STANDBY, set(), 10**6, 5.0)
    signals = CODEC.decode(frame).signals
    assert signals["RejectedFrames"] == 65535 and signals["SlipEstimate"] == 2.0
    assert signals["Controller"] == "FBLPID"


def not_consumed() -> list[Frame]:
    plant_state = CODEC.encode(
        "PLANT_STATE",
        {
            "TrueSlip": 0.1,
            "BrakeTorque": 900,
            "RoadMu": 0.85,
            "Distance": 5.0,
            "TrueVehicleSpeed": 20.0,
        },
    )
    status = StatusEncoder(CODEC, "fbl").encode(EcuState.FAULT, {"FaultCrc"}, 3, 0.5)
    ws = wheel_speed(1)
    return [
        plant_state,
        status,
        command(1),
        Frame(0x7FF, b"\xff" * 8),
        Frame(ws.arbitration_id, ws.data, is_extended_id=True),
        Frame(plant_state.arbitration_id, b"\x00"),  # malformed, but not ours to judge
    ]


def test_frames_not_consumed_are_ignored_and_not_counted() -> None:
    node, rec = ready_node()
    for k, frame in enumerate(not_consumed()):
        assert node.on_frame(frame, MS + k) == []
    assert node.rejected_total == 0 and node.state is EcuState.STANDBY
    assert node.faults(2 * MS) == set() and len(rec.calls) == 1


def test_absurd_plant_state_frames_change_no_ecu_output() -> None:
    """Behavioural: the plant's ground truth, however absurd, changes nothing the ECU sends."""
    absurd = [
        CODEC.encode(
            "PLANT_STATE",
            {
                "TrueSlip": -1.0,
                "BrakeTorque": 2047,
                "RoadMu": 0.0,
                "Distance": 1e4,
                "TrueVehicleSpeed": 0.0,
            },
        ),
        Frame(CODEC.frame_id("PLANT_STATE"), bytes(range(8))),
    ]
    outputs: list[list[bytes]] = []
    for inject in (False, True):
        node = EcuNode(EcuConfig(controller="fblpid"))
        sent: list[bytes] = []
        for k in range(60):
            t = k * 10 * MS
            if inject:
                for frame in absurd:
                    sent += [f.data for f in node.on_frame(frame, t)]
            sent += [f.data for f in node.on_tick(t)]
            if k % 2 == 0:
                sent += [f.data for f in node.on_frame(brake_demand(k // 2, 150.0), t)]
            omega = (20.0 - 0.1 * k) / 0.3 * (1 - min(0.3, 0.01 * k))
            sent += [
                f.data for f in node.on_frame(wheel_speed(k, omega=omega, v=20.0 - 0.1 * k), t)
            ]
        outputs.append(sent)
    assert outputs[0] == outputs[1] and len(outputs[0]) > 60


def test_time_trigger_steps_at_phase_plus_k_periods() -> None:
    rec = Recorder()
    node = EcuNode(
        EcuConfig(
            controller="fbl", trigger="time", period_ns=5 * MS, phase_ns=2 * MS, status_phase_ns=1
        ),
        controller=rec,
    )
    node.on_frame(brake_demand(0), 0)
    assert node.on_frame(wheel_speed(0), 0) == []  # no step on reception
    assert node.next_deadline_ns() == 1
    node.on_tick(1)  # status only
    assert node.next_deadline_ns() == 2 * MS
    assert node.on_tick(2 * MS - 1) == []
    (frame,) = node.on_tick(2 * MS)
    assert CODEC.decode(frame).name == "BRAKE_PRESSURE_CMD"
    assert node.next_deadline_ns() == 7 * MS
    node.on_frame(wheel_speed(1, omega=33.0), 4 * MS)
    node.on_tick(7 * MS)
    assert [(m.wheel_speed_rad_s, dt) for m, dt in rec.calls] == [(70.0, 0.005), (33.0, 0.005)]
    node.on_tick(23 * MS)  # late: one step, back on the 5 ms grid
    assert len(rec.calls) == 3 and node.next_deadline_ns() == 27 * MS


def test_event_trigger_dt_is_the_receive_interval_clamped() -> None:
    node, rec = ready_node()
    node.on_frame(wheel_speed(1), 7 * MS)
    node.on_frame(wheel_speed(2), 7 * MS + 100)  # burst: clamped to 0.25 x 10 ms
    node.on_frame(wheel_speed(3), 25 * MS)
    assert [dt for _, dt in rec.calls] == pytest.approx([0.010, 0.007, 0.0025, 0.0179999])


def test_a_fault_shorter_than_the_status_period_is_reported_in_the_next_status() -> None:
    """Bad-CRC WHEEL_SPEED frames just after one ECU_STATUS put the ECU in FAULT (it hands the
    brake to the driver), good ones recover it before the next: that status is a snapshot
    (EcuState and the fault flags say nothing), so it carries FaultSinceLastStatus 1; the one
    after, 0. Before, a stranger could fault the ECU 100 ms in every 100 unreported."""
    node, _ = ready_node()
    status_id = CODEC.frame_id("ECU_STATUS")

    def status_at(now_ns: int) -> dict[str, object]:
        (frame,) = [f for f in node.on_tick(now_ns) if f.arbitration_id == status_id]
        return dict(CODEC.decode(frame).signals)

    first = status_at(0)
    assert first["FaultSinceLastStatus"] == 0 and first["EcuState"] != "FAULT"
    ws_counter, bd_counter, now = 1, 1, MS
    while node.state is not EcuState.FAULT:
        node.on_frame(corrupt(wheel_speed(ws_counter)), now)
        now += MS
        assert now < 10 * MS, "bad CRC frames did not fault the ECU"
    faulted_at = now
    while node.state is EcuState.FAULT:
        now += 10 * MS
        node.on_frame(wheel_speed(ws_counter % 15), now)
        ws_counter += 1
        if now % (20 * MS) == 0:
            node.on_frame(brake_demand(bd_counter % 15), now)
            bd_counter += 1
        assert now < 100 * MS, "the ECU did not recover before the next status"
    assert now > faulted_at

    def healthy_until(end_ns: int) -> None:  # both messages every 10 ms, the ticks between
        nonlocal now, ws_counter, bd_counter
        while now + 10 * MS < end_ns:
            now += 10 * MS
            node.on_frame(wheel_speed(ws_counter % 15), now)
            node.on_frame(brake_demand(bd_counter % 15), now)
            ws_counter, bd_counter = ws_counter + 1, bd_counter + 1
            while (deadline := node.next_deadline_ns()) <= now:
                node.on_tick(deadline)

    healthy_until(100 * MS)
    reported = status_at(100 * MS)
    assert reported["EcuState"] in ("STANDBY", "ACTIVE")
    assert not any(reported[f] for f in ("FaultRxTimeout", "FaultCrc", "FaultCounter"))
    assert reported["FaultSinceLastStatus"] == 1
    healthy_until(200 * MS)
    after = status_at(200 * MS)
    assert after["EcuState"] in ("STANDBY", "ACTIVE") and after["FaultSinceLastStatus"] == 0
