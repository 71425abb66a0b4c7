"""A study run's node options (``step_dt``) go to the ECU node, the rest to its controller."""

from __future__ import annotations

from tools.common.presets import TIMINGS, RunSpec
from tools.common.runs import controller_options, make_car, spec_configs


def test_step_dt_is_routed_to_the_node_not_the_controller() -> None:
    spec = RunSpec("control", "x", "fblpid", "dry", 0.03, TIMINGS["can-10ms-jit2ms"],
                   options={"step_dt": "counter", "discretisation": "tustin"})  # fmt: skip
    _, ecu = spec_configs(spec, make_car(spec))
    assert ecu.step_dt == "counter"
    assert "step_dt" not in ecu.controller_options
    assert controller_options(spec)["discretisation"] == "tustin"
    plain = RunSpec("core", "x", "fblpid", "dry", 0.03, TIMINGS["can-10ms"])
    assert spec_configs(plain, make_car(plain))[1].step_dt == "receive"
