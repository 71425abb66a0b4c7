"""The real-bus section's comparison: medians over the real stops that reached 4 km/h only.

A stop that the run's limit ends first has come only part of the way, so its distance is a
lower bound of the stop's; in the median it made the real car look shorter-stopping than it
was.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, cast

import pytest

from tools.common.records import ABSENT
from tools.study import report_realtime
from tools.study.records import RealtimeRun, RealtimeSimRun


def _stop(distance_m: float, tv_per_s: float, stopped: bool) -> Any:
    """What :func:`report_realtime.comparison` reads of a stop (its distance, its steady
    torque's total variation and reversals, whether it reached 4 km/h)."""
    torque = SimpleNamespace(tv_per_s=tv_per_s, reversals_per_s=tv_per_s / 100)
    metrics = SimpleNamespace(
        stopping_distance_m=distance_m, chattering_steady=SimpleNamespace(torque=torque)
    )
    return SimpleNamespace(metrics=SimpleNamespace(metrics=metrics), stopped=stopped)


@pytest.fixture
def twin(monkeypatch: pytest.MonkeyPatch) -> RealtimeSimRun:
    monkeypatch.setattr(report_realtime, "_case", lambda row: "case")
    sim = _stop(30.0, 500.0, True)
    sim.plant_state_metrics = ABSENT
    return cast(RealtimeSimRun, sim)


def test_an_unfinished_stop_is_not_in_the_medians(twin: RealtimeSimRun) -> None:
    real = [_stop(31.0, 600.0, True), _stop(12.0, 50.0, False), _stop(33.0, 800.0, True)]
    line = report_realtime.comparison(twin, cast(list[RealtimeRun], real))
    # The medians of 31 and 33 m, 600 and 800 Nm/s; with the unfinished stop they were the
    # middle values of three, 31 m and 600 Nm/s.
    assert (
        "2 of 3 real stops reached 4 km/h; their median distance 32.00 m vs simulated 30.00 m"
        in line
    )
    assert "(+6.7 %)" in line
    assert "median real 700 vs simulated 500 Nm/s, reversals 7 vs 5 /s" in line


def test_no_finished_stop_gives_no_median(twin: RealtimeSimRun) -> None:
    real = [_stop(12.0, 50.0, False), _stop(14.0, 60.0, False)]
    line = report_realtime.comparison(twin, cast(list[RealtimeRun], real))
    assert line == (
        "- case: none of the 2 real stops reached 4 km/h: no distance or torque to compare "
        "with the simulated twin."
    )
