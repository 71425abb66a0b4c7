"""FblPidController.begin_step/end_step: the command first, the next state later, bit-identical.

Whatever the configuration, begin_step + end_step must give exactly what step gives:
the ECU's commands, and so every simulated result, must not depend on which call ran.
"""

from __future__ import annotations

import math
import random

import pytest

from ecu.control import FblPidController, Measurement, make_controller
from ecu.control.fbl import FblState
from ecu.control.pid import PidState
from ecu.estimation import EstimatorState
from ecu.model import NominalModel
from ecu.reference import ReferenceModel

_ODD = (math.nan, math.inf, -math.inf, -1.0, 0.0, 1e7)


def _cases(seed: int, n: int) -> list[tuple[FblState, Measurement, float]]:
    rnd = random.Random(seed)
    cases = []
    for _ in range(n):
        state = FblState(
            rnd.choice([0.0, rnd.random() * 0.2]),
            rnd.random() < 0.2,
            EstimatorState(rnd.choice([None, rnd.uniform(0.0, 40.0)]), rnd.uniform(0.0, 4e3)),
            PidState(rnd.gauss(0.0, 0.1), rnd.gauss(0.0, 0.1), rnd.gauss(0.0, 1.0)),
        )
        v = rnd.choice([rnd.uniform(0.0, 40.0), rnd.uniform(0.0, 3.0), *_ODD])
        w = rnd.choice([v / 0.3 * rnd.uniform(0.0, 1.1) if math.isfinite(v) else 1.0, *_ODD])
        p = rnd.choice([150.0, rnd.uniform(0.0, 200.0), 0.05, *_ODD])
        dt = rnd.choice([0.005, 0.001, 0.02, rnd.uniform(0.001, 0.02)])
        cases.append((state, Measurement(w, v, p), dt))
    return cases


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"cap_to_driver": False},
        {"structure": "virtual"},
        {"anti_windup": "clamping"},
        {"friction": "estimated"},
    ],
)
def test_split_step_is_bit_identical_to_step(options: dict[str, object]) -> None:
    ctl = make_controller("fblpid", **options)
    assert isinstance(ctl, FblPidController)
    active = 0
    for state, measurement, dt in _cases(7, 4000):
        general = ctl.step(state, measurement, dt)
        command, pending = ctl.begin_step(state, measurement, dt)
        active += command.abs_active
        # repr() compares floats bit for bit (and NaN with NaN).
        assert repr((ctl.end_step(pending), command)) == repr(general)
    assert active > 300  # the cases reach the slip controller, not only the gate's hand-backs


def test_bad_dt_is_refused_by_begin_step() -> None:
    ctl = make_controller("fblpid")
    assert isinstance(ctl, FblPidController)
    with pytest.raises(ValueError):
        ctl.begin_step(ctl.initial_state(), Measurement(70.0, 22.0, 150.0), 0.0)


class _Model(NominalModel):
    """A model subclass (the controller calls its methods)."""


class _Reference(ReferenceModel):
    """A reference subclass (end_step's λd update)."""


@pytest.mark.parametrize("part", [{"model": _Model()}, {"reference": _Reference()}])
def test_a_subclassed_part_splits_alike(part: dict[str, object]) -> None:
    ctl = make_controller("fblpid", **part)
    assert isinstance(ctl, FblPidController)
    for state, measurement, dt in _cases(8, 500):
        general = ctl.step(state, measurement, dt)
        command, pending = ctl.begin_step(state, measurement, dt)
        assert repr((ctl.end_step(pending), command)) == repr(general)
