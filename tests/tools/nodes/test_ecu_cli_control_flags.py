"""brake-ecu's control flags: PID discretisation, scheduled Kp, calibration, the step's dt."""

from __future__ import annotations

from typing import Any

import pytest

from ecu.control.fbl import FblPidController
from ecu.control.pi import PiController
from ecu.control.rule import RuleController
from ecu.node import EcuNode
from tools.nodes import ecu_cli
from tools.nodes.config import ConfigError


def _node(*argv: str) -> EcuNode:
    return EcuNode(ecu_cli.ecu_config(ecu_cli.build_parser().parse_args(list(argv))))


def _controller(*argv: str) -> Any:
    return _node(*argv)._controller


def test_defaults_are_unchanged() -> None:
    node = _node()
    assert node.config.step_dt == "receive"
    ctrl = node._controller
    assert isinstance(ctrl, FblPidController)
    assert ctrl.pid.discretisation == "backward_euler" and ctrl.loop_gain_s is None


def test_the_flags_reach_the_controller_and_the_node() -> None:
    ctrl = _controller("--discretisation", "tustin", "--loop-gain-s", "12.5")
    assert isinstance(ctrl, FblPidController)
    assert ctrl.pid.discretisation == "tustin" and ctrl.loop_gain_s == 12.5
    assert _node("--step-dt", "counter").config.step_dt == "counter"
    pi = _controller("--controller", "pi", "--loop-gain-s", "8")
    assert isinstance(pi, PiController) and pi.loop_gain_s == 8.0


def test_calibration_sets_the_entry_and_explicit_options_win() -> None:
    rule = _controller("--controller", "rule", "--calibration", "valves")
    assert isinstance(rule, RuleController)
    assert rule.dump_rate_bar_s == 1587.0
    pi = _controller("--controller", "pi", "--calibration", "fast", "--set", "ti_s=0.5")
    assert isinstance(pi, PiController) and pi.ti_s == 0.5


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--calibration", "fast"], "--calibration applies to controller pi, rule, not 'fblpid'"),
        (["--controller", "fbl", "--discretisation", "tustin"],
         "--discretisation applies to controller fblpid, not 'fbl'"),
        (["--controller", "rule", "--loop-gain-s", "2"],
         "--loop-gain-s applies to controller fblpid, pi, not 'rule'"),
    ],
)  # fmt: skip
def test_a_flag_of_another_controller_is_one_error(argv: list[str], message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        ecu_cli.ecu_config(ecu_cli.build_parser().parse_args(argv))
    assert str(exc.value) == message


@pytest.mark.parametrize(
    "argv",
    [["--loop-gain-s", "0"], ["--loop-gain-s", "nan"], ["--step-dt", "clock"],
     ["--calibration", "wet"], ["--discretisation", "zoh"]],
)  # fmt: skip
def test_out_of_range_values_are_argparse_errors(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        ecu_cli.build_parser().parse_args(argv)
    assert exc.value.code == 2
