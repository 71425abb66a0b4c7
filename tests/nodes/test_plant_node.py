"""Plant node: schedules, command supervision and timeout, quantisation, finishing."""

from __future__ import annotations

from collections.abc import Callable

from dbc.frame import Frame
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.node import CONFLICT_HOLDOFF_PERIODS, SEQUENCE_ERRORS_MAX, PlantNode, TraceSample
from plant.vehicle import STOP_SPEED_M_S
from tests.nodes.nodekit import CODEC, MS, command, corrupt


def names(frames: list) -> list[str]:  # type: ignore[type-arg]
    return [CODEC.decode(f).name for f in frames]


def test_publishes_at_dbc_periods_in_id_order() -> None:
    node = PlantNode()
    assert node.next_deadline_ns() == 0
    assert names(node.on_tick(0)) == ["WHEEL_SPEED", "BRAKE_DEMAND", "PLANT_STATE"]
    assert node.next_deadline_ns() == 10 * MS
    assert names(node.on_tick(10 * MS)) == ["WHEEL_SPEED", "PLANT_STATE"]
    assert names(node.on_tick(20 * MS)) == ["WHEEL_SPEED", "BRAKE_DEMAND", "PLANT_STATE"]
    assert node.time_ns == 20 * MS and node.state.t_s == 0.02


def test_period_and_phase_override_and_late_tick() -> None:
    node = PlantNode(PlantConfig(wheel_speed_period_ns=MS, wheel_speed_phase_ns=300_000))
    node.on_tick(0)
    assert node.next_deadline_ns() == 300_000
    assert names(node.on_tick(5 * MS + 1)) == ["WHEEL_SPEED"]  # late: one frame
    assert node.next_deadline_ns() == 5 * MS + 300_000


def test_sensor_values_are_quantised_by_the_dbc_scaling() -> None:
    node = PlantNode()
    node.on_tick(0)
    (ws, *_) = node.on_tick(10 * MS)
    signals = CODEC.decode(ws).signals
    assert abs(signals["WheelSpeed"] - node.state.omega_rad_s) <= 0.005 + 1e-9
    assert abs(signals["VehicleSpeed"] - node.state.v_m_s) <= 0.005 + 1e-9
    assert signals["WheelSpeed"] == round(node.state.omega_rad_s / 0.01) * 0.01


def command_timeout_ns() -> int:
    """The default command timeout: the default factor x the nominal command period (DBC)."""
    period = CODEC.period_ns("BRAKE_PRESSURE_CMD")
    assert period is not None
    return PlantConfig().command_timeout_factor * period


def test_command_held_then_driver_fallback_exactly_at_the_timeout() -> None:
    trace: list[TraceSample] = []
    node = PlantNode(PlantConfig(driver=PanicStop(100.0, ramp_s=0.0)), trace=trace.append)
    assert node.applied_pressure_bar == 100.0  # no command yet: the driver's pressure
    node.on_frame(command(0, 50.0), 0)
    timeout = command_timeout_ns()
    assert node.command_timeout_ns == timeout
    assert node.next_deadline_ns() == 0
    node.on_tick(timeout - 1)
    assert node.applied_pressure_bar == 50.0
    node.on_tick(timeout)
    assert node.applied_pressure_bar == 100.0
    node.on_tick(timeout + 10 * MS)
    timeout_s = timeout / 1e9
    before = {s.applied_pressure_bar for s in trace if s.t_s <= timeout_s}
    after = {s.applied_pressure_bar for s in trace if s.t_s > timeout_s}
    assert before == {50.0} and after == {100.0}
    assert any(s.t_s == timeout_s for s in trace)  # the physics was cut at the threshold


def test_bad_crc_or_counter_command_updates_nothing() -> None:
    node = PlantNode()
    node.on_frame(command(3, 50.0), 0)
    node.on_frame(corrupt(command(4, 10.0)), MS)
    node.on_frame(command(3, 50.0), 2 * MS)  # repeated counter (a duplicate: the same bytes)
    node.on_frame(command(7, 10.0), 3 * MS)  # jump of 4
    assert node.commanded_pressure_bar == 50.0
    assert node.rejected == {
        "crc": 1,
        "length": 0,
        "range": 0,
        "repeated": 1,
        "conflict": 0,
        "counter": 1,
        "auth": 0,
        "resync": 0,
    }
    timeout = command_timeout_ns()
    node.on_tick(timeout - 1)
    assert node.command_active(timeout - 1)  # the timeout still runs from t = 0
    node.on_frame(command(8, 20.0), timeout + MS)
    assert node.commanded_pressure_bar == 20.0 and node.commands_accepted == 2


