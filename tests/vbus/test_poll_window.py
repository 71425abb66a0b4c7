"""The expected-arrival poll window of WallRunner, on a fake clock and a scripted bus.

A node with ``expected_frame_ns()`` makes the runner block until ``expected - window``, poll
with ``recv(0)`` until a frame arrives or ``expected + window`` passes, then block again.
"""

from __future__ import annotations

import can
import pytest

from dbc.frame import Frame
from tests.vbus.test_runner_fake_clock import ScriptedBus
from tests.vbus.wall_dummy_node import PingNode
from vbus import wall
from vbus.clock import FakeClock
from vbus.wall import POLL_WINDOW_NS, SPIN_NS, WallRunner

MS = 1_000_000
US = 1_000
POLL_COST_NS = 5 * US  # how long one recv(0) takes on the fake clock
WINDOW_NS = 300 * US


class PollBus(ScriptedBus):
    """ScriptedBus that logs every ``recv`` (clock time, timeout) and makes a poll cost time."""

    def __init__(self, clock: FakeClock, **kwargs: object) -> None:
        super().__init__(clock, **kwargs)  # type: ignore[arg-type]
        self.calls: list[tuple[int, float]] = []

    def recv(self, timeout: float | None = None) -> can.Message | None:
        assert timeout is not None
        self.calls.append((self._clock.now_ns(), timeout))
        if timeout == 0.0:
            self._clock.advance(POLL_COST_NS)
        return super().recv(timeout)

    def polls(self) -> list[int]:
        return [t for t, timeout in self.calls if timeout == 0.0]


class ExpectingNode(PingNode):
    """A PingNode that expects a frame ``rx_period_ns`` after the last one it received."""

    def __init__(self, rx_period_ns: int, first_expected_ns: int | None, **kwargs: object):
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.rx_period_ns = rx_period_ns
        self.first_expected_ns = first_expected_ns

    def expected_frame_ns(self) -> int | None:
        if not self.received:
            return self.first_expected_ns
        return self.received[-1][1] + self.rx_period_ns


def _msg(stamp_ns: int) -> can.Message:
    """A frame stamped (bus time) at node time ``stamp_ns`` (clock at 0, realtime offset 0)."""
    return can.Message(
        arbitration_id=0x321, data=b"\x01", is_extended_id=False, timestamp=stamp_ns / 1e9
    )


def _final_approach(t: int, limits: list[int]) -> bool:
    """``t`` lies in the final approach to one of ``limits`` (deadlines, the end)."""
    return any(limit - SPIN_NS <= t <= limit for limit in limits)


def _run(
    node: PingNode, arrivals: list[int], end_ns: int, **kwargs: object
) -> tuple[WallRunner, PollBus]:
    clock = FakeClock(start_ns=0, realtime_offset_ns=0)
    bus = PollBus(clock, arrivals=[(t, _msg(t)) for t in arrivals])
    runner = WallRunner(node, bus, clock, max_duration_ns=end_ns, **kwargs)  # type: ignore[arg-type]
    try:
        runner.run()
    finally:
        bus.shutdown()
    return runner, bus


def test_polls_only_inside_the_window_and_blocks_outside() -> None:
    # Frames every 5 ms, 40 us after the expected instant; ticks every 100 ms (none in a window).
    arrivals = [k * 5 * MS + 40 * US for k in range(1, 8)]
    node = ExpectingNode(5 * MS, 5 * MS, period_ns=100 * MS)
    runner, bus = _run(node, arrivals, 38 * MS, poll_window_ns=WINDOW_NS)
    assert [t for _, t in node.received] == arrivals
    polls = [t for t in bus.polls() if not _final_approach(t, [38 * MS])]
    assert polls
    expectations = [5 * MS] + [t + 5 * MS for t in arrivals]
    for t in polls:
        assert any(e - WINDOW_NS <= t <= e + WINDOW_NS for e in expectations), t
    # Every wait outside a window is a blocking one that ends where the window opens (or at
    # the next deadline/end): never a poll.
    blocking = [(t, timeout) for t, timeout in bus.calls if timeout > 0.0]
    for e in expectations[:-1]:
        assert any(round(t + timeout * 1e9) == e - WINDOW_NS for t, timeout in blocking), e
    assert runner.stats.poll_windows == len(arrivals)
    assert runner.stats.window_frames == len(arrivals)
    assert runner.stats.poll_window_ns == WINDOW_NS


def test_a_frame_inside_the_window_is_delivered_at_its_stamp() -> None:
    node = ExpectingNode(5 * MS, 5 * MS, period_ns=100 * MS)
    arrival = 5 * MS - 120 * US  # early, but inside the window
    runner, bus = _run(node, [arrival], 6 * MS, poll_window_ns=WINDOW_NS)
    assert [t for _, t in node.received] == [arrival]
    assert runner.stats.window_frames == 1
    # Picked up by the first poll after it arrived.
    assert any(t <= arrival <= t + POLL_COST_NS for t in bus.polls())


