"""``brake-ecu`` (also ``python -m ecu``): the ABS ECU as a process on a python-can bus.

Hosts :class:`ecu.node.EcuNode` with :class:`vbus.wall.WallRunner` until SIGINT or SIGTERM (or
``--duration-s``), then closes the log and prints a summary on stderr: the runner's tick
lateness and frame counts, the ECU's state changes, fault entries and rejected frames. Each
state change is also printed as it happens, so an engineer watching the terminal sees the ECU
fall into FAULT when the plant goes away and recover when it comes back.

Exit code 0 on a clean stop; 1 with one ``error: ...`` line for a bad configuration (unknown
controller option, unreadable DBC, a bus that cannot be opened, ...).
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from collections.abc import Sequence
from typing import Any

from dbc.frame import Frame
from ecu.control.factory import CONTROLLERS
from ecu.control.pid import LeadLagPid
from ecu.node import EcuConfig, EcuNode
from ecu.reference import ReferenceModel
from ecu.status import EcuState
from tools.cli_args import (
    finite_float,
    non_negative_float,
    open_unit_float,
    positive_float,
    positive_int,
)
from tools.plant_cli import ConfigError, load_codec
from vbus.cli_common import (
    StopRequest,
    add_bus_arguments,
    add_scheduling_arguments,
    apply_scheduling_from_args,
    check_output_paths,
    run_cli,
    run_node,
    warn_in_process_bus,
)

PROG = "brake-ecu"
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
}


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``brake-ecu`` (pure: builds the parser, parses nothing)."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="The ABS ECU as a CAN node: receives WHEEL_SPEED and BRAKE_DEMAND, sends "
        "BRAKE_PRESSURE_CMD and ECU_STATUS, runs until SIGINT/SIGTERM.",
    )
    add_bus_arguments(parser)
    add_scheduling_arguments(parser)
    ctl = parser.add_argument_group("controller")
    ctl.add_argument(
        "--controller",
        choices=sorted(CONTROLLERS),
        default="fblpid",
        help="slip controller: fbl, fblpid (the paper's hybrid), pi, rule, none (fblpid)",
    )
    ctl.add_argument(
        "--kappa", type=non_negative_float, help="FBL error gain κ [1/s] (fbl, fblpid; 50)"
    )
    ctl.add_argument(
        "--structure",
        choices=("torque", "virtual", "both"),
        help="FBL+PID combination, Figure 3 (a) torque, (b) virtual, (c) both (torque)",
    )
    ctl.add_argument(
        "--anti-windup",
        choices=("none", "clamping", "back_calculation"),
        help="FBL+PID integrator anti-windup (none)",
    )
    ctl.add_argument(
        "--friction",
        choices=("nominal", "estimated"),
        help="friction the FBL uses: the nominal model's, or estimated from deceleration",
    )
    ctl.add_argument("--mu0", type=positive_float, help="nominal model's peak friction μ0 (0.85)")
    ctl.add_argument(
        "--lambda0", type=open_unit_float, help="nominal model's optimal slip λ0 (0.2)"
    )
    ctl.add_argument(
        "--slip-model",
        choices=("corrected", "printed"),
        help="slip dynamics the FBL is built on: corrected, or eq. (12) as printed",
    )
    # The defaults shown are the classes' own (Table 1, eq. 24), read from them, not copied.
    ref, pid = ReferenceModel(), LeadLagPid()
    ctl.add_argument(
        "--command-slip",
        type=float,
        help=f"reference slip λ* (reference model; default {ref.command_slip:g})",
    )
    ctl.add_argument("--kp", type=finite_float, help=f"PID gain of fblpid (default {pid.kp:g})")
    ctl.add_argument(
        "--ti-s",
        type=positive_float,
        help=f"PID integral time of fblpid [s] (default {pid.ti_s:g})",
    )
    ctl.add_argument(
        "--td-s",
        type=positive_float,
        help=f"PID derivative time of fblpid [s] (default {pid.td_s:g})",
    )
    ctl.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        help="any other make_controller option (repeatable), e.g. --set cap_to_driver=false",
    )
    task = parser.add_argument_group("task and wire")
    task.add_argument(
        "--trigger",
        choices=("event", "time"),
        default="event",
        help="event: one step per WHEEL_SPEED; time: steps at --period-ms (event)",
    )
    task.add_argument(
        "--period-ms", type=positive_float, help="time-triggered control period (10 ms)"
    )
    task.add_argument(
        "--phase-ms", type=non_negative_float, default=0.0, help="time-triggered phase (0)"
    )
    task.add_argument(
        "--wheel-speed-period-ms",
        type=positive_float,
        help="expected WHEEL_SPEED period for supervision, as the plant's flag (10 ms)",
    )
    task.add_argument(
        "--timeout-factor",
        type=positive_int,
        default=4,
        help="receive timeout in periods of each message (4); raise it on a host that stalls",
    )
    task.add_argument(
        "--recovery-frames",
        type=positive_int,
        default=5,
        help="consecutive good frames that end a FAULT (5)",
    )
    task.add_argument(
        "--duration-s",
        type=positive_float,
        help="stop cleanly after this many seconds (default: never)",
    )
    task.add_argument("--dbc", metavar="FILE", help="a DBC to use instead of the shipped one")
    task.add_argument(
        "--poll-window-us",
        type=non_negative_float,
        help="poll the bus without sleeping this long either side of each expected WHEEL_SPEED "
        "(event trigger; 0 disables; default 300 µs, README)",
    )
    return parser


def _parse_value(text: str) -> Any:
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            continue
    return text


def controller_options(args: argparse.Namespace) -> dict[str, Any]:
    """The ``make_controller`` options the flags give (only those given)."""
    options: dict[str, Any] = {
        option: getattr(args, dest)
        for dest, option in _OPTION_FLAGS.items()
        if getattr(args, dest) is not None
    }
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set wants KEY=VALUE, got {item!r}")
        options[key.strip().replace("-", "_")] = _parse_value(value.strip())
    return options


def _ms_to_ns(value: float | None, flag: str, low: float = 0.0) -> int | None:
    if value is None:
        return None
    if not (value == value and low < value < 1e6):  # NaN fails value == value
        raise ConfigError(f"{flag} must be a positive number of ms")
    return round(value * _MS)


def ecu_config(args: argparse.Namespace) -> EcuConfig:
    """The :class:`EcuConfig` the flags describe.

    Raises
    ------
    ConfigError
        Inconsistent task flags.
    """
    if args.period_ms is not None and args.trigger != "time":
        raise ConfigError("--period-ms sets the time trigger's period: add --trigger time")
    if not (args.phase_ms == args.phase_ms and args.phase_ms >= 0.0):
        raise ConfigError("--phase-ms must be >= 0")
    return EcuConfig(
        controller=args.controller,
        controller_options=controller_options(args),
        trigger=args.trigger,
        period_ns=_ms_to_ns(args.period_ms, "--period-ms"),
        phase_ns=round(args.phase_ms * _MS),
        wheel_speed_period_ns=_ms_to_ns(args.wheel_speed_period_ms, "--wheel-speed-period-ms"),
        timeout_factor=args.timeout_factor,
        recovery_frames=args.recovery_frames,
    )


class EcuMonitor:
    """An :class:`EcuNode` with its state changes watched (the Node protocol of ``vbus``).

    Parameters
    ----------
    node
        The hosted ECU.
    command_id
        Arbitration id of ``BRAKE_PRESSURE_CMD`` (to count commands apart from status).
    echo
        Print each state change on stderr as it happens.
    """

    def __init__(self, node: EcuNode, command_id: int, *, echo: bool = True) -> None:
        self.node = node
        self._echo = echo
        self._last = node.state
        self.transitions: Counter[tuple[str, str]] = Counter()
        self.fault_entries = 0
        self.commands = 0
        self.status_frames = 0
        self._cmd_id = command_id

    def next_deadline_ns(self) -> int | None:
        """The ECU's next deadline."""
        return self.node.next_deadline_ns()

    def expected_frame_ns(self) -> int | None:
        """When the ECU expects its next ``WHEEL_SPEED`` (the runner's poll window)."""
        return self.node.expected_frame_ns()

    def settle(self) -> None:
        """The ECU's deferred work, once its answer is on the bus (``EcuNode.settle``)."""
        self.node.settle()

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Tick the ECU and watch its state."""
        return self._watch(self.node.on_tick(now_ns), now_ns)

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Give the ECU a frame and watch its state."""
        return self._watch(self.node.on_frame(frame, now_ns), now_ns)

    def _watch(self, frames: list[Frame], now_ns: int) -> list[Frame]:
        for frame in frames:
            if frame.arbitration_id == self._cmd_id:
                self.commands += 1
            else:
                self.status_frames += 1
        state = self.node.state
        if state is not self._last:
            self.transitions[(self._last.name, state.name)] += 1
            if state is EcuState.FAULT:
                self.fault_entries += 1
            if self._echo:
                faults = ",".join(sorted(self.node.faults(now_ns))) or "-"
                print(
                    f"{PROG}: {now_ns / 1e9:9.3f} s {self._last.name} -> {state.name} "
                    f"(faults {faults})",
                    file=sys.stderr,
                    flush=True,
                )
            self._last = state
        return frames

    def summary(self) -> str:
        """One line for humans: state, fault entries, rejected frames by reason."""
        rejected = {r.value: n for r, n in self.node.rejected.items() if n}
        return (
            f"{PROG}: state {self.node.state.name}, fault entries {self.fault_entries}, "
            f"commands {self.commands}, status frames {self.status_frames}, "
            f"rejected {sum(rejected.values())} {rejected or ''}".rstrip()
        )


def _body(args: argparse.Namespace, stop: StopRequest) -> int:
    codec = load_codec(args.dbc)
    config = ecu_config(args)
    monitor = EcuMonitor(EcuNode(config, codec=codec), codec.frame_id("BRAKE_PRESSURE_CMD"))
    duration = args.duration_s
    if duration is not None and not (duration == duration and duration > 0.0):
        raise ConfigError("--duration-s must be positive")
    check_output_paths(args)
    window = args.poll_window_us
    if window is not None and not (window == window and 0.0 <= window <= 1e6):
        raise ConfigError("--poll-window-us must be between 0 and 1e6")
    apply_scheduling_from_args(args, PROG)
    warn_in_process_bus(args, PROG)
    run_node(
        monitor,
        args,
        stop,
        max_duration_ns=None if duration is None else round(duration * _S),
        poll_window_ns=None if window is None else round(window * 1_000),
    )
    print(monitor.summary(), file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``brake-ecu``; returns the exit code (module docstring)."""
    args = build_parser().parse_args(None if argv is None else list(argv))
    return run_cli(lambda stop: _body(args, stop), debug=args.debug, prog=PROG)
