"""``brake-ecu`` (also ``python -m ecu``): the ABS ECU as a process on a python-can bus.

Hosts :class:`ecu.node.EcuNode` with :class:`vbus.wall.WallRunner` until SIGINT, SIGTERM,
SIGHUP or SIGQUIT (or ``--duration-s``), then closes the log and prints a summary on stderr:
the runner's tick lateness and frame counts, the ECU's state changes, fault entries and
rejected frames. Each state change is also printed as it happens, so an engineer watching the
terminal sees the ECU fall into FAULT when the plant goes away and recover when it comes back.
A plant configured otherwise is warned of once each (:mod:`tools.nodes.ecu_monitor`): another
``WHEEL_SPEED`` period, an input never received or never valid, a SecOC rejection.

Nothing received ends it: undecodable datagrams, error/remote/FD frames and interface errors
are counted by kind (a warning for the first of each, the counts in the summary's
``rx dropped``), and so are the frames the kernel dropped at the bus's socket, its buffer full
(a warning, ``kernel dropped N`` in the summary; ``vbus.kernel_drops``). The frames waiting
in the bus's receive queue when the run ends are read then and logged, not handled
(``drained at stop N`` in the summary; ``vbus.wall``). Only a bus on which
every receive fails for 2 s (``vbus.wall.BUS_GONE_NS``) ends the run, with its log closed,
``error: bus gone: ...`` and exit code 1. A ``--log`` that cannot be written (a full disk)
does not end it either: the ECU runs on unlogged, and ends with ``error: --log FILE: ...`` and
exit code 1.

Exit code 0 after a stop by a signal (the log closed whole): without ``--duration-s`` the ECU
runs until it is stopped, as candump does, so that is the end asked for; 0 at the end of
``--duration-s`` too, and 128 + the signal (130 SIGINT, 143 SIGTERM; ``vbus.cli_common``) for
a signal before it; 1 with one ``error: ...`` line for a configuration that needs a file
(an unreadable DBC or SecOC key, a ``--log`` that cannot be written, ...) or a bus that cannot
be opened; 2 with argparse's usage, before anything runs, for flags the ECU cannot be
configured with (a value out of its range, a task flag of the other trigger, an option the
controller does not have, a ``--set`` value not of the option's type: :func:`usage_problem`).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import types
import typing
from collections.abc import Sequence
from typing import Any, Literal

from ecu.config import EcuConfig, StepDt, Trigger, VehicleSpeedSource
from ecu.control.calibration import CALIBRATED, CALIBRATIONS
from ecu.control.factory import CONTROLLERS, make_controller
from ecu.control.fbl import AntiWindup, FblPidController, Friction, Structure
from ecu.control.pi import PiController
from ecu.control.pid import Discretisation, LeadLagPid
from ecu.model import NominalModel, SlipModel
from ecu.node import EcuNode
from ecu.reference import ReferenceModel
from tools.common.cli_args import (
    WHEEL_SPEED_PERIOD_MS,
    float_range,
    non_negative_float,
    open_unit_float,
    positive_float,
    positive_int,
    positive_seconds,
    refused_by,
    wheel_speed_period_ms,
)
from tools.nodes.config import ConfigError, add_dbc_argument, host_node, load_codec, node_parser
from tools.nodes.ecu_monitor import PROG, EcuMonitor
from vbus.cli_common import (
    StopRequest,
    check_output_paths,
    failed_run_exit,
    run_command,
    say,
    stopped_run_exit,
)
from vbus.secoc_store import add_secoc_key_argument, secoc_from_args

_MS = 1_000_000
_S = 1_000_000_000

#: Flag destination -> make_controller option (only flags actually given are passed, so a
#: controller that has no such option is only an error when the user asked for it).
_OPTION_FLAGS = {
    "kappa": "kappa_per_s",
    "structure": "structure",
    "anti_windup": "anti_windup",
    "friction": "friction",
    "mu0": "mu0",
    "lambda0": "lambda0",
    "slip_model": "slip_model",
    "command_slip": "command_slip",
    "kp": "kp",
    "ti_s": "ti_s",
    "td_s": "td_s",
    "discretisation": "discretisation",
    "loop_gain_s": "loop_gain_s",
    "calibration": "calibration",
}

#: Spellings ``--set`` takes for a boolean option (compared case-insensitively).
_BOOLEANS = {"true": True, "false": False, "1": True, "0": False}

#: Largest --period-ms / --phase-ms / --poll-window-us: beyond any sensible period, and ns
#: stay small ints.
_MAX_PERIOD_MS = 1e6
#: Smallest --period-ms: the shortest control period the DBC contract takes for the messages
#: of the loop (``tools.nodes.config.PERIOD_RANGES_MS``). A faster task only repeats steps on
#: the same measurements and fills the bus with commands that it cannot carry.
_MIN_PERIOD_MS = 1.0
_MAX_POLL_WINDOW_US = 1e6
#: Largest --timeout-factor: a receive timeout of 1 s at the longest WHEEL_SPEED period (20 ms;
#: 0.5 s at the DBC's 10 ms), and BRAKE_DEMAND's at its 20 ms. A factor of any size would switch
#: the receive timeouts off, and so the FAULT on a silent input.
MAX_TIMEOUT_FACTOR = 50


def timeout_factor(text: str) -> int:
    """argparse type of ``--timeout-factor``: an integer in [1, :data:`MAX_TIMEOUT_FACTOR`]."""
    value = positive_int(text)
    if value > MAX_TIMEOUT_FACTOR:
        raise argparse.ArgumentTypeError(f"must be from 1 to {MAX_TIMEOUT_FACTOR}, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``brake-ecu`` (pure: builds the parser, parses nothing)."""
    parser = node_parser(
        PROG,
        "The ABS ECU as a CAN node: receives WHEEL_SPEED and BRAKE_DEMAND, sends "
        "BRAKE_PRESSURE_CMD and ECU_STATUS, runs until SIGINT, SIGTERM, SIGHUP or SIGQUIT.",
    )
    # The defaults shown are the classes' own (Table 1, eq. 24), read from them, not copied;
    # so are the choices of an option whose type is a Literal.
    fbl = {f.name: f.default for f in dataclasses.fields(FblPidController)}
    model, ref, pid = NominalModel(), ReferenceModel(), LeadLagPid()
    ctl = parser.add_argument_group("controller")
    ctl.add_argument(
        "--controller",
        choices=sorted(CONTROLLERS),
        default="fblpid",
        help="slip controller: fbl, fblpid (the paper's hybrid), pi, rule, none (fblpid)",
    )
    # The controller options that have a flag of their own (_OPTION_FLAGS; --calibration, the
    # factory's, below): flag, value (an argparse type, or a Literal whose values are the
    # choices), help.
    options: list[tuple[str, Any, str]] = [
        ("--kappa", non_negative_float,
         f"FBL error gain κ [1/s] (fbl, fblpid; {fbl['kappa_per_s']:g})"),
        ("--structure", Structure,
         f"FBL+PID combination, Figure 3 (a) torque, (b) virtual, (c) both ({fbl['structure']})"),
        ("--anti-windup", AntiWindup, f"FBL+PID integrator anti-windup ({fbl['anti_windup']})"),
        ("--friction", Friction,
         "friction the FBL uses: the nominal model's, or estimated from deceleration "
         f"({fbl['friction']})"),
        ("--mu0", positive_float, f"nominal model's peak friction μ0 ({model.mu0:g})"),
        ("--lambda0", open_unit_float, f"nominal model's optimal slip λ0 ({model.lambda0:g})"),
        ("--slip-model", SlipModel,
         "slip dynamics the FBL is built on: corrected, or eq. (12) as printed "
         f"({model.slip_model})"),
        ("--command-slip", float_range(0.0, 1.0, high_open=True),  # ReferenceModel's range
         f"reference slip λ* (reference model; default {ref.command_slip:g})"),
        ("--kp", non_negative_float,
         f"PID gain of fblpid, >= 0 (0 turns the PID off: its output is 0; default {pid.kp:g})"),
        ("--ti-s", positive_float, f"PID integral time of fblpid [s] (default {pid.ti_s:g})"),
        ("--td-s", positive_float, f"PID derivative time of fblpid [s] (default {pid.td_s:g})"),
        ("--discretisation", Discretisation,
         f"discretisation of the fblpid's PID, eq. (23) ({pid.discretisation})"),
        ("--loop-gain-s", positive_float,
         "speed-scheduled gain [1/s]: Kp(v) = L·J·v/r, so the loop gain Kp·r/(J·v) is L at "
         "every speed (fblpid: structure torque; default fixed Kp. pi: default "
         f"{_pi_loop_gain():g})"),
    ]  # fmt: skip
    for flag, kind, text in options:
        literal = typing.get_origin(kind) is Literal
        value = {"choices": typing.get_args(kind)} if literal else {"type": kind}
        ctl.add_argument(flag, **value, help=text)
    ctl.add_argument(
        "--calibration",
        choices=sorted(CALIBRATIONS),
        help="the baseline's calibration for the hydraulics it drives (pi, rule): table2 "
        "(τ = 0.3 s, the defaults), fast (τ = 0.03 s), valves (docs/DESIGN.md)",
    )
    ctl.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="any other make_controller option of the controller (repeatable), e.g. --set "
        "cap_to_driver=false; a boolean takes true/false/1/0",
    )
    task = parser.add_argument_group("task and wire")
    ws_low, ws_high = WHEEL_SPEED_PERIOD_MS
    task.add_argument(
        "--trigger",
        choices=typing.get_args(Trigger),
        default="event",
        help="event: one step per WHEEL_SPEED; time: steps at --period-ms (event)",
    )
    task.add_argument(
        "--period-ms",
        type=float_range(_MIN_PERIOD_MS, _MAX_PERIOD_MS, high_open=True),
        help="time-triggered control period (10 ms)",
    )
    task.add_argument(
        "--phase-ms",
        type=float_range(0.0, _MAX_PERIOD_MS, high_open=True),
        default=0.0,
        help="time-triggered phase (0)",
    )
    task.add_argument(
        "--step-dt",
        choices=typing.get_args(StepDt),
        default="receive",
        help="event trigger: the step's dt from receive times, or the WHEEL_SPEED alive "
        "counter's delta times the expected period (receive)",
    )
    task.add_argument(
        "--wheel-speed-period-ms",
        type=wheel_speed_period_ms,
        help=f"expected WHEEL_SPEED period for supervision, {ws_low:g}-{ws_high:g} ms as the "
        "plant's flag (the DBC's 10 ms)",
    )
    task.add_argument(
        "--vehicle-speed",
        choices=typing.get_args(VehicleSpeedSource),
        default="measured",
        help="measured: the controller takes VehicleSpeed of WHEEL_SPEED; estimated: it never "
        "reads it and uses its reference-speed filter on the wheel speed and LONG_ACCEL, sending "
        "the estimate on ECU_SPEED_ESTIMATE; give the plant the same (measured)",
    )
    task.add_argument(
        "--timeout-factor",
        type=timeout_factor,
        default=4,
        help=f"receive timeout in periods of each message, 1-{MAX_TIMEOUT_FACTOR} (4); raise it "
        "on a host that stalls",
    )
    task.add_argument(
        "--recovery-frames",
        type=positive_int,
        default=5,
        help="consecutive good frames that end a FAULT (5)",
    )
    task.add_argument(
        "--duration-s",
        type=positive_seconds,
        help="stop cleanly after this many seconds (default: never)",
    )
    add_dbc_argument(task)
    task.add_argument(
        "--poll-window-us",
        type=float_range(0.0, _MAX_POLL_WINDOW_US),
        help="poll the bus without sleeping this long either side of each expected WHEEL_SPEED "
        "(event trigger; 0 disables; default 300 µs, none under --rt-priority; README)",
    )
    add_secoc_key_argument(task)
    return parser


