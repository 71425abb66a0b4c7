"""The ECU's nominal model: its own copy of Table 2, equal to the plant's unless told otherwise."""

from __future__ import annotations

import dataclasses

import pytest

from ecu.errors import ParameterError
from ecu.model import PLAUSIBLE_RANGES, NominalModel
from plant.actuator import ActuatorParams
from plant.params import VehicleParams
from plant.tyre import DRY


def test_the_default_nominal_model_is_the_plants_table_2() -> None:
    # The ECU may not import the plant (the dependency rule) and its belief may be set to
    # differ, so it declares Table 2 again; by default the two copies must agree field for field.
    model, vehicle, actuator = NominalModel(), VehicleParams(), ActuatorParams.table2()
    for field in dataclasses.fields(VehicleParams):
        assert getattr(model, field.name) == getattr(vehicle, field.name), field.name
    assert model.gain_nm_per_bar == actuator.gain_nm_per_bar
    assert model.max_torque_nm == actuator.max_torque_nm
    assert (model.mu0, model.lambda0) == (DRY.mu0, DRY.lambda0)
    assert model.normal_force_n == vehicle.normal_force_n


@pytest.mark.parametrize(
    ("field", "bad"),
    [("mass_kg", 0.0), ("lambda0", -0.1), ("drag_coeff_kg_m", -1.0), ("mu0", float("nan"))],
)
def test_a_belief_out_of_range_is_refused(field: str, bad: float) -> None:
    with pytest.raises(ParameterError, match=field):
        NominalModel(**{field: bad})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "absurd"),
    [
        ("wheel_radius_m", 1e300),  # r² overflows: the first control step raised OverflowError
        ("wheel_radius_m", 1e-300),
        ("bearing_friction_nm_s", 1e300),
        ("mass_kg", 1e300),
        ("wheel_inertia_kg_m2", 1e-300),
        ("drag_coeff_kg_m", 1e300),
        ("gravity_m_s2", 1e300),
        ("gain_nm_per_bar", 1e-300),
        ("max_torque_nm", 1e300),
        ("mu0", 1e300),
        ("lambda0", 1e-200),  # λ0² underflows to 0: μ(0) = 0/0
        ("lambda0", 2.0),  # an optimal slip beyond a locked wheel
    ],
)
def test_a_belief_no_vehicle_could_have_is_refused_by_name(field: str, absurd: float) -> None:
    # Finite and positive is not enough: the model's formulas must stay finite for every
    # measurement the wire can carry, and a 1e300 m wheel is no wheel.
    with pytest.raises(ParameterError, match=rf"^{field} must lie in \[.*\], got "):
        NominalModel(**{field: absurd})  # type: ignore[arg-type]


def test_every_field_of_the_model_has_a_plausible_range_holding_table_2() -> None:
    ranges = PLAUSIBLE_RANGES
    numeric = [f.name for f in dataclasses.fields(NominalModel) if f.name != "slip_model"]
    assert sorted(ranges) == sorted(numeric)
    for name, (low, high) in ranges.items():
        assert low <= getattr(NominalModel(), name) <= high, name
        NominalModel(**{name: low})  # the bounds themselves are valid
        NominalModel(**{name: high})
