"""The baselines' calibration table: table2 is the class defaults, entries apply by name."""

from __future__ import annotations

import dataclasses
import math

import pytest

from ecu.control import make_controller
from ecu.control.calibration import CALIBRATED, CALIBRATIONS, calibrated_options
from ecu.control.factory import CONTROLLERS
from ecu.errors import ParameterError
from tools.study import calibrate


@pytest.mark.parametrize("controller", CALIBRATED)
def test_table2_is_the_class_defaults(controller: str) -> None:
    # No calibration and "table2" build the same controller: the study's rows do not move.
    defaults = {f.name: f.default for f in dataclasses.fields(CONTROLLERS[controller])}
    for name, value in CALIBRATIONS["table2"][controller].items():
        assert defaults[name] == value
    assert make_controller(controller, calibration="table2") == make_controller(controller)


def test_every_entry_builds_and_options_override() -> None:
    for name, entry in CALIBRATIONS.items():
        for controller, values in entry.items():
            built = make_controller(controller, calibration=name)
            for key, value in values.items():
                assert getattr(built, key) == value
    pi = make_controller("pi", calibration="fast", ti_s=0.7)
    assert pi.ti_s == 0.7  # type: ignore[attr-defined]


def test_the_rule_models_the_brake_it_is_calibrated_for() -> None:
    # The valves' equivalent τ is their 10-90 % build time over ln 9 (first-order lag).
    from plant.valves import build_and_dump_rates_bar_s

    build, dump = build_and_dump_rates_bar_s()
    rise_s = 0.8 * 120.0 / build
    assert CALIBRATIONS["valves"]["rule"]["dump_rate_bar_s"] == pytest.approx(dump, rel=1e-3)
    from ecu.control.calibration import VALVES_BUILD_TAU_S

    assert pytest.approx(rise_s / math.log(9.0), rel=0.01) == VALVES_BUILD_TAU_S


@pytest.mark.parametrize(
    ("controller", "calibration"), [("fbl", "fast"), ("fblpid", "table2"), ("pi", "wet")]
)
def test_bad_calibrations_raise(controller: str, calibration: str) -> None:
    with pytest.raises(ParameterError):
        make_controller(controller, calibration=calibration)
    with pytest.raises(ParameterError):
        calibrated_options(controller, calibration, {})


def test_the_search_grid_contains_table2_and_the_stored_entry() -> None:
    # The procedure can only improve on reusing table2 by its criterion, and what is stored
    # is one of its points.
    for actuator in calibrate.ACTUATOR_TAU_S:
        for controller in CALIBRATED:
            points = [dict(p) for p in calibrate.grid_points(controller, actuator)]
            stored = dict(CALIBRATIONS[actuator][controller])
            assert stored in points
            table2 = dict(CALIBRATIONS["table2"][controller])
            fixed = set(stored) - set(calibrate.GRIDS[controller])
            fixed.discard("pressure_model_time_constant_s")
            assert {**table2, **{k: stored[k] for k in fixed}} in points


def test_criterion_closed_form() -> None:
    rows = [{"stopped": True, "limit_ratio": 1.1, "lock_fraction": 0.01},
            {"stopped": True, "limit_ratio": 1.02, "lock_fraction": 0.0}]  # fmt: skip
    assert calibrate.criterion(rows) == pytest.approx((1.1 + 0.1 + 1.02) / 2)
    assert calibrate.criterion([{**rows[0], "stopped": False}, rows[1]]) == math.inf