def _pi_loop_gain() -> float:
    """The PI baseline's default loop gain (its class's, not copied)."""
    default = {f.name: f.default for f in dataclasses.fields(PiController)}["loop_gain_s"]
    assert isinstance(default, float)
    return default


def controller_option_types(controller: str) -> dict[str, Any]:
    """Every option ``make_controller(controller, ...)`` takes by name, with its type.

    Routed as :mod:`ecu.control.factory` routes them: the fields of the controller's parts (its
    dataclass-valued fields: model, gate, reference, pid) first, then its own fields. Whole
    parts are left out: a command line cannot give an object.
    """
    cls = CONTROLLERS[controller]
    hints = typing.get_type_hints(cls)
    own: dict[str, Any] = {}
    options: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        kind = hints[f.name]
        if isinstance(kind, type) and dataclasses.is_dataclass(kind):
            part_hints = typing.get_type_hints(kind)
            for part_field in dataclasses.fields(kind):
                if part_field.init:
                    options.setdefault(part_field.name, part_hints[part_field.name])
        else:
            own[f.name] = kind
    for name, kind in own.items():
        options.setdefault(name, kind)  # a part's field of the same name wins, as in routing
    if controller in CALIBRATED:
        options["calibration"] = Literal[tuple(CALIBRATIONS)]  # the factory's own option
    return options


