"""Every numeric flag of brake-plant and brake-ecu: a value out of its range is argparse's usage
and one ``error: argument --FLAG: ...`` line, exit 2 (README "Exit codes"), never exit 1 with an
internal name.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import pytest

from tests.helpers.cli import usage_error_lines
from tools.common.cli_args import WHEEL_SPEED_PERIOD_MS
from tools.nodes import ecu_cli, plant_cli

VIRTUAL = ["-i", "virtual", "-c", "cli-ranges"]
#: Per tool: the bus, and a short run, so that a value wrongly accepted fails the test at once
#: instead of running on (the flag under test comes after these: argparse keeps the last).
BOUNDED = {
    "brake-plant": [*VIRTUAL, "--wait-ecu-s", "0", "--timeout-s", "0.05"],
    "brake-ecu": [*VIRTUAL, "--duration-s", "0.05"],
}

#: Typed flags added by vbus.cli_common (the bus and scheduling groups, --log): checked there
#: and in tests/tools/common/test_usage_errors.py.
SHARED = {"--bitrate", "--cpu", "--rt-priority", "--log"}

#: One out-of-range value per typed flag, with the message argparse must print for it.
PLANT_BAD = {
    "--change-m": ("0", "must be positive, got '0'"),
    "--speed-kmh": ("-10", "must be in (4, 400], got '-10'"),
    "--driver-pressure-bar": ("-5", "must be in (0, 250], got '-5'"),
    "--ramp-s": ("-1", "must be >= 0, got '-1'"),
    "--stops": ("0", "must be at least 1, got '0'"),
    "--pause-s": ("-1", "must be in [0, 1000000000], got '-1'"),
    "--max-stop-s": ("0", "must be in (0, 1000000000], got '0'"),
    "--wheel-speed-period-ms": ("25", "must be in [1, 20], got '25'"),
    "--command-timeout-factor": ("0", "must be at least 1, got '0'"),
    "--wait-ecu-s": ("-1", "must be in [0, 1000000000], got '-1'"),
    "--timeout-s": ("0", "must be in (0, 1000000000], got '0'"),
}
ECU_BAD = {
    "--kappa": ("-1", "must be >= 0, got '-1'"),
    "--mu0": ("0", "must be positive, got '0'"),
    "--lambda0": ("1", "must be in (0, 1), got '1'"),
    "--command-slip": ("1", "must be in [0, 1), got '1'"),
    "--kp": ("-1", "must be >= 0, got '-1'"),
    "--ti-s": ("0", "must be positive, got '0'"),
    "--td-s": ("0", "must be positive, got '0'"),
    "--loop-gain-s": ("0", "must be positive, got '0'"),
    "--period-ms": ("0.5", "must be in [1, 1000000), got '0.5'"),
    "--phase-ms": ("-1", "must be in [0, 1000000), got '-1'"),
    "--wheel-speed-period-ms": ("25", "must be in [1, 20], got '25'"),
    "--timeout-factor": ("0", "must be at least 1, got '0'"),
    "--recovery-frames": ("0", "must be at least 1, got '0'"),
    "--duration-s": ("0", "must be in (0, 1000000000], got '0'"),
    "--poll-window-us": ("2e6", "must be in [0, 1000000], got '2e6'"),
}
CLIS = {
    "brake-plant": (plant_cli.build_parser, plant_cli.main, PLANT_BAD),
    "brake-ecu": (ecu_cli.build_parser, ecu_cli.main, ECU_BAD),
}
#: Further bad values of flags above: the other end of a range, a non-finite number.
MORE_BAD = [
    ("brake-ecu", "--mu0", "nan", "expected a finite number, got 'nan'"),
    ("brake-ecu", "--lambda0", "0", "must be in (0, 1), got '0'"),
    ("brake-ecu", "--kp", "nan", "expected a finite number, got 'nan'"),
    ("brake-ecu", "--kp", "-1487", "must be >= 0, got '-1487'"),
    # Finite, but no number of nanoseconds: refused by the parser, before a bus is opened.
    *[
        ("brake-plant", flag, "1e308", "must be in [0, 1000000000], got '1e308'")
        for flag in ("--pause-s", "--wait-ecu-s")
    ],
    *[
        ("brake-plant", flag, "1e308", "must be in (0, 1000000000], got '1e308'")
        for flag in ("--max-stop-s", "--timeout-s")
    ],
    ("brake-ecu", "--duration-s", "1e308", "must be in (0, 1000000000], got '1e308'"),
    ("brake-ecu", "--phase-ms", "1e308", "must be in [0, 1000000), got '1e308'"),
    # Below the shortest control period of the DBC contract (and 0 ns after rounding).
    ("brake-ecu", "--period-ms", "1e-320", "must be in [1, 1000000), got '1e-320'"),
]
CASES = [
    (prog, flag, value, message)
    for prog, (_, _, bad) in CLIS.items()
    for flag, (value, message) in bad.items()
] + MORE_BAD


def _typed_flags(
    parser: argparse.ArgumentParser, types: tuple[object, ...] | None = None
) -> set[str]:
    """The flags of ``parser`` that take a typed value (with ``types``: one of these), but the
    SHARED ones."""
    return {
        action.option_strings[-1]
        for action in parser._actions
        if action.type is not None
        and (types is None or action.type in types)
        and action.option_strings
    } - SHARED


@pytest.mark.parametrize("prog", sorted(CLIS))
def test_every_typed_flag_has_an_out_of_range_case(prog: str) -> None:
    # A flag added without a case here is not checked by the test below: make it fail.
    build, _, bad = CLIS[prog]
    assert _typed_flags(build()) == set(bad)


@pytest.mark.parametrize("prog", sorted(CLIS))
def test_no_typed_flag_takes_any_float_or_int(prog: str) -> None:
    # type=float accepts nan and any range; type=int any integer: the run would then fail late.
    build, _, _ = CLIS[prog]
    assert _typed_flags(build(), (float, int)) == set()


@pytest.mark.parametrize(("prog", "flag", "value", "message"), CASES)
def test_a_flag_value_out_of_range_is_a_usage_error_naming_the_flag(
    capsys: pytest.CaptureFixture[str], prog: str, flag: str, value: str, message: str
) -> None:
    _, main, _ = CLIS[prog]
    err = usage_error_lines(capsys, main, [*BOUNDED[prog], flag, value])
    assert err[0].startswith(f"usage: {prog} ")
    assert err[-1] == f"{prog}: error: argument {flag}: {message}"


@pytest.mark.parametrize(
    ("main", "prog"), [(plant_cli.main, "brake-plant"), (ecu_cli.main, "brake-ecu")]
)
@pytest.mark.parametrize("value", ["0.5", "20.5", "25"])
def test_both_clis_refuse_the_same_wheel_speed_periods(
    capsys: pytest.CaptureFixture[str],
    main: Callable[[list[str]], int],
    prog: str,
    value: str,
) -> None:
    err = usage_error_lines(capsys, main, [*BOUNDED[prog], "--wheel-speed-period-ms", value])
    assert "argument --wheel-speed-period-ms: must be in [1, 20]" in err[-1]


@pytest.mark.parametrize("build", [plant_cli.build_parser, ecu_cli.build_parser])
@pytest.mark.parametrize("value", WHEEL_SPEED_PERIOD_MS)
def test_both_clis_accept_the_ends_of_the_wheel_speed_range(
    build: Callable[[], argparse.ArgumentParser], value: float
) -> None:
    args = build().parse_args(["--wheel-speed-period-ms", f"{value:g}"])
    assert args.wheel_speed_period_ms == value


@pytest.mark.parametrize("build", [plant_cli.build_parser, ecu_cli.build_parser])
def test_both_helps_state_the_wheel_speed_range(
    build: Callable[[], argparse.ArgumentParser],
) -> None:
    (action,) = [a for a in build()._actions if "--wheel-speed-period-ms" in a.option_strings]
    assert action.help is not None and "1-20 ms" in action.help


def test_plant_choice_flags_show_their_default_in_help() -> None:
    for action in plant_cli.build_parser()._actions:
        if action.choices is not None and action.default is not None:
            assert action.help is not None
            assert action.help.endswith(f"({action.default})"), action.option_strings


def test_a_negative_pid_gain_by_set_is_refused_as_by_its_flag(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # A negative Kp turns eq. (23)'s feedback positive: the slip error grows instead of
    # shrinking. It was accepted by --kp and by --set kp.
    err = usage_error_lines(capsys, ecu_cli.main, [*BOUNDED["brake-ecu"], "--set", "kp=-5"])
    assert err[-1] == "brake-ecu: error: --set kp: must be >= 0, got '-5' (as --kp)"


def test_kp_0_is_accepted_and_its_help_says_what_it_does() -> None:
    # Kp = 0 is the PID off (eq. 23 times 0): fblpid is then the FBL alone.
    args = ecu_cli.build_parser().parse_args(["--kp", "0"])
    assert args.kp == 0.0
    (action,) = [a for a in ecu_cli.build_parser()._actions if "--kp" in a.option_strings]
    assert action.help is not None and "0 turns the PID off" in action.help
