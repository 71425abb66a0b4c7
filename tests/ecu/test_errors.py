"""Each Literal-typed option of the ECU is held to its type's members (``require_choice``)."""

from __future__ import annotations

import re
from typing import Any, get_args

import pytest

from ecu.config import EcuConfig, StepDt, Trigger, VehicleSpeedSource
from ecu.control.fbl import AntiWindup, FblController, FblPidController, Friction, Structure
from ecu.control.pi import Feedforward, PiAntiWindup, PiController
from ecu.control.pid import Discretisation, LeadLagPid
from ecu.errors import ParameterError
from ecu.model import NominalModel, SlipModel

CHOICES: list[tuple[type, str, Any]] = [
    (NominalModel, "slip_model", SlipModel),
    (LeadLagPid, "discretisation", Discretisation),
    (PiController, "feedforward", Feedforward),
    (PiController, "anti_windup", PiAntiWindup),
    (FblController, "friction", Friction),
    (FblPidController, "structure", Structure),
    (FblPidController, "anti_windup", AntiWindup),
    (EcuConfig, "trigger", Trigger),
    (EcuConfig, "vehicle_speed", VehicleSpeedSource),
    (EcuConfig, "step_dt", StepDt),
]


@pytest.mark.parametrize(("cls", "name", "kind"), CHOICES)
def test_an_option_takes_exactly_the_members_of_its_type(cls: type, name: str, kind: Any) -> None:
    members = get_args(kind)
    assert len(members) >= 2
    for member in members:
        assert getattr(cls(**{name: member}), name) == member
    listed = ", ".join(members)
    for bad in ("bogus", members[0].upper(), None):
        with pytest.raises(
            ParameterError, match=re.escape(f"{name} must be one of {listed}, got {bad!r}")
        ):
            cls(**{name: bad})
