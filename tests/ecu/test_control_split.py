"""FblPidController.begin_step/end_step: the command first, the next state later, bit-identical.

The flattened default path (``_begin_default``) must give exactly what the general path gives:
the ECU's commands, and so every simulated result, must not depend on which path ran.
"""

from __future__ import annotations

import math
import random

import pytest

from ecu.control import FblPidController, Measurement, make_controller
from ecu.control.fbl import FblState
from ecu.control.pid import PidState
from ecu.errors import ParameterError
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


# Configurations the flattened path covers (the default, and either torque limit of the gate).
_FLATTENED: list[dict[str, object]] = [{}, {"cap_to_driver": False}]


@pytest.mark.parametrize(
    "options",
    [
        *_FLATTENED,
        {"structure": "virtual"},
        {"anti_windup": "clamping"},
        {"friction": "estimated"},
    ],
)
def test_split_step_is_bit_identical_to_the_general_path(options: dict[str, object]) -> None:
    ctl = make_controller("fblpid", **options)
    assert isinstance(ctl, FblPidController)
    flattened = 0
    for state, measurement, dt in _cases(7, 4000):
        general = ctl._step_general(state, measurement, dt)
        command, pending = ctl.begin_step(state, measurement, dt)
        flattened += isinstance(pending, tuple)
        # repr() compares floats bit for bit (and NaN with NaN).
        assert repr((ctl.end_step(pending), command)) == repr(general)
        assert repr(ctl.step(state, measurement, dt)) == repr(general)
    # The default configuration takes the flattened path whenever ABS acts; the others never.
    assert (flattened > 300) if options in _FLATTENED else (flattened == 0)


def test_a_closed_loop_run_is_identical_on_both_paths() -> None:
    ctl = make_controller("fblpid")
    assert isinstance(ctl, FblPidController)
    fast, slow = ctl.initial_state(), ctl.initial_state()
    v, w = 25.0, 25.0 / 0.3
    active = 0
    for k in range(2000):
        measurement = Measurement(w, v, 150.0)
        fast, cmd_fast = ctl.step(fast, measurement, 0.005)
        slow, cmd_slow = ctl._step_general(slow, measurement, 0.005)
        assert repr((fast, cmd_fast)) == repr((slow, cmd_slow)), k
        active += cmd_fast.abs_active
        v = max(v - 0.04, 0.5)
        w = max(v / 0.3 * (1.0 - min(cmd_fast.torque_nm / 6000.0, 0.9)), 0.0)
    assert active > 500  # ABS acted (until the hand-back at low speed): the flattened path ran


def test_bad_dt_is_refused_on_the_flattened_path() -> None:
    ctl = make_controller("fblpid")
    assert isinstance(ctl, FblPidController)
    with pytest.raises(ValueError):
        ctl.begin_step(ctl.initial_state(), Measurement(70.0, 22.0, 150.0), 0.0)


class _Model(NominalModel):
    """A model subclass: its methods may differ from those the flattened path inlines."""


class _Reference(ReferenceModel):
    """A reference subclass (end_step's λd update)."""


@pytest.mark.parametrize("part", [{"model": _Model()}, {"reference": _Reference()}])
def test_a_subclassed_part_takes_the_general_path(part: dict[str, object]) -> None:
    ctl = make_controller("fblpid", **part)
    assert isinstance(ctl, FblPidController)
    for state, measurement, dt in _cases(8, 500):
        general = ctl._step_general(state, measurement, dt)
        command, pending = ctl.begin_step(state, measurement, dt)
        assert not isinstance(pending, tuple)
        assert repr((ctl.end_step(pending), command)) == repr(general)


def test_the_derived_flag_is_no_option() -> None:
    with pytest.raises(ParameterError):
        make_controller("fblpid", _flattened=False)