class _FlagCheck:
    """A flag's argparse type, applied to a ``--set`` value of the option it sets."""

    def __init__(self, dest: str, kind: Any) -> None:
        self.dest = dest
        self._kind = kind

    def __call__(self, text: str) -> object:
        return self._kind(text)


def _flag_checks() -> dict[str, _FlagCheck]:
    """make_controller option -> the type check of the flag that sets it (numeric flags)."""
    types_of = {a.dest: a.type for a in build_parser()._actions if callable(a.type)}
    return {
        option: _FlagCheck(dest, types_of[dest])
        for dest, option in _OPTION_FLAGS.items()
        if dest in types_of
    }


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def _unknown_set_option(key: str, controller: str, valid: dict[str, Any]) -> ConfigError:
    hint = f" (use {_flag(key)})" if _OPTION_FLAGS.get(key, key) != key else ""
    return ConfigError(
        f"--set {key}: no such option for controller {controller!r}{hint}; "
        f"its options: {', '.join(sorted(valid))}"
    )


def _parse_option(key: str, text: str, kind: Any) -> Any:
    """``text`` as a value of the option ``key`` of type ``kind`` (a controller field's)."""
    where = f"--set {key}"
    if typing.get_origin(kind) in (typing.Union, types.UnionType):
        members = [k for k in typing.get_args(kind) if k is not type(None)]
        if len(members) < len(typing.get_args(kind)) and text.lower() == "none":
            return None
        if len(members) == 1:
            kind = members[0]
    if kind is bool:
        # Not Python's truthiness: "no", "off" or a typo must not leave the option on.
        if text.lower() in _BOOLEANS:
            return _BOOLEANS[text.lower()]
        *most, last = _BOOLEANS
        accepted = f"{', '.join(most)} or {last}"
        raise ConfigError(f"{where}: expected {accepted} (any case), got {text!r}")
    if typing.get_origin(kind) is Literal:
        choices = [str(c) for c in typing.get_args(kind)]
        if text in choices:
            return text
        raise ConfigError(f"{where}: expected one of {', '.join(choices)}, got {text!r}")
    if kind is int:
        try:
            return int(text)
        except ValueError:
            raise ConfigError(f"{where}: expected an integer, got {text!r}") from None
    if kind is float:
        try:
            value = float(text)
        except ValueError:
            raise ConfigError(f"{where}: expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {text!r}")
        return value
    if kind is str:
        return text
    raise ConfigError(f"{where}: cannot be set from the command line")