def test_finished_below_4_kmh_and_silent_after() -> None:
    node = PlantNode(PlantConfig(initial_speed_m_s=3.0, driver=PanicStop(150.0, ramp_s=0.0)))
    t = 0
    while not node.finished:
        node.on_tick(t)
        t += 10 * MS
    assert node.state.v_m_s == __import__("pytest").approx(STOP_SPEED_M_S, abs=1e-9)
    assert node.stop_time_s is not None and node.stop_time_s < t / 1e9
    assert node.on_tick(t) == [] and node.next_deadline_ns() is None


def test_run_time_limit_finishes() -> None:
    node = PlantNode(PlantConfig(max_duration_ns=25 * MS, driver=PanicStop(0.0)))
    node.on_tick(0)
    assert node.next_deadline_ns() == 10 * MS
    node.on_tick(30 * MS)
    assert node.finished and node.time_ns == 25 * MS


def test_frames_not_for_the_plant_are_ignored() -> None:
    node = PlantNode()
    ws = node.on_tick(0)[0]
    node.on_frame(ws, MS)
    assert node.commanded_pressure_bar is None and sum(node.rejected.values()) == 0


# ---------------------------------------------------------------- prepare(): the frames ahead
def _prepared_pair() -> tuple[PlantNode, PlantNode]:
    config = PlantConfig(wheel_speed_period_ns=10 * MS, max_step_s=1e-3)
    return PlantNode(config), PlantNode(config)


def _the_prepared_frames(node: PlantNode) -> list:  # type: ignore[type-arg]
    prepared = node._prepared
    assert prepared is not None and prepared[4] is not None
    return prepared[4][0]


def test_a_tick_at_the_prepared_deadline_returns_the_prepared_frames_bit_for_bit() -> None:
    """Counters, CRCs and schedules: prepare() makes the tick an unprepared node would."""
    plain, prepared = _prepared_pair()
    assert prepared.on_tick(0) == plain.on_tick(0)
    for k in range(1, 40):
        now = k * 10 * MS
        if k % 4:  # a command 3.7 ms into most periods, as the ECU's would arrive
            for node in (plain, prepared):
                assert node.on_frame(command(k % 15, 20.0 + k), now - 6_300_000) == []
        prepared.prepare(now)
        assert prepared.time_ns < now  # prepare left the node where it was
        made = _the_prepared_frames(prepared)
        frames = prepared.on_tick(now)
        assert frames is made  # nothing encoded at the deadline
        assert frames == plain.on_tick(now)
        assert prepared.state == plain.state and prepared.next_deadline_ns() == (
            plain.next_deadline_ns()
        )
    assert len({f.data for f in frames}) == len(frames)  # real frames, not all alike


def test_a_late_prepared_tick_sends_what_encoding_at_its_instant_would() -> None:
    """Late: the prepared frames (of the deadline) are not sent; the tick's instant is encoded.

    The reference is the same physics without the preparation: advanced to the deadline, it
    cuts the integration there as the preparation does (a frame the plant ignores cuts
    nothing, test_a_frame_of_another_id_changes_nothing).
    """
    reference, prepared = _prepared_pair()
    reference.on_tick(0)
    prepared.on_tick(0)
    differ = 0
    for k in range(1, 120):
        deadline = k * 10 * MS
        late = (1, 20_000, 60_000, 900_000, 4 * MS)[k % 5]
        if k % 3:
            for node in (reference, prepared):
                node.on_frame(command(k % 15, 10.0 + (k * 37) % 90), deadline - 7 * MS)
        prepared.prepare(deadline)
        made = _the_prepared_frames(prepared)
        reference._advance(deadline)  # the cut, without a tick's publishing
        frames = prepared.on_tick(deadline + late)
        assert frames == reference.on_tick(deadline + late)
        assert prepared.state == reference.state and prepared.time_ns == deadline + late
        assert frames is not made
        differ += frames != made
    assert differ  # the instant matters: some frames differ from the deadline's


