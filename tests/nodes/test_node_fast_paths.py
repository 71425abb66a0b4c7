"""The nodes' schedules, caches and counter checks give what their general computations give.

``EcuNode`` keeps ``next_deadline_ns`` until an input changes. ``PlantNode`` judges command
counters with ``counter_status``, encodes ``BRAKE_DEMAND`` from the pressure at each tick and
moves its schedules on with ``next_due_ns``. Each is checked here against the general
computation, over random event sequences with every kind of bad frame, timeouts, faults and
recoveries.
"""

from __future__ import annotations

import random

import pytest

from dbc.e2e import CounterStatus, counter_status
from dbc.frame import Frame
from dbc.schedule import next_due_ns
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import FAULT_BITS, EcuState, StatusEncoder
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.node import PlantNode
from plant.sensors import SensorEncoder
from tests.nodes.nodekit import CODEC, MS, Recorder, brake_demand, command, corrupt, wheel_speed


class _GeneralEcu(EcuNode):
    """The ECU with its deadline cache undone: recomputed on every call, and ``_refresh``
    run again after every frame (a no-op: on_frame has refreshed)."""

    def next_deadline_ns(self) -> int:
        self._deadline_ns = None
        return super().next_deadline_ns()

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        out = super().on_frame(frame, now_ns)
        self._refresh(now_ns)
        return out


def _snapshot(node: EcuNode) -> tuple[object, ...]:
    sups = tuple(
        (
            s.last_counter,
            s.last_valid_ns,
            s.good_streak,
            set(s.faults),
            dict(s.rejected),
            tuple(s.window),
            set(s.since_valid),
        )
        for s in node._rx.values()
    )
    return (
        node.state,
        node.last_command,
        node._ctrl_state,
        node._fault_cmd_due_ns,
        node._fault_since_ns,
        node.rejected_total,
        sups,
    )


def _events(seed: int, n: int) -> list[tuple[int, Frame | None]]:
    """WHEEL_SPEED every 10 ms, BRAKE_DEMAND every 20 ms, with losses, duplicates, bad CRCs,
    invalid bits, counter jumps, gaps long enough to time out; None: an external faults()."""
    rng = random.Random(seed)
    events: list[tuple[int, Frame | None]] = []
    ws = bd = 0
    ws_outage = bd_outage = 0  # frames of one message still to lose (the other goes on)
    t = 0
    for k in range(n):
        t += 10 * MS + rng.randrange(-2 * MS, 2 * MS)
        if rng.random() < 0.02:
            t += rng.choice((30, 40, 50, 120)) * MS  # a gap: a timeout, or nearly
        if rng.random() < 0.015:
            ws_outage = rng.randrange(3, 7)
        if rng.random() < 0.015:
            bd_outage = rng.randrange(3, 7)
        roll = rng.random()
        omega, v = 60.0 + 10 * rng.random(), 20.0 + rng.random()
        if ws_outage:
            ws_outage -= 1
            ws += 1
        elif roll < 0.04:
            ws += 1  # lost
        elif roll < 0.07:
            events.append((t, wheel_speed(ws - 1, omega, v)))  # a repeated counter
        elif roll < 0.10:
            events.append((t, corrupt(wheel_speed(ws, omega, v))))
            ws += 1
        elif roll < 0.12:
            events.append((t, wheel_speed(ws, omega, v, wvalid=0)))
            ws += 1
        elif roll < 0.14:
            ws += rng.randrange(4, 9)  # a counter jump
            events.append((t, wheel_speed(ws, omega, v)))
            ws += 1
        else:
            events.append((t, wheel_speed(ws, omega, v)))
            ws += 1
        if k % 2 == 0:
            if bd_outage:
                bd_outage -= 1
            elif rng.random() < 0.05:
                events.append((t + 300_000, corrupt(brake_demand(bd))))
            elif rng.random() > 0.03:
                events.append((t + 300_000, brake_demand(bd, 150.0 * rng.random() + 1.0)))
            bd += 1
        if rng.random() < 0.05:
            events.append((t + rng.randrange(0, 5 * MS), None))
    return events


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("controller", ["recorder", "fblpid"])
def test_ecu_fast_paths_match_the_general_path(seed: int, controller: str) -> None:
    make = (
        (lambda cls: cls(EcuConfig(), codec=CODEC, controller=Recorder(active=True)))
        if controller == "recorder"
        else (lambda cls: cls(EcuConfig(), codec=CODEC))
    )
    fast: EcuNode = make(EcuNode)
    general: EcuNode = make(_GeneralEcu)
    rng = random.Random(seed)
    states = set()
    last = 0
    for now, frame in _events(seed, 600):
        deadline = fast.next_deadline_ns()
        assert general.next_deadline_ns() == deadline
        if last <= deadline <= now and rng.random() < 0.3:
            now = deadline  # a frame at the deadline: delivered before the tick there
        last = now
        roll = rng.random()
        # Ticked on time, late (once, at the frame), or not before this frame.
        while roll < 0.6 and fast.next_deadline_ns() < now:
            deadline = fast.next_deadline_ns()
            assert general.next_deadline_ns() == deadline
            assert fast.on_tick(deadline) == general.on_tick(deadline)
        if 0.6 <= roll < 0.8 and fast.next_deadline_ns() < now:
            assert fast.on_tick(now) == general.on_tick(now)
        if frame is None:
            assert fast.faults(now) == general.faults(now)  # changes a deadline's inputs
        else:
            assert fast.on_frame(frame, now) == general.on_frame(frame, now)
        fast.settle()
        general.settle()
        assert _snapshot(fast) == _snapshot(general)
        assert fast.next_deadline_ns() == general.next_deadline_ns()
        states.add(fast.state)
    assert states >= {EcuState.FAULT, EcuState.ACTIVE}  # the sequences reach both paths