def controller_options(args: argparse.Namespace) -> dict[str, Any]:
    """The ``make_controller`` options the flags give (only those given), typed and checked
    against the options of ``--controller``.

    Raises
    ------
    ConfigError
        A flag or ``--set`` option the controller does not have, or a ``--set`` value that is
        not of the option's type.
    """
    controller = args.controller
    valid = controller_option_types(controller)
    options: dict[str, Any] = {}
    for dest, option in _OPTION_FLAGS.items():
        value = getattr(args, dest)
        if value is None:
            continue
        if option not in valid:
            users = [
                name for name in sorted(CONTROLLERS) if option in controller_option_types(name)
            ]
            raise ConfigError(
                f"{_flag(dest)} applies to controller {', '.join(users)}, not {controller!r}"
            )
        options[option] = value
    for item in args.set:
        key, sep, value = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key:
            raise ConfigError(f"--set wants KEY=VALUE, got {item!r}")
        if key not in valid:
            raise _unknown_set_option(key, controller, valid)
        options[key] = _parse_option(key, value.strip(), valid[key])
        check = _flag_checks().get(key)
        if check is not None and isinstance(options[key], (int, float, str)):
            # An option that has its own flag gets the flag's range check too: --set mu0=0 is
            # as wrong as --mu0 0.
            try:
                check(value.strip())
            except argparse.ArgumentTypeError as exc:
                raise ConfigError(f"--set {key}: {exc} (as {_flag(check.dest)})") from None
    return options


