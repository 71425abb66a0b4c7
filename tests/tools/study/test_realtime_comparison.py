"""The real-bus section's closing sentence per case compares the twin with the real stops that
reached 4 km/h only: a stop cut short has no stopping distance (its figure is where it was cut),
so it is counted, never in a median; with none complete, nothing is compared."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, cast

from tools.common.records import ABSENT
from tools.study import report_realtime

HEAD = SimpleNamespace(controller="fblpid", road="dry", tau_s=0.03, speed_kmh=80.0, real_car=ABSENT)


def _stop(distance_m: float, tv_per_s: float, stopped: bool) -> Any:
    """The fields of a stop's row that the sentence reads (real or simulated alike)."""
    torque = SimpleNamespace(tv_per_s=tv_per_s, reversals_per_s=tv_per_s / 100)
    inner = SimpleNamespace(
        stopping_distance_m=distance_m, chattering_steady=SimpleNamespace(torque=torque)
    )
    return SimpleNamespace(
        head=HEAD, stopped=stopped, metrics=SimpleNamespace(metrics=inner),
        plant_state_metrics=ABSENT,
    )  # fmt: skip


def test_a_stop_cut_short_is_counted_but_not_in_the_medians() -> None:
    # Two complete stops (30 and 32 m) and one cut at 5 m: with it, the median would be 30 m
    # and the TV 100; without, 31 m (+3.3 % on the twin's 30 m) and 300.
    sim = _stop(30.0, 300.0, True)
    real = [_stop(30.0, 200.0, True), _stop(32.0, 400.0, True), _stop(5.0, 100.0, False)]
    line = report_realtime.comparison(cast(Any, sim), cast(Any, real))
    assert line.startswith(
        "- FBLPID dry τ=0.03 s 80 km/h: 2 of 3 real stops reached 4 km/h; their median "
        "distance 31.00 m vs simulated 30.00 m (+3.3 %); steady torque TV (both from "
        "PLANT_STATE) median real 300 vs simulated 300 Nm/s, reversals 3 vs 3 /s."
    ), line


def test_no_complete_stop_compares_nothing() -> None:
    sim = _stop(30.0, 300.0, True)
    real = [_stop(5.0, 100.0, False), _stop(9.0, 100.0, False)]
    line = report_realtime.comparison(cast(Any, sim), cast(Any, real))
    assert line == (
        "- FBLPID dry τ=0.03 s 80 km/h: 0 of 2 real stops reached 4 km/h; no distance or "
        "chattering compared (none did)."
    )


def test_a_twin_that_did_not_stop_compares_nothing() -> None:
    sim = _stop(12.0, 300.0, False)
    line = report_realtime.comparison(cast(Any, sim), cast(Any, [_stop(30.0, 200.0, True)]))
    assert line.endswith("no distance or chattering compared (the simulated twin did not).")
