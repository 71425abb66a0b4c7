"""Calibrations of the baseline ECUs (PI, rule-based) for the hydraulics they drive.

A production ABS is calibrated for its hydraulic unit: the same logic with other thresholds,
ramps and gains on another brake. The baselines' class defaults are the ``table2`` calibration
(designed for Table 2's τ = 0.3 s, see :mod:`ecu.control.pi` and :mod:`ecu.control.rule`);
``make_controller("pi", calibration="fast")`` takes the entry for the fast brake (τ = 0.03 s)
instead, ``"valves"`` the one for the valve modulator of :mod:`plant.valves`. Options given
with the calibration override its values. Without ``calibration`` nothing changes.

How the entries were obtained (``python -m tools.study.calibrate`` repeats it and prints the
grid; docs/DESIGN.md, "Controller options, calibration and the control facts"): a grid search
on the study's bus (``can-10ms``) over the criterion J = mean over the dry, the icy and the
dry→ice stop (the μ jump 15 m into the stop: a calibration must hold through it) of (stopping
distance ÷ the friction limit + 10·lock fraction), an unfinished stop counting as infinite, on
the first-order brake of the actuator's τ, and for the valves on the valve plant itself (their
equivalent lag, the measured 10-90 % build time :data:`VALVES_BUILD_TAU_S`, caps the PI's gain
and is the rule's second pressure-model candidate). Searched: the PI's ``loop_gain_s`` ∈ {2, 8,
16, 32, 64} s⁻¹ up to the actuator's corner 1/τ (its design rule: the crossover below the lag)
× ``ti_s`` ∈ {0.03, 0.1, 0.3, 1} s; the rule's ``reapply_time_s`` ∈ {0.2, 0.3, 0.45, 0.6} s ×
``pressure_model_time_constant_s`` ∈ {the brake's τ, 0.3 s}. Not searched, the valves' measured
dump rate (1587 bar/s over a 120 bar step) caps the rule's dump ramp. The grid contains the
``table2`` values, so by J an entry is never worse than reusing them.

Results (J: table2 reused → calibrated): PI fast 3.3730 → 1.0617 (32 s⁻¹, Ti 0.1 s), PI valves
3.3415 → 1.0807 (8 s⁻¹, Ti 0.03 s; the grid's 16 s⁻¹ at Ti 0.03 s gives 1.0742, 0.6 % less,
from one stop per road: not retuned): Table 2's PI locks the wheel for 59 % of the dry→ice stop
behind either brake. The rule-based ECU gains little from its grid: fast 1.1253 → 1.1239 (ramp
0.45 s), valves 1.6426 → 1.6360 (ramp 0.2 s), both keeping Table 2's 0.3 s wheel-pressure
model: at the brake's true τ its speed scaling is less conservative, the icy stop longer (fast:
J 1.1361 at best) and on the valves the dry→ice stop does not finish. Two argmins lie on the
grid's edge (the valves' PI Ti 0.03 s and rule ramp 0.2 s): a wider grid may find a little
more.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from ecu.errors import ParameterError

CALIBRATED = ("pi", "rule")
"""The controllers that take a calibration."""

VALVES_BUILD_TAU_S = 0.056
"""First-order lag with the valve modulator's 10-90 % build time (776 bar/s over 96 bar:
0.124 s = 2.197·τ), the valves' equivalent τ."""

_TABLE: dict[str, dict[str, dict[str, Any]]] = {
    "table2": {
        "pi": {"loop_gain_s": 2.0, "ti_s": 1.0},
        "rule": {"pressure_model_time_constant_s": 0.3, "reapply_time_s": 0.3,
                 "dump_rate_bar_s": 2000.0},
    },
    "fast": {
        "pi": {"loop_gain_s": 32.0, "ti_s": 0.1},
        "rule": {"pressure_model_time_constant_s": 0.3, "reapply_time_s": 0.45,
                 "dump_rate_bar_s": 2000.0},
    },
    "valves": {
        "pi": {"loop_gain_s": 8.0, "ti_s": 0.03},
        "rule": {"pressure_model_time_constant_s": 0.3, "reapply_time_s": 0.2,
                 "dump_rate_bar_s": 1587.0},
    },
}  # fmt: skip

CALIBRATIONS: Mapping[str, Mapping[str, Mapping[str, Any]]] = MappingProxyType(
    {k: MappingProxyType({c: MappingProxyType(v) for c, v in e.items()}) for k, e in _TABLE.items()}
)
"""Calibration name (the actuator: ``table2``, ``fast``, ``valves``) -> controller -> options."""


def calibrated_options(
    controller: str, calibration: str, options: Mapping[str, Any]
) -> dict[str, Any]:
    """``options`` over the calibration's values for ``controller``.

    Raises
    ------
    ParameterError
        Unknown calibration, or a controller that takes none.
    """
    entry = CALIBRATIONS.get(calibration)
    if entry is None:
        raise ParameterError(
            f"unknown calibration {calibration!r}; choose from {sorted(CALIBRATIONS)}"
        )
    if controller not in entry:
        raise ParameterError(
            f"calibration applies to controller {', '.join(CALIBRATED)}, not {controller!r}"
        )
    return {**entry[controller], **options}