def _ms_to_ns(value: float | None) -> int | None:
    return None if value is None else round(value * _MS)


def ecu_config(args: argparse.Namespace) -> EcuConfig:
    """The :class:`EcuConfig` the flags describe.

    Raises
    ------
    ConfigError
        Inconsistent task flags.
    """
    if args.period_ms is not None and args.trigger != "time":
        raise ConfigError("--period-ms sets the time trigger's period: add --trigger time")
    if args.phase_ms != 0.0 and args.trigger != "time":
        raise ConfigError("--phase-ms sets the time trigger's phase: add --trigger time")
    if args.step_dt != "receive" and args.trigger != "event":
        raise ConfigError("--step-dt sets the event trigger's step dt, not the time trigger's")
    if args.poll_window_us is not None and args.trigger != "event":
        raise ConfigError(
            "--poll-window-us polls around the event trigger's expected WHEEL_SPEED; the time "
            "trigger expects none"
        )
    return EcuConfig(
        controller=args.controller,
        controller_options=controller_options(args),
        trigger=args.trigger,
        period_ns=_ms_to_ns(args.period_ms),
        phase_ns=round(args.phase_ms * _MS),
        wheel_speed_period_ns=_ms_to_ns(args.wheel_speed_period_ms),
        timeout_factor=args.timeout_factor,
        recovery_frames=args.recovery_frames,
        vehicle_speed=args.vehicle_speed,
        step_dt=args.step_dt,
    )


def usage_problem(args: argparse.Namespace) -> str | None:
    """``brake-ecu``'s check (:func:`vbus.cli_common.parse_checked`): the usage error of flags
    the ECU cannot be configured with, None if there is none. The configuration and the
    controller are built from the flags alone (:func:`ecu_config`, ``make_controller``), so
    their refusals are the messages: a task flag of the other trigger, an option the controller
    does not have, a ``--set`` value not of its option's type or out of its range."""
    return refused_by(lambda: _controller(ecu_config(args)))


def _controller(config: EcuConfig) -> object:
    return make_controller(config.controller, **dict(config.controller_options))


def _body(args: argparse.Namespace, stop: StopRequest) -> int:
    codec = load_codec(args.dbc)
    config = ecu_config(args)
    check_output_paths(args)
    duration = args.duration_s
    window = args.poll_window_us
    with secoc_from_args(args, codec, PROG, ["BRAKE_PRESSURE_CMD"], ["BRAKE_DEMAND"]) as secoc:
        node = EcuNode(config, codec=codec, secoc=None if secoc is None else secoc[0])
        monitor = EcuMonitor(node, codec)
        stats = host_node(
            monitor,
            args,
            stop,
            secoc,
            prog=PROG,
            max_duration_ns=None if duration is None else round(duration * _S),
            poll_window_ns=None if window is None else round(window * 1_000),
            on_runner=monitor.read_echoes_of,
        )
    say(monitor.summary())
    failed = failed_run_exit(stats, args, PROG)
    if failed is not None:
        return failed
    stopped = stopped_run_exit(stats, stop)
    # Without --duration-s the ECU runs until it is stopped: a stop signal is the end asked for.
    return 0 if stopped is None or duration is None else stopped


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``brake-ecu``; returns the exit code (module docstring)."""
    return run_command(build_parser(), _body, argv, check=usage_problem)
