"""A simulated run keeps the heap alive before it out of the cyclic collector, and gives it back.

The contract of ``Simulation.run`` (vbus/sim.py): during the run everything that existed before
it is in the collector's permanent generation (a full collection then traverses only what the
run made); after the run, returned or raised, the collector is as the caller left it. A caller
that froze the heap itself keeps its frozen set, untouched.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator

import pytest

from dbc import Frame
from tests.vbus.simnodes import Periodic, Sink
from vbus.sim import Simulation

MS = 1_000_000


class _Watcher:
    """Records, at each tick, whether an object made before the run is frozen, and whether a
    cycle the run itself made is collected; optionally raises at its tick of ``fail_at_ns``."""

    def __init__(self, before: object, fail_at_ns: int | None = None) -> None:
        self.before = before
        self.fail_at_ns = fail_at_ns
        self.due: int | None = 1 * MS
        self.before_frozen: list[bool] = []
        self.cycle_collected: list[bool] = []

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        return []

    def on_tick(self, now_ns: int) -> list[Frame]:
        if now_ns == self.fail_at_ns:
            raise RuntimeError("node failure")
        self.before_frozen.append(not any(o is self.before for o in gc.get_objects()))
        cycle: list[object] = []
        cycle.append(cycle)
        ident = id(cycle)
        del cycle
        gc.collect()
        self.cycle_collected.append(not any(id(o) == ident for o in gc.get_objects()))
        self.due = now_ns + MS if now_ns < 3 * MS else None
        return []

    def next_deadline_ns(self) -> int | None:
        return self.due


@pytest.fixture
def collector_unfrozen() -> Iterator[None]:
    """Each test starts and ends with nothing frozen (a test that fails must not leak it)."""
    gc.unfreeze()
    yield
    gc.unfreeze()


def _run(watcher: _Watcher) -> None:
    sim = Simulation()
    sim.add_node("tx", Periodic(0x100, MS))
    sim.add_node("rx", Sink())
    sim.add_node("watch", watcher)
    sim.run(until_ns=5 * MS)


@pytest.mark.usefixtures("collector_unfrozen")
def test_the_heap_before_a_run_is_frozen_during_it_and_given_back() -> None:
    before: list[object] = [object()]  # a container: tracked by the collector
    assert gc.is_tracked(before)
    watcher = _Watcher(before)
    _run(watcher)
    assert watcher.before_frozen == [True, True, True]
    assert watcher.cycle_collected == [True, True, True]  # the run's own garbage still goes
    assert gc.get_freeze_count() == 0
    assert any(o is before for o in gc.get_objects())


@pytest.mark.usefixtures("collector_unfrozen")
def test_a_run_that_raises_gives_the_heap_back() -> None:
    watcher = _Watcher([object()], fail_at_ns=2 * MS)
    with pytest.raises(RuntimeError, match="node failure"):
        _run(watcher)
    assert watcher.before_frozen == [True]
    assert gc.get_freeze_count() == 0


@pytest.mark.usefixtures("collector_unfrozen")
def test_a_heap_the_caller_froze_stays_as_the_caller_left_it() -> None:
    frozen_by_caller: list[object] = [object()]
    gc.freeze()
    count = gc.get_freeze_count()
    made_after: list[object] = [object()]  # not frozen by the caller, and not by the run
    watcher = _Watcher(made_after)
    _run(watcher)
    assert watcher.before_frozen == [False, False, False]
    assert gc.get_freeze_count() == count
    assert not any(o is frozen_by_caller for o in gc.get_objects())