def _changes_nothing(refused_with: Callable[[Frame], list[Frame]]) -> PlantNode:
    """Runs a plant that also gets ``refused_with(cmd)`` beside every command ``cmd``, at
    instants off every schedule (and one just before each prepared tick), against one that
    never gets them: both run bit for bit alike, integration and prepared tick included.
    Returns the plant that got them."""
    quiet, busy = _prepared_pair()
    assert busy.on_tick(0) == quiet.on_tick(0)
    for k in range(1, 100):
        deadline = k * 10 * MS
        cmd = command(k % 15, 10.0 + (k * 37) % 90)
        for node in (quiet, busy):
            node.on_frame(cmd, deadline - 7 * MS)
        refused = refused_with(cmd)
        for j, frame in enumerate(refused):
            assert busy.on_frame(frame, deadline - 6 * MS + j * 333_333) == []
        busy.prepare(deadline)
        assert busy.on_frame(refused[k % len(refused)], deadline - 1) == []
        made = _the_prepared_frames(busy)
        frames = busy.on_tick(deadline)
        assert frames is made  # the prepared tick survived them
        assert frames == quiet.on_tick(deadline)
        assert busy.state == quiet.state and busy.next_deadline_ns() == quiet.next_deadline_ns()
    assert quiet.commands_accepted == busy.commands_accepted == 99
    assert sum(quiet.rejected.values()) == 0
    return busy


def test_a_frame_of_another_id_changes_nothing() -> None:
    """Frames the plant does not consume (its own messages echoed, the ECU's status, unknown
    ids, an extended id equal to the command's): no other sender's traffic or timing moves
    the physics, and none of it is counted."""
    own = _prepared_pair()[0].on_tick(0)
    status = CODEC.encode(
        "ECU_STATUS",
        {"EcuState": "ACTIVE", "Controller": "FBLPID", "FaultRxTimeout": 0, "FaultCrc": 0}
        | {"FaultCounter": 0, "FaultRange": 0, "RejectedFrames": 0, "SlipEstimate": 0.1}
        | {"AuthFailures": 0, "FaultSinceLastStatus": 0},
        0,
    )
    cmd_id = CODEC.frame_id("BRAKE_PRESSURE_CMD")
    junk = [*own, status, Frame(0x7FF, bytes(8)), Frame(cmd_id, bytes(8), is_extended_id=True)]
    busy = _changes_nothing(lambda cmd: junk)
    assert sum(busy.rejected.values()) == 0


def test_a_frame_after_prepare_drops_the_prepared_frames() -> None:
    plain, prepared = _prepared_pair()
    for node in (plain, prepared):
        node.on_tick(0)
    prepared.prepare(10 * MS)
    made = _the_prepared_frames(prepared)
    for node in (plain, prepared):
        # Below the driver's ramp (6 bar at 4 ms): conventional hydraulics apply it.
        node.on_frame(command(0, 1.0), 4 * MS)
    frames = prepared.on_tick(10 * MS)
    assert frames == plain.on_tick(10 * MS)
    assert all(f is not m for f in frames for m in made)
    assert frames[0] != made[0]  # the command changed the physics: the frame differs
    assert prepared.on_tick(20 * MS) == plain.on_tick(20 * MS)  # counters went on alike


def test_a_command_at_the_nodes_own_instant_after_prepare_drops_it_too() -> None:
    """The frame moves no physics (it comes at the node's time) but changes the pressure."""
    plain, prepared = _prepared_pair()
    for node in (plain, prepared):
        node.on_tick(0)
    prepared.prepare(10 * MS)
    for node in (plain, prepared):
        node.on_frame(command(0, 80.0), 0)
    assert prepared.on_tick(10 * MS) == plain.on_tick(10 * MS)
    assert prepared.state == plain.state


def test_a_rejected_command_changes_nothing_but_the_rejection_counts() -> None:
    """Commands the plant refuses (a bad CRC, a short frame, the last command replayed: a
    repeated counter) move nothing either; only ``rejected`` counts them."""
    cmd_id = CODEC.frame_id("BRAKE_PRESSURE_CMD")
    busy = _changes_nothing(lambda cmd: [corrupt(cmd), Frame(cmd_id, cmd.data[:5]), cmd])
    assert busy.rejected["crc"] == busy.rejected["length"] == busy.rejected["repeated"] == 99 + 33


