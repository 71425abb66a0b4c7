"""The parameter classes whose checks are field ranges (:func:`plant.errors.range_checked`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import pytest

from plant.actuator import ActuatorParams
from plant.driver import PanicStop, PressHoldRelease
from plant.errors import ParameterError, range_checked
from plant.params import VehicleParams
from plant.tyre import Burckhardt

# (class, fields that must be > 0, fields that must be >= 0)
RANGES: list[tuple[type, tuple[str, ...], tuple[str, ...]]] = [
    (VehicleParams, ("mass_kg", "wheel_inertia_kg_m2", "wheel_radius_m", "gravity_m_s2"),
     ("drag_coeff_kg_m", "bearing_friction_nm_s")),
    (ActuatorParams, ("time_constant_s", "gain_nm_per_bar", "max_torque_nm"), ()),
    (PanicStop, (), ("pressure_bar", "ramp_s", "start_s")),
    (PressHoldRelease, (), ("pressure_bar", "ramp_s", "start_s", "hold_s", "release_s")),
    (Burckhardt, ("c1", "c2"), ("c3", "c4")),
]  # fmt: skip


def _default(cls: type) -> object:
    return Burckhardt(1.28, 23.99, 0.52) if cls is Burckhardt else cls()


@pytest.mark.parametrize(("cls", "positive", "non_negative"), RANGES)
def test_each_field_is_held_to_its_range(
    cls: type, positive: tuple[str, ...], non_negative: tuple[str, ...]
) -> None:
    base = _default(cls)
    for name in positive:
        for bad in (0.0, -1.0, math.nan, math.inf):
            with pytest.raises(ParameterError, match=name):
                replace(base, **{name: bad})  # type: ignore[type-var]
    for name in non_negative:
        replace(base, **{name: 0.0})  # type: ignore[type-var]
        for bad in (-1e-9, math.nan, -math.inf):
            with pytest.raises(ParameterError, match=name):
                replace(base, **{name: bad})  # type: ignore[type-var]


def test_a_class_with_its_own_post_init_is_refused() -> None:
    with pytest.raises(TypeError, match="own __post_init__"):

        @dataclass
        @range_checked(positive=("x",))
        class Both:
            x: float = 1.0

            def __post_init__(self) -> None:
                pass
