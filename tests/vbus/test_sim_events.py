"""SimResult.events: vbus.sim counts it from what the run left, not one event at a time.

The hand-counted cases cover every way a run ends and every kind of event (tick, superseded
tick, delayed frame ready, arbitration, transmission end); the instrumented one counts each
arbitration (a frame-duration call) and each heap event as the loop does them.
"""

import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest

import vbus.event_loop
import vbus.sim
from dbc import Frame
from tests.vbus.simnodes import Burst, Echo, Periodic, Sink
from vbus.result import SimResult
from vbus.sim import Simulation
from vbus.timing import Burst as LossBurst
from vbus.timing import BusProfile, Jitter, MessageProfile, TimingProfile

MS = 1_000_000
US = 1_000


class _Snooze:
    """Wants a tick at 1 ms, and on its first frame moves it to 2 ms: the 1 ms tick goes stale."""

    def __init__(self) -> None:
        self.due: int | None = 1 * MS
        self.ticks: list[int] = []

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        if self.due == 1 * MS:
            self.due = 2 * MS
        return []

    def on_tick(self, now_ns: int) -> list[Frame]:
        self.ticks.append(now_ns)
        self.due = None
        return []

    def next_deadline_ns(self) -> int | None:
        return self.due


def _periodic(until_ns: int, profile: TimingProfile | None = None, **run: Any) -> SimResult:
    sim = Simulation(profile)
    sim.add_node("tx", Periodic(0x100, 10 * MS))
    sim.add_node("rx", Sink())
    return sim.run(until_ns=until_ns, **run)


def test_until_at_a_heap_event() -> None:
    # Ticks at 0, 10, 20 ms, each an arbitration and a transmission end; the 30 ms tick is past.
    result = _periodic(25 * MS)
    assert result.stopped == "until" and len(result.log) == 3
    assert result.events == 3 + 3 + 3


def test_until_during_a_transmission() -> None:
    # The tick at 0 and its arbitration; the transmission would end after until_ns.
    result = _periodic(100 * US)
    assert result.stopped == "until" and result.log == []
    assert result.events == 2


def test_delayed_frames_ready_events() -> None:
    profile = TimingProfile(messages={"0x100": MessageProfile(latency_ns=5 * US)})
    result = _periodic(25 * MS, profile)
    assert len(result.log) == 3
    assert result.events == 3 * 4  # tick, ready, arbitration, transmission end


def test_stop_predicate_events() -> None:
    sim = Simulation()
    sim.add_node("tx", Periodic(0x100, MS))
    sim.add_node("rx", sink := Sink())
    result = sim.run(until_ns=10**12, stop=lambda: len(sink.received) >= 3)
    assert result.stopped == "stop"
    assert result.events == 3 + 3 + 3


def test_superseded_tick_is_an_event() -> None:
    sim = Simulation()
    sim.add_node("burst", Burst([Frame(0x100, bytes(8))]))
    sim.add_node("snooze", snooze := _Snooze())
    result = sim.run(until_ns=10 * MS)
    assert result.stopped == "idle" and snooze.ticks == [2 * MS]
    # burst tick, arbitration, transmission end, the stale 1 ms tick, the 2 ms tick
    assert result.events == 5


@pytest.mark.parametrize(("drop", "duplicate", "sent"), [(0.0, 1.0, 2), (1.0, 0.0, 0)])
def test_duplicated_and_lost_frames(drop: float, duplicate: float, sent: int) -> None:
    profile = TimingProfile(messages={"0x100": MessageProfile(drop=drop, duplicate=duplicate)})
    sim = Simulation(profile)
    sim.add_node("burst", Burst([Frame(0x100, bytes(8))]))
    sim.add_node("rx", Sink())
    result = sim.run(until_ns=10 * MS)
    assert len(result.log) == sent
    assert result.events == 1 + 2 * sent


@contextmanager
def _counting() -> Iterator[dict[str, int]]:
    """Count the event loop's arbitrations (frame-duration calls), heap pops and the last pop."""
    seen = {"arbitrations": 0, "pops": 0, "last_pop_ns": -1}
    # The frame-bit counter is the one Simulation hands the loop; heappop the loop's own.
    sim, loop = vbus.sim, vbus.event_loop
    count_frame_bits, heappop = sim.count_frame_bits, loop.heappop

    def counted_bits(frame: Frame) -> int:
        seen["arbitrations"] += 1
        return count_frame_bits(frame)

    def counted_pop(heap: list[Any]) -> Any:
        entry = heappop(heap)
        seen["pops"] += 1
        seen["last_pop_ns"] = entry.at_ns
        return entry

    sim.count_frame_bits, loop.heappop = counted_bits, counted_pop  # type: ignore[assignment]
    try:
        yield seen
    finally:
        sim.count_frame_bits, loop.heappop = count_frame_bits, heappop


_LOOP_COMPILED = vbus.event_loop.__file__ is None or not vbus.event_loop.__file__.endswith(".py")


# Counted by replacing the loop module's heappop: a compiled loop calls its own (tools/native),
# so with the build on the count runs in an interpreted child (below); tests/tools/native
# compares the compiled loop's event counts with the interpreted one's.
@pytest.mark.skipif(_LOOP_COMPILED, reason="vbus.event_loop is compiled: counted in a child")
@pytest.mark.parametrize("until_ns", [200 * MS, 200 * MS + 150 * US, 200 * MS + 370 * US])
def test_events_equal_a_count_of_each_event(until_ns: int) -> None:
    # Delays, jitter, loss, bursts, duplicates and background load, ending anywhere.
    jitter = Jitter("normal", 500 * US, 100 * US)
    msg = MessageProfile(
        latency_ns=50 * US, jitter=jitter, drop=0.02, duplicate=0.05, burst=LossBurst(0.01, 0.3)
    )
    profile = TimingProfile(default=msg, bus=BusProfile(background_load=0.4), seed=3)
    sim = Simulation(profile)
    sim.add_node("tx", Periodic(0x100, MS))
    sim.add_node("echo", Echo(0x100, 0x200), processing_ns=100 * US)
    with _counting() as seen:
        result = sim.run(until_ns=until_ns)
    overdue = 1 if seen["last_pop_ns"] > until_ns else 0  # popped, found past, not processed
    assert result.stopped == "until"
    assert sum(c.duplicated for c in result.counters.values()) > 0
    assert result.events == seen["arbitrations"] + len(result.log) + seen["pops"] - overdue


@pytest.mark.skipif(not _LOOP_COMPILED, reason="vbus.event_loop is interpreted: counted above")
def test_events_are_counted_interpreted_when_the_build_is_on() -> None:
    env = dict(os.environ, BRAKE_INTERPRETED="1")
    test = f"{__file__}::test_events_equal_a_count_of_each_event"
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", test],
        cwd=Path(__file__).resolve().parents[2], env=env, capture_output=True, text=True,
        check=False, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0 and "3 passed" in done.stdout, done.stdout[-3000:]