def test_a_repeated_counter_with_other_bytes_is_a_conflict_that_hands_the_brake_back() -> None:
    # Another sender's command on the ECU's next counter, then the ECU's own on it: the plant
    # cannot tell which is the ECU's, so neither controls; the next valid command does again.
    node = PlantNode(PlantConfig(driver=PanicStop(pressure_bar=100.0, ramp_s=0.0)))
    node.on_frame(command(3, 50.0), 0)
    assert node.ecu_controls(MS)
    node.on_frame(command(4, 0.0), 5 * MS)  # the spoofer's, ahead of the ECU
    node.on_frame(command(4, 40.0), 6 * MS)  # the ECU's own: the same counter, other bytes
    assert node.rejected["conflict"] == 1 and node.rejected["repeated"] == 0
    assert node.commanded_pressure_bar == 0.0  # (the first one taken)
    assert node.command_active(7 * MS) and not node.ecu_controls(7 * MS)
    node.on_tick(8 * MS)
    assert node.applied_pressure_bar == 100.0  # the driver's
    # For five command periods (10 ms) after the conflict, valid commands are taken without
    # controlling (a spoofer cannot win the brake back with its next frame); then one controls.
    for k in range(CONFLICT_HOLDOFF_PERIODS):
        node.on_frame(command(5 + k, 30.0), (10 + 10 * k) * MS)
        assert node.commanded_pressure_bar == 30.0 and not node.ecu_controls((11 + 10 * k) * MS)
    node.on_frame(command(10, 30.0), 60 * MS)
    assert node.ecu_controls(61 * MS)


def test_a_spoofer_following_each_command_with_the_next_counter_never_sets_the_brake() -> None:
    # The forge-after attack: after each ECU command, one of the spoofer's with the counter the
    # ECU uses next. Each ECU command then conflicts with the spoofer's on its counter, so no
    # command controls while the attack lasts (after the first spoofed one), and control comes
    # back only once the ECU's commands have gone unopposed for the recovery count.
    node = PlantNode(PlantConfig(driver=PanicStop(pressure_bar=100.0, ramp_s=0.0)))
    node.on_frame(command(0, 50.0), 0)
    controlled = []
    for k in range(1, 21):
        t = 10 * k * MS
        node.on_frame(command(k % 15, 0.0), t - 9 * MS)  # the spoofer's
        controlled.append(node.ecu_controls(t - 8 * MS))
        node.on_frame(command(k % 15, 50.0), t)  # the ECU's, on the same counter
        controlled.append(node.ecu_controls(t + MS))
    assert node.rejected["conflict"] == 20
    assert controlled[0] and not any(controlled[1:])  # the first spoofed one alone, 1 ms
    for k in range(21, 21 + CONFLICT_HOLDOFF_PERIODS + 1):
        node.on_frame(command(k % 15, 50.0), 10 * k * MS)
    assert node.ecu_controls((10 * k + 1) * MS)


def test_a_spoofer_stepping_the_counter_by_two_ahead_of_the_ecu_is_held_off() -> None:
    # After each ECU command on counter k the spoofer sends k + 2 (accepted: two lost); the
    # ECU's k + 1 is then a counter error, never a conflict. Three in the window hold the brake
    # off, and every later one renews it: the spoofer's 0 bar never sets the brake for long.
    node = PlantNode(PlantConfig(driver=PanicStop(pressure_bar=100.0, ramp_s=0.0)))
    counter = 0
    node.on_frame(command(counter, 50.0), 0)
    controlled = []
    for k in range(1, 41):
        t = 10 * k * MS
        node.on_frame(command((counter + 2) % 15, 0.0), t - 9 * MS)  # the spoofer's
        controlled.append(node.ecu_controls(t - 8 * MS))
        counter = (counter + 1) % 15
        node.on_frame(command(counter, 50.0), t)  # the ECU's: behind the spoofer's
    assert node.rejected["counter"] >= 38 and node.rejected["conflict"] == 0
    assert sum(controlled) <= SEQUENCE_ERRORS_MAX + 1  # the spoofed ones before the window tripped


def test_a_burst_of_valid_commands_does_not_end_a_hold_off() -> None:
    # After a conflict the spoofer sends five valid commands 10 us apart to use the hold-off
    # up: it is time, five command periods, so its sixth does not set the brake either.
    node = PlantNode(PlantConfig(driver=PanicStop(pressure_bar=100.0, ramp_s=0.0)))
    node.on_frame(command(3, 50.0), 0)
    node.on_frame(command(4, 0.0), 5 * MS)
    node.on_frame(command(4, 40.0), 6 * MS)  # a conflict: held off to 56 ms
    for k in range(6):
        node.on_frame(command(5 + k, 0.0), 6 * MS + (k + 1) * 10_000)
    assert not node.ecu_controls(7 * MS)
    node.on_frame(command(11, 30.0), 60 * MS)
    assert node.ecu_controls(61 * MS)
