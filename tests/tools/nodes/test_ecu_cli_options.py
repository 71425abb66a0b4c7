"""brake-ecu's controller options: ``--set`` values are of the option's type (a boolean is
true/false/1/0, not Python's truthiness), and an unknown option names the valid ones."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from ecu.control.calibration import CALIBRATED
from ecu.control.factory import CONTROLLERS, make_controller
from ecu.control.fbl import FblPidController
from ecu.errors import ParameterError
from tests.helpers.cli import usage_error_lines
from tools.nodes import ecu_cli
from tools.nodes.plant_cli import ConfigError

VIRTUAL = ["-i", "virtual", "-c", "ecu-cli-options"]


def _options(*argv: str) -> dict[str, Any]:
    return ecu_cli.controller_options(ecu_cli.build_parser().parse_args(list(argv)))


@pytest.mark.parametrize(
    ("text", "value"),
    [("false", False), ("FALSE", False), ("0", False), ("true", True), ("True", True), ("1", True)],
)
def test_a_boolean_option_takes_true_false_1_0_in_any_case(text: str, value: bool) -> None:
    options = _options("--set", f"cap_to_driver={text}")
    assert options == {"cap_to_driver": value}
    # ...and the controller gets it.
    controller = make_controller("fblpid", **options)
    assert isinstance(controller, FblPidController)
    assert controller.gate.cap_to_driver is value


@pytest.mark.parametrize("text", ["no", "off", "flase", "yes", "", "2"])
def test_any_other_boolean_spelling_is_an_error_not_true(text: str) -> None:
    with pytest.raises(ConfigError) as exc:
        _options("--set", f"cap_to_driver={text}")
    assert str(exc.value) == (
        f"--set cap_to_driver: expected true, false, 1 or 0 (any case), got {text!r}"
    )


def test_a_bad_boolean_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    argv = [*VIRTUAL, "--duration-s", "0.05", "--set", "cap_to_driver=no"]
    assert usage_error_lines(capsys, ecu_cli.main, argv)[-1] == (
        "brake-ecu: error: --set cap_to_driver: expected true, false, 1 or 0 (any case), got 'no'"
    )


@pytest.mark.parametrize(
    ("item", "expected"),
    [
        ("kappa_per_s=20", {"kappa_per_s": 20.0}),
        ("structure=virtual", {"structure": "virtual"}),
        ("anti-windup=clamping", {"anti_windup": "clamping"}),
        ("tracking_time_s=none", {"tracking_time_s": None}),
        ("tracking_time_s=0.5", {"tracking_time_s": 0.5}),
    ],
)
def test_set_values_get_the_option_s_type(item: str, expected: dict[str, Any]) -> None:
    assert _options("--set", item) == expected


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("kappa_per_s=abc", "--set kappa_per_s: expected a number, got 'abc'"),
        ("kappa_per_s=inf", "--set kappa_per_s: expected a finite number, got 'inf'"),
        ("structure=cascade", "--set structure: expected one of torque, virtual, both, got "
         "'cascade'"),
    ],
)  # fmt: skip
def test_a_set_value_not_of_the_option_s_type_names_the_option(item: str, message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        _options("--set", item)
    assert str(exc.value) == message


def test_an_unknown_option_lists_the_controller_s_options_and_the_dedicated_flag() -> None:
    with pytest.raises(ConfigError) as exc:
        _options("--set", "kappa=20")
    message = str(exc.value)
    head, _, listed = message.partition("; its options: ")
    assert head == "--set kappa: no such option for controller 'fblpid' (use --kappa)"
    assert listed.split(", ") == sorted(ecu_cli.controller_option_types("fblpid"))
    assert "kappa_per_s" in listed.split(", ") and "\n" not in message


def test_an_unknown_option_without_a_flag_gives_no_flag_hint() -> None:
    with pytest.raises(ConfigError) as exc:
        _options("--controller", "pi", "--set", "cap_to_drive=false")
    assert str(exc.value).startswith(
        "--set cap_to_drive: no such option for controller 'pi'; its options: "
    )
    assert "use --" not in str(exc.value)


def test_a_flag_of_another_controller_says_which_controllers_take_it() -> None:
    with pytest.raises(ConfigError) as exc:
        _options("--controller", "pi", "--kappa", "20")
    assert str(exc.value) == "--kappa applies to controller fbl, fblpid, not 'pi'"


def _current_values(controller: Any) -> dict[str, Any]:
    """The controller's options as the defaults it was built with."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(controller):
        value = getattr(controller, f.name)
        if dataclasses.is_dataclass(value):
            values.update({p.name: getattr(value, p.name) for p in dataclasses.fields(value)})
    for f in dataclasses.fields(controller):
        if f.init and not dataclasses.is_dataclass(getattr(controller, f.name)):
            values.setdefault(f.name, getattr(controller, f.name))
    return values


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_the_listed_options_are_the_ones_make_controller_takes(name: str) -> None:
    listed = ecu_cli.controller_option_types(name)
    values = _current_values(make_controller(name))
    if name in CALIBRATED:  # the factory's own option, not a field: the defaults are table2's
        assert "calibration" in listed
        values["calibration"] = "table2"
    assert set(listed) == set(values)
    for option in listed:
        make_controller(name, **{option: values[option]})  # accepted, no "unknown option"
    with pytest.raises(ParameterError, match="unknown option"):
        make_controller(name, kappa=1.0)  # the flag's name is not an option


def _refused(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[object, list[str]]:
    """brake-ecu's exit code for ``argv`` (returned, or argparse's SystemExit) and stderr."""
    try:
        code: object = ecu_cli.main([*VIRTUAL, "--duration-s", "0.05", *argv])
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    assert captured.out == ""
    return code, captured.err.strip().splitlines()


@pytest.mark.parametrize(
    ("item", "name"),
    [
        ("wheel_radius_m=1e300", "wheel_radius_m"),  # finite, > 0, and r**2 overflows
        ("wheel_radius_m=1e-300", "wheel_radius_m"),
        ("bearing_friction_nm_s=1e300", "bearing_friction_nm_s"),
        ("mass_kg=1e-300", "mass_kg"),
    ],
)
def test_a_model_no_vehicle_has_is_refused_before_the_run(
    item: str, name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # Refused as a --set value not of its option's type is (the same exit code, the same
    # form), with the model's message naming the field; it never runs.
    code, lines = _refused(capsys, "--set", item)
    like_code, like_lines = _refused(capsys, "--set", "cap_to_driver=no")
    assert code == like_code != 0
    assert len(lines) == len(like_lines)
    assert lines[-1].startswith(f"brake-ecu: error: {name} must lie in [")