def test_a_timeout_registered_by_faults_moves_the_deadline_on() -> None:
    fast = EcuNode(EcuConfig(), codec=CODEC, controller=Recorder())
    general = _GeneralEcu(EcuConfig(), codec=CODEC, controller=Recorder())
    for node in (fast, general):
        node.on_tick(0)  # ECU_STATUS, the next at 100 ms
        node.on_frame(brake_demand(0), 0)
        node.on_frame(wheel_speed(0), 1 * MS)
        node.on_frame(wheel_speed(1), 11 * MS)
    assert fast.next_deadline_ns() == general.next_deadline_ns() == 51 * MS  # WS timeout
    # Asked without a tick at the timeout (a late runner): the timeout is registered, and
    # the next deadline is the next one after it.
    assert fast.faults(60 * MS) == general.faults(60 * MS) == frozenset({"FaultRxTimeout"})
    assert fast.next_deadline_ns() == general.next_deadline_ns() == 80 * MS  # BD timeout


def test_status_encoder_takes_any_iterable_of_fault_bits_alike() -> None:
    sets = StatusEncoder(CODEC, "fblpid")
    lists = StatusEncoder(CODEC, "fblpid")
    for bits in ([], ["FaultCrc"], list(FAULT_BITS), ["FaultRange", "FaultRange"]):
        expected = lists.encode(EcuState.FAULT, iter(bits), 3, 0.2)
        assert sets.encode(EcuState.FAULT, frozenset(bits), 3, 0.2) == expected
        decoded = CODEC.decode(expected).signals
        assert {b for b in FAULT_BITS if decoded[b] == 1} == set(bits)


def test_rejected_total_is_the_sum_of_rejected() -> None:
    node = EcuNode(EcuConfig(), codec=CODEC, controller=Recorder())
    for now, frame in _events(3, 300):
        if frame is not None:
            node.on_frame(frame, now)
        assert node.rejected_total == sum(node.rejected.values())
    assert node.rejected_total > 0


def test_plant_command_counter_fast_path_matches_counter_status() -> None:
    rng = random.Random(11)
    node = PlantNode(PlantConfig(max_duration_ns=None))
    expected = dict.fromkeys(node.rejected, 0)
    accepted = 0
    last: int | None = None
    counter = 0
    previous = b""
    for k in range(400):
        counter = (counter + rng.choice((0, 1, 1, 1, 2, 3, 4, 7, 14))) % 15
        status = counter_status(last, counter, 15, node.config.max_delta_counter)
        last = counter
        frame = command(counter, 10.0 + k % 50)
        previous, data = frame.data, previous
        if status is CounterStatus.REPEATED:
            expected["repeated" if frame.data == data else "conflict"] += 1
        elif status is CounterStatus.WRONG_SEQUENCE:
            expected["counter"] += 1
        else:
            accepted += 1
        node.on_frame(frame, k * MS)
        assert node.rejected == expected and node.commands_accepted == accepted


@pytest.mark.parametrize("ramp_s", [0.0, 0.05])
def test_plant_brake_demand_signals_are_those_of_the_pressure_at_each_tick(ramp_s: float) -> None:
    driver = PanicStop(pressure_bar=120.0, ramp_s=ramp_s, start_s=0.03)
    node = PlantNode(PlantConfig(driver=driver))
    sensors = SensorEncoder(CODEC, node.car)
    sent = 0
    for k in range(30):
        for frame in node.on_tick(k * 10 * MS):
            if CODEC.message_name(frame.arbitration_id) == "BRAKE_DEMAND":
                signals = sensors.brake_demand(driver.pressure_at(node.state.t_s))
                assert frame == CODEC.encode("BRAKE_DEMAND", signals, sent)
                sent += 1
    assert sent == 15


def test_plant_schedules_after_late_ticks_are_next_due_ns() -> None:
    rng = random.Random(5)
    # No pedal: the car rolls on (a finished node has no deadline).
    node = PlantNode(PlantConfig(driver=PanicStop(pressure_bar=0.0), max_duration_ns=None))
    dues = list(node._due_at)
    periods = list(node._period_at)
    now = 0
    for _ in range(200):
        now = node.next_deadline_ns() + rng.choice((0, 0, 1, 3 * MS, 10 * MS, 25 * MS + 7))
        node.on_tick(now)
        dues = [next_due_ns(d, p, now) for d, p in zip(dues, periods, strict=True)]
        assert node._due_at == dues
