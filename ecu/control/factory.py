"""``make_controller(name, **options)``: build any controller from flat keyword options.

Options are routed by name: fields of :class:`~ecu.model.NominalModel` (``mu0``, ``lambda0``,
``slip_model``, ``gain_nm_per_bar``, ...) go to the ECU's model, fields of
:class:`~ecu.control.gate.Gate` (``handback_speed_m_s``, ``cap_to_driver``, ...) to the gate,
fields of :class:`~ecu.reference.ReferenceModel` (``command_slip``, ``bandwidth_rad_s``) to the
reference, fields of :class:`~ecu.control.pid.LeadLagPid` (``kp``, ``ti_s``, ``td_s``, ``psi``,
``discretisation``) to the FBL+PID's PID; the rest to the controller itself. Whole objects may be
passed too (``model=NominalModel(...)``). ``calibration`` (``pi``, ``rule`` only) names an
entry of :data:`ecu.control.calibration.CALIBRATIONS` whose values the other options
override. An unknown option raises :class:`~ecu.errors.ParameterError`.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

from ecu.control.calibration import calibrated_options
from ecu.control.fbl import FblController, FblPidController
from ecu.control.gate import Gate
from ecu.control.passthrough import PassThroughController
from ecu.control.pi import PiController
from ecu.control.pid import LeadLagPid
from ecu.control.rule import RuleController
from ecu.control.types import Controller
from ecu.errors import ParameterError
from ecu.model import NominalModel
from ecu.reference import ReferenceModel

CONTROLLERS: dict[str, type[Any]] = {
    "none": PassThroughController,
    "fbl": FblController,
    "fblpid": FblPidController,
    "pi": PiController,
    "rule": RuleController,
}

# (field of the controller, class of its value)
_PARTS: tuple[tuple[str, type[Any]], ...] = (
    ("model", NominalModel),
    ("gate", Gate),
    ("reference", ReferenceModel),
    ("pid", LeadLagPid),
)


def make_controller(name: str, **options: Any) -> Controller[Any]:
    """Build the controller ``name`` (``none``, ``fbl``, ``fblpid``, ``pi``, ``rule``).

    Parameters
    ----------
    name
        Controller name, case-insensitive.
    **options
        Flat options, routed as described in the module docstring.

    Raises
    ------
    ParameterError
        Unknown name, unknown option, or an invalid value.
    """
    cls = CONTROLLERS.get(name.lower())
    if cls is None:
        raise ParameterError(f"unknown controller {name!r}; choose from {sorted(CONTROLLERS)}")
    own = {f.name for f in fields(cls) if f.init}  # not the fields derived at construction
    kwargs: dict[str, Any] = {}
    remaining = dict(options)
    calibration = remaining.pop("calibration", None)
    if calibration is not None:
        remaining = calibrated_options(name.lower(), str(calibration), remaining)
    for part, part_cls in _PARTS:
        if part not in own:
            continue
        part_fields = {f.name for f in fields(part_cls)}
        routed = {k: remaining.pop(k) for k in list(remaining) if k in part_fields}
        if part in remaining:
            if routed:
                raise ParameterError(f"give either {part}= or its fields {sorted(routed)}")
            kwargs[part] = remaining.pop(part)
        elif routed:
            kwargs[part] = part_cls(**routed)
    unknown = set(remaining) - own
    if unknown:
        raise ParameterError(f"unknown option(s) for {name!r}: {sorted(unknown)}")
    kwargs.update(remaining)
    controller: Controller[Any] = cls(**kwargs)
    return controller