def test_no_frame_the_window_closes_and_the_runner_blocks_again() -> None:
    node = ExpectingNode(5 * MS, 5 * MS, period_ns=100 * MS)
    runner, bus = _run(node, [], 30 * MS, poll_window_ns=WINDOW_NS)
    polls = [t for t in bus.polls() if not _final_approach(t, [30 * MS])]
    assert polls
    assert min(polls) >= 5 * MS - WINDOW_NS
    assert max(polls) <= 5 * MS + WINDOW_NS
    assert runner.stats.poll_windows == 1  # the same expectation is not polled for twice
    after = [
        timeout
        for t, timeout in bus.calls
        if t >= 5 * MS + WINDOW_NS and not _final_approach(t, [30 * MS])
    ]
    assert after and all(timeout > 0.0 for timeout in after)


@pytest.mark.parametrize("offset_ns", [-250 * US, -3 * US, 0, 120 * US, 299 * US])
def test_ticks_inside_the_window_are_on_time(offset_ns: int) -> None:
    # A tick every 10 ms; the frame is expected near each tick and comes late (outside).
    node = ExpectingNode(10 * MS, 10 * MS + offset_ns, period_ns=10 * MS)
    arrivals = [k * 10 * MS + offset_ns + 2 * MS for k in range(1, 5)]
    runner, bus = _run(node, arrivals, 50 * MS, poll_window_ns=WINDOW_NS)
    assert bus.polls()
    assert node.tick_times[1:] == pytest.approx(
        [k * 10 * MS for k in range(1, 5)], abs=POLL_COST_NS
    )
    assert runner.stats.late_ticks == 0
    assert all(t >= k * 10 * MS for k, t in enumerate(node.tick_times))


def test_window_zero_is_the_old_behaviour() -> None:
    arrivals = [k * 5 * MS + 40 * US for k in range(1, 8)]

    def run(node: PingNode, **kwargs: object) -> tuple[list[tuple[int, float]], PingNode]:
        _, bus = _run(node, arrivals, 38 * MS, **kwargs)
        return bus.calls, node

    plain_calls, plain = run(PingNode(period_ns=10 * MS))
    off_calls, off = run(ExpectingNode(5 * MS, 5 * MS, period_ns=10 * MS), poll_window_ns=0)
    assert off_calls == plain_calls
    assert off.received == plain.received and off.tick_times == plain.tick_times
    on_calls, _ = run(ExpectingNode(5 * MS, 5 * MS, period_ns=10 * MS))
    assert on_calls != plain_calls  # the default window is on


def test_default_window_and_a_negative_one_is_refused() -> None:
    assert 200 * US <= POLL_WINDOW_NS <= 500 * US
    clock = FakeClock()
    bus = PollBus(clock)
    try:
        with pytest.raises(ValueError, match="poll_window_ns"):
            WallRunner(PingNode(), bus, clock, poll_window_ns=-1)
    finally:
        bus.shutdown()


def test_a_node_without_the_method_never_polls_between_deadlines() -> None:
    arrivals = [k * 5 * MS + 40 * US for k in range(1, 8)]
    node = PingNode(period_ns=10 * MS)
    _, bus = _run(node, arrivals, 38 * MS, poll_window_ns=WINDOW_NS)
    # Polls only in the final approach to a deadline (vbus.wall.SPIN_NS), as before.
    polls = bus.polls()
    assert polls  # the final approaches
    limits = [k * 10 * MS for k in range(4)] + [38 * MS]
    assert all(_final_approach(t, limits) for t in polls)


def test_frames_unchanged_by_the_window() -> None:
    arrivals = [k * 5 * MS + 40 * US for k in range(1, 8)]
    on = ExpectingNode(5 * MS, 5 * MS, period_ns=10 * MS)
    off = ExpectingNode(5 * MS, 5 * MS, period_ns=10 * MS)
    _run(on, arrivals, 38 * MS, poll_window_ns=WINDOW_NS)
    _run(off, arrivals, 38 * MS, poll_window_ns=0)
    assert on.received == off.received
    assert on.tick_times == off.tick_times
    assert isinstance(on.received[0][0], Frame)


@pytest.mark.parametrize(
    ("real_time", "given", "expected_window_ns"),
    [
        (False, None, POLL_WINDOW_NS),  # the default
        (True, None, 0),  # real-time policy: no default window
        (True, WINDOW_NS, WINDOW_NS),  # an explicit window is used as given
        (False, 0, 0),
    ],
)
def test_the_default_window_is_off_under_a_real_time_policy(
    monkeypatch: pytest.MonkeyPatch, real_time: bool, given: int | None, expected_window_ns: int
) -> None:
    # Under SCHED_FIFO sched_yield only yields to equal real-time priorities: polling would
    # hold a normal-priority sender off the CPU for the whole window.
    monkeypatch.setattr(wall, "runs_real_time", lambda: real_time)
    node = ExpectingNode(5 * MS, 5 * MS, period_ns=100 * MS)
    arrival = 5 * MS + 40 * US
    kwargs = {} if given is None else {"poll_window_ns": given}
    runner, bus = _run(node, [arrival], 6 * MS, **kwargs)
    assert [t for _, t in node.received] == [arrival]
    assert runner.stats.poll_window_ns == expected_window_ns
    assert (runner.stats.window_frames == 1) == (expected_window_ns > 0)
    if expected_window_ns == 0:
        # No poll before the final approach to the end: the frame woke a blocking recv.
        assert not [t for t in bus.polls() if not _final_approach(t, [6 * MS])]
