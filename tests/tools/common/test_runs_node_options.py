"""A stop's ``step_dt`` configures the ECU node on the bus, not its controller."""

from __future__ import annotations

import pytest

from tools.common.presets import TIMINGS
from tools.common.runs import spec_configs
from tools.common.stop import RunSpec, Stop


def test_step_dt_goes_to_the_node_and_into_the_row_options() -> None:
    stop = Stop(controller="fblpid", options={"discretisation": "tustin"}, step_dt="counter")
    spec = RunSpec("control", "x", stop, TIMINGS["can-10ms-jit2ms"])
    _, ecu = spec_configs(spec, stop.car())
    assert ecu.step_dt == "counter"
    assert "step_dt" not in ecu.controller_options
    assert ecu.controller_options["discretisation"] == "tustin"
    assert stop.tuned_options() == {"discretisation": "tustin", "step_dt": "counter"}
    plain = Stop(controller="fblpid")
    assert (
        spec_configs(RunSpec("core", "x", plain, TIMINGS["can-10ms"]), plain.car())[1].step_dt
        == "receive"
    )
    assert "step_dt" not in plain.tuned_options()
    with pytest.raises(ValueError, match="step_dt"):
        Stop(step_dt="clock")  # type: ignore[arg-type]
