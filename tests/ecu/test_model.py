"""The ECU's nominal model: its own copy of Table 2, equal to the plant's unless told otherwise."""

from __future__ import annotations

import dataclasses

import pytest

from ecu.errors import ParameterError
from ecu.model import NominalModel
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
