"""What the command-line tools share: bus flags, one-line errors, graceful stop on signals.

A tool's ``main`` looks like::

    def main(argv: Sequence[str] | None = None) -> int:
        return run_command(build_parser(), body, argv)  # build_parser() calls add_bus_arguments()

and ``body(args, stop)`` hosts its node with :func:`run_node`, which stops cleanly on SIGINT,
SIGTERM, SIGHUP or SIGQUIT (:data:`STOP_SIGNALS`), and ends with :func:`failed_run_exit`, then
:func:`stopped_run_exit`.

Exit codes, every tool alike: 0 for a run that did what it was asked; 1 with one ``error:``
line for an error (a configuration file, key or DBC that cannot work, a bus gone, a log or
results that could not be written, an exception), also when a stop signal came as well; a run
that a stop signal ended, what it had saved (logs closed whole, results written), 128 + that
signal (:func:`interrupted_exit_code`: 130 SIGINT, 143 SIGTERM), as a second signal during the
wind-down is 128 + that one; 2 with argparse's usage for a problem the command line alone
decides, a flag's value or flags that do not go together (:func:`parse_checked`), before
anything runs or is written. A tool may have codes of its own besides (brake-plant's 3, a stop
that timed out; brake-jitter's 1, a case failed; brake-ecu's 0 for a signal when it runs until
stopped, the end asked for).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import re
import signal
import sys
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from types import FrameType

import can

from vbus.busconfig import BusConfigError, open_bus, resolve_bus_settings
from vbus.clock import MonotonicClock, monotonic_s
from vbus.errors import VbusError
from vbus.log import check_log_path, check_output_file, log_suffix_problem
from vbus.node import Node
from vbus.scheduling import ProcessScheduling, apply_scheduling, cpu_list, rt_priority
from vbus.secoc_store import state_path
from vbus.wall import BUS_GONE, ERROR, STOPPED, WallRunner, WallStats

log = logging.getLogger(__name__)

_PLAIN_CHANNEL = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def say(line: str) -> None:
    """Write one line on stderr in one ``write`` and flush it. ``print`` writes the text and
    the newline separately, so on an unbuffered stderr (``python -u``) shared with another
    process, that process's line could land between them (``...messagefinished: ...``); one
    write of at most ``PIPE_BUF`` bytes to a pipe is never interleaved."""
    sys.stderr.write(line + "\n")
    sys.stderr.flush()


def add_bus_flags(
    parser: argparse.ArgumentParser,
    title: str = "CAN bus (unset: python-can's config file and CAN_* vars)",
) -> None:
    """Add the bus flags ``-i -c -b --bus-config`` in a group called ``title``.

    Every flag defaults to None, so the configuration fills in what is not given, in the
    precedence of :func:`vbus.busconfig.resolve_bus_settings`.
    """
    group = parser.add_argument_group(title)
    group.add_argument("-i", "--interface", help="python-can interface: socketcan, pcan, ...")
    group.add_argument("-c", "--channel", help="channel: vcan0, PCAN_USBBUS1, 239.74.163.2, ...")
    group.add_argument("-b", "--bitrate", type=int, help="bit rate in bit/s, e.g. 500000")
    group.add_argument("--bus-config", metavar="FILE", help="a python-can configuration file")


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the shared flags: :func:`add_bus_flags`, ``--log``, then :func:`add_debug_argument`."""
    add_bus_flags(parser)
    parser.add_argument(
        "--log",
        metavar="FILE",
        type=log_file,
        help="log every frame; format by suffix: .log (candump -L), .asc or .blf (others refused)",
    )
    add_debug_argument(parser)


def log_file(value: str) -> str:
    """``--log``'s argparse type: a path whose suffix names a log format (a usage error
    otherwise, before anything runs); its directory is checked with the other outputs'
    (:func:`check_output_paths`)."""
    problem = log_suffix_problem(value)
    if problem is not None:
        raise argparse.ArgumentTypeError(f"{value}: {problem}")
    return value


def add_debug_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--debug`` (every tool's): DEBUG logging, and the traceback of an error besides its
    one line (:func:`run_cli`'s ``debug``)."""
    parser.add_argument("--debug", action="store_true", help="debug logging, tracebacks on error")


def add_scheduling_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--cpu`` and ``--rt-priority`` (:mod:`vbus.scheduling`); the tool applies them with
    :func:`apply_scheduling_from_args`."""
    group = parser.add_argument_group("process scheduling (default: the kernel's)")
    group.add_argument(
        "--cpu",
        type=cpu_list,
        metavar="LIST",
        help="pin this process to these CPUs, e.g. 1 or 0,2-3 (as taskset -c)",
    )
    group.add_argument(
        "--rt-priority",
        type=rt_priority,
        metavar="N",
        help="run under SCHED_FIFO at priority N, 1-99 (as chrt -f N); needs root or "
        "CAP_SYS_NICE; give it its own CPU with --cpu on a small host",
    )


def apply_scheduling_from_args(args: argparse.Namespace, prog: str) -> ProcessScheduling:
    """Apply ``--cpu``/``--rt-priority`` if the parser has them and they are set.

    Call it before the run's other messages: a request that cannot be granted raises
    :class:`vbus.scheduling.SchedulingError` (one line); a granted one is said on stderr.
    """
    scheduling = apply_scheduling(getattr(args, "cpu", None), getattr(args, "rt_priority", None))
    if scheduling != ProcessScheduling():
        say(f"{prog}: scheduling: {scheduling.describe()}")
    return scheduling


def open_bus_from_args(args: argparse.Namespace) -> can.BusABC:
    """Open the bus the shared flags describe (raises :class:`vbus.busconfig.BusConfigError`).

    The settings' precedence: :func:`vbus.busconfig.resolve_bus_settings`.
    """
    settings = resolve_bus_settings(
        args.interface, args.channel, args.bitrate, config_file=args.bus_config
    )
    return open_bus(settings)


def log_channel_from_args(args: argparse.Namespace) -> str | None:
    """The channel name to write in logs: ``-c`` if it is a plain name (``can0``), else None.

    A multicast address or a config-file channel would not be a usable candump channel column.
    """
    channel = args.channel
    if isinstance(channel, str) and _PLAIN_CHANNEL.fullmatch(channel):
        return channel
    return None


def interrupted_exit_code(signal_name: str) -> int:
    """The exit code of a run that the stop signal ``signal_name`` ended, what it had saved:
    128 + the signal's number, as a shell reports a process that signal killed (130 SIGINT,
    143 SIGTERM, 129 SIGHUP, 131 SIGQUIT); an error of the run is exit 1 instead."""
    return 128 + signal.Signals[signal_name]


class StopRequest:
    """A stop asked for by a signal (or by code); callbacks run once, at the request."""

    def __init__(self) -> None:
        self.requested = False
        self.signal_name: str | None = None
        #: Set by a second signal (128 + its number): the exit code once the body is done.
        self.exit_code: int | None = None
        self.second_signal_name: str | None = None
        self._callbacks: list[Callable[[], None]] = []

    def on_stop(self, callback: Callable[[], None]) -> Callable[[], None]:
        """Call ``callback`` when a stop is requested (at once if it already was). Returns what
        takes it back: a callback whose object lives shorter than the request (a campaign
        case's runner) is taken back when it ends, else the request keeps every one, and all
        they hold, to the end of the process."""
        self._callbacks.append(callback)
        if self.requested:
            callback()
        return lambda: self._forget(callback)

    def _forget(self, callback: Callable[[], None]) -> None:
        # One list operation: a signal handler's request() runs between two of them.
        with contextlib.suppress(ValueError):
            self._callbacks.remove(callback)

    @property
    def interrupted_exit_code(self) -> int | None:
        """:func:`interrupted_exit_code` of the signal that requested the stop; None: no signal
        did (no stop, or one asked for by code)."""
        name = self.signal_name if self.requested else None
        return None if name is None else interrupted_exit_code(name)

    def request(self, signal_name: str | None = None) -> None:
        """Request the stop; callbacks must be signal-safe (set a flag, nothing more)."""
        if self.requested:
            return
        self.requested = True
        self.signal_name = signal_name
        for callback in self._callbacks:
            callback()


def run_cli(
    main_body: Callable[[StopRequest], int],
    *,
    debug: bool = False,
    prog: str | None = None,
    configure_logging: bool = True,
) -> int:
    """Run a tool's body with graceful SIGINT/SIGTERM/SIGHUP/SIGQUIT and one-line errors.

    The first signal of :data:`STOP_SIGNALS` requests a stop (the body finishes, logs are
    closed, exit code as the body returns: a run the signal ended, what it had saved,
    :attr:`StopRequest.interrupted_exit_code`, 128 + the signal). A second one never cuts the
    body short: the logs and results are still written whole, and the exit code is then
    128 + that signal (the same signal again within :data:`REPEAT_WINDOW_S` is the same request:
    ``timeout`` delivers its SIGTERM twice, to the process and to its group). Only a third
    signal exits at once (a body that does not stop).
    Any exception becomes ``error: <one line>`` on stderr and exit code 1 (with the
    traceback when ``debug``).

    Parameters
    ----------
    main_body
        The tool's work; receives the :class:`StopRequest` and returns the exit code.
    debug
        Traceback on error, DEBUG logging.
    prog
        Prefix for the error line (``prog: error: ...``).
    configure_logging
        Configure the root logger (stderr; WARNING, or DEBUG with ``debug``).

    Returns
    -------
    int
        The exit code.
    """
    if configure_logging:
        logging.basicConfig(
            level=logging.DEBUG if debug else logging.WARNING,
            format="%(name)s: %(levelname)s: %(message)s",
        )
    stop = StopRequest()
    previous = _install_signal_handlers(stop)
    try:
        code = main_body(stop)
    except Exception as exc:
        if debug:
            traceback.print_exc()
        prefix = f"{prog}: " if prog else ""
        message = " ".join(str(exc).split()) or type(exc).__name__
        say(f"{prefix}error: {message}")
        return 1
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    # Only now, with the handlers given back: a signal noted by ours is in ``exit_code``, a
    # later one takes its ordinary course (checked earlier, one noted after the check would be
    # lost).
    if stop.exit_code is not None and code != 1:  # (an error stays exit 1, as an exception's)
        say(
            f"{prog + ': ' if prog else ''}{stop.second_signal_name} after "
            f"{stop.signal_name}: exit {stop.exit_code}"
        )
        return stop.exit_code
    return code


#: A tool's check of its parsed flags: the message of a problem the command line alone decides
#: (flags that do not go together, a value its configuration refuses), or None.
Check = Callable[[argparse.Namespace], str | None]


def parse_checked(
    parser: argparse.ArgumentParser, argv: Sequence[str] | None, check: Check | None = None
) -> argparse.Namespace:
    """``argv`` (None: the process's) parsed by ``parser``, then given to ``check``.

    A flag value the parser refuses, or a problem ``check`` returns, is argparse's usage error:
    the ``usage:`` line, ``PROG: error: MESSAGE`` and exit code 2 (``SystemExit``), before
    anything runs or is written. A problem that needs a file or the DBC is no ``check``'s: the
    tool's body reports it, ``error:`` and exit code 1.
    """
    args = parser.parse_args(None if argv is None else list(argv))
    problem = None if check is None else check(args)
    if problem is not None:
        parser.error(problem)
    return args


def run_command(
    parser: argparse.ArgumentParser,
    body: Callable[[argparse.Namespace, StopRequest], int],
    argv: Sequence[str] | None = None,
    check: Check | None = None,
) -> int:
    """A tool's ``main``: ``argv`` parsed by ``parser`` and checked (:func:`parse_checked`:
    a problem of the command line alone is argparse's usage error, exit code 2), then
    ``body(args, stop)`` run by :func:`run_cli` with ``--debug`` and the parser's ``prog``;
    the exit code is :func:`run_cli`'s.
    """
    args = parse_checked(parser, argv, check)
    return run_cli(lambda stop: body(args, stop), debug=args.debug, prog=parser.prog)


def run_node(
    node: Node,
    args: argparse.Namespace,
    stop: StopRequest,
    *,
    stop_when: Callable[[], bool] | None = None,
    max_duration_ns: int | None = None,
    poll_window_ns: int | None = None,
    prog: str = "",
    on_open: Callable[[], object] | None = None,
    on_runner: Callable[[WallRunner], None] | None = None,
) -> WallStats:
    """Open the bus from the shared flags, host ``node`` until done, close everything.

    Applies ``--cpu``/``--rt-priority`` once the bus is open (:func:`apply_scheduling_from_args`;
    ``prog`` prefixes its line). Prints the run's one-line summary on stderr, also when the run
    raised, a ``SystemExit`` or ``KeyboardInterrupt`` too (``stop_reason``
    :data:`vbus.wall.ERROR`; the exception then propagates). A stop request ends the run
    cleanly.
    ``poll_window_ns``: the runner's expected-arrival poll window (None: its default,
    :data:`vbus.wall.POLL_WINDOW_NS`, none under a real-time policy; 0 disables it).
    ``on_open``: called once the bus is open and the scheduling applied (a tool's notes that
    must not come before a bus error's one line).
    ``on_runner``: called with the runner before it runs (a tool that saves results as it goes
    reads its statistics so far). A bus that is gone ends the run with ``stop_reason``
    :data:`vbus.wall.BUS_GONE` (see :func:`bus_gone_exit`).

    Returns
    -------
    WallStats
        The run's statistics.
    """
    bus = open_bus_from_args(args)
    try:
        # After the bus opened: a bus that cannot be opened is then the one error line, and the
        # process never ran real-time for nothing.
        apply_scheduling_from_args(args, prog or "node")
        if on_open is not None:
            on_open()
        runner = WallRunner(
            node,
            bus,
            MonotonicClock(),
            log_path=args.log,
            stop_when=stop_when,
            max_duration_ns=max_duration_ns,
            log_channel=log_channel_from_args(args),
            poll_window_ns=poll_window_ns,
        )
        stop.on_stop(runner.stop)
        if on_runner is not None:
            on_runner(runner)
        try:
            stats = runner.run()
        except BaseException:
            # The run's figures up to the exception (the frames drained after it among them),
            # before the error line that run_cli makes of it, or before the exit a third stop
            # signal asks for at once; none for a run that never started (a log refused before
            # the loop: the error line alone).
            if runner.stats.stop_reason == ERROR:
                say(runner.stats.summary())
            raise
    finally:
        bus.shutdown()
    say(stats.summary())
    return stats


def bus_gone_exit(stats: WallStats, prog: str) -> int | None:
    """For a run that ended because the bus is gone: its one ``error:`` line on stderr, and
    exit code 1; None for any other end."""
    if stats.stop_reason != BUS_GONE:
        return None
    say(f"{prog}: error: bus gone: {stats.stop_detail}")
    return 1


def log_failed_exit(stats: WallStats, args: argparse.Namespace, prog: str) -> int | None:
    """For a run whose ``--log`` failed (:data:`vbus.wall.LOG_ERRORS`; the node ran on): its
    one ``error:`` line on stderr, and exit code 1; None if the log was written whole."""
    if not stats.log_error:
        return None
    say(
        f"{prog}: error: --log {args.log}: {stats.log_error}; the run went on, "
        f"{stats.log_unwritten} records not written"
    )
    return 1


def stopped_run_exit(stats: WallStats, stop: StopRequest) -> int | None:
    """For a node's run that a stop signal ended (``stop_reason`` :data:`vbus.wall.STOPPED`),
    :attr:`StopRequest.interrupted_exit_code` (130 SIGINT, 143 SIGTERM); None for any other
    end, a stop asked for by code included."""
    return stop.interrupted_exit_code if stats.stop_reason == STOPPED else None


def failed_run_exit(stats: WallStats, args: argparse.Namespace, prog: str) -> int | None:
    """For a node's run that failed, :func:`bus_gone_exit`'s error line and exit code, else
    :func:`log_failed_exit`'s (a run whose log failed before its bus went is reported by the
    bus, which ended it); None for a run that did neither."""
    gone = bus_gone_exit(stats, prog)
    return gone if gone is not None else log_failed_exit(stats, args, prog)


#: A second signal this soon after the first, of the same kind, is the same request delivered
#: twice, not an impatient user: ``timeout`` sends SIGTERM to its child and then to the child's
#: process group, and ``kill PID; kill -- -PGID`` does the same.
REPEAT_WINDOW_S = 0.5

#: The signals that end a run cleanly (SIGHUP: the terminal went away; SIGQUIT: Ctrl-\\).
STOP_SIGNALS = tuple(
    getattr(signal, name)
    for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
    if hasattr(signal, name)
)


class StopSignalError(BaseException):
    """A stop signal raised where the main thread was (:func:`stop_signals_raise`); the
    message is ``stopped by <signal>``. A ``BaseException``, as ``KeyboardInterrupt``: the
    ``except Exception`` of the code it interrupts must not take it for that code's error."""

    def __init__(self, signum: int) -> None:
        self.signal_name = signal.Signals(signum).name
        #: The exit code of the run it ends (:func:`interrupted_exit_code`).
        self.exit_code = interrupted_exit_code(self.signal_name)
        super().__init__(f"stopped by {self.signal_name}")


@contextlib.contextmanager
def stop_signals_raise() -> Iterator[None]:
    """Inside, the first stop signal (:data:`STOP_SIGNALS`) raises :class:`StopSignalError`
    where the main thread is, as Ctrl-C's ``KeyboardInterrupt`` does, for SIGTERM, SIGHUP and
    SIGQUIT too: for a body with no point at which to look for a :class:`StopRequest` (a
    benchmark's loop, a subprocess waited for). Its ``with`` and ``finally`` blocks run as it
    unwinds (``subprocess.run`` kills its child, a temporary directory is removed), which a
    SIGTERM's default action would skip, leaving children running; the signals after the
    first are ignored meanwhile. A forked child that inherited the handler gets the signal's
    previous action. The handlers are given back on leaving."""
    previous: dict[int, signal.Handlers | int | None] = {}
    if threading.current_thread() is not threading.main_thread():
        yield  # signal.signal only works in the main thread (e.g. in tests)
        return
    owner = os.getpid()
    raised: list[int] = []

    def handle(signum: int, _frame: FrameType | None) -> None:
        if os.getpid() != owner:
            signal.signal(signum, previous.get(signum) or signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        if not raised:
            raised.append(signum)
            raise StopSignalError(signum)

    for signum in STOP_SIGNALS:
        previous[signum] = signal.getsignal(signum)  # type: ignore[assignment]
        signal.signal(signum, handle)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _install_signal_handlers(
    stop: StopRequest, clock: Callable[[], float] = monotonic_s
) -> dict[int, signal.Handlers | int | None]:
    previous: dict[int, signal.Handlers | int | None] = {}
    if threading.current_thread() is not threading.main_thread():
        return previous  # signal.signal only works in the main thread (e.g. in tests)
    # Every stop signal received, (signal, when), in arrival order. CPython runs a signal's
    # handler inside another's when it arrives while that one runs (``kill -QUIT; kill -TERM``
    # back to back), so the handler decides nothing from state it read before: it records its
    # signal in one step (a list append) and then acts on the whole record, which a nested
    # handler has completed. Each step below is idempotent, so the outer handler repeating
    # them after a nested one is harmless.
    received: list[tuple[int, float]] = []
    owner = os.getpid()

    def handle(signum: int, _frame: FrameType | None) -> None:
        if os.getpid() != owner:
            # A forked child (a worker pool) inherited this handler: the signal does to it
            # what it would have done without us.
            signal.signal(signum, previous.get(signum) or signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        received.append((signum, clock()))
        requests = _distinct_requests(received)
        stop.request(signal.Signals(requests[0]).name)
        if len(requests) > 1 and stop.exit_code is None:
            # Never cut the body short: it is stopping and writes its logs and results.
            stop.second_signal_name = signal.Signals(requests[1]).name
            stop.exit_code = 128 + requests[1]
        if len(requests) > 2:
            raise SystemExit(128 + requests[2])  # a third signal: the body does not stop

    for signum in STOP_SIGNALS:
        previous[signum] = signal.getsignal(signum)  # type: ignore[assignment]
        signal.signal(signum, handle)
    return previous


def _distinct_requests(received: list[tuple[int, float]]) -> list[int]:
    """The signals of ``received`` that are requests of their own: all but a repeat of the
    first signal within :data:`REPEAT_WINDOW_S` of it (the same request delivered twice)."""
    first_signum, first_s = received[0]
    return [first_signum] + [
        signum
        for signum, when_s in received[1:]
        if not (signum == first_signum and when_s - first_s < REPEAT_WINDOW_S)
    ]


# ------------------------------------------------------------------ checks before the bus opens
#: python-can interfaces that connect buses of one process only (two processes never meet on
#: them).
IN_PROCESS_INTERFACES = frozenset({"virtual"})


def configured_interface(args: argparse.Namespace) -> str | None:
    """The interface the bus flags select: ``-i``, else ``--bus-config``, ``CAN_*`` vars and
    python-can's files, as :func:`open_bus_from_args` resolves them (None when that cannot be
    told before opening the bus, which then reports the problem, and nothing else)."""
    try:
        settings = resolve_bus_settings(
            args.interface or None,
            getattr(args, "channel", None),
            getattr(args, "bitrate", None),
            config_file=getattr(args, "bus_config", None),
        )
    except BusConfigError:  # an unknown or missing interface: opening says so in one line
        return None
    return settings.interface


def warn_in_process_bus(args: argparse.Namespace, prog: str) -> None:
    """One line on stderr when the bus is ``virtual``: no other process sees its frames."""
    interface = configured_interface(args)
    if interface in IN_PROCESS_INTERFACES:
        say(
            f"{prog}: warning: interface {interface!r} does not cross processes: nothing "
            "outside this process will see the frames (use udp_multicast or socketcan)"
        )


#: The input-file options an output must not overwrite: (flag, ``args`` dest).
INPUT_FILE_OPTIONS = (
    ("--secoc-key", "secoc_key"),
    ("--dbc", "dbc"),
    ("--bus-config", "bus_config"),
    ("--criteria", "criteria"),
    ("--config", "config"),
)


def check_output_paths(args: argparse.Namespace, *files: str) -> None:
    """Before anything runs: ``--log`` has a supported suffix, every output's directory
    exists writable (``files``: the dests of further output-file options, e.g. ``results``),
    and no output is the file of another output, of an input (:data:`INPUT_FILE_OPTIONS`) or
    the SecOC key's freshness state and locks: writing it would destroy that file (``--results
    KEY`` replaced the key with the results) or the other output (``--results`` the log).

    Raises
    ------
    vbus.errors.VbusError
        ``"--results /nonexistent/x.json: directory does not exist"``, ``"--results k.key: the
        same file as --secoc-key k.key, which it would overwrite"`` and the like.
    """
    outputs: list[tuple[str, str]] = []
    if args.log is not None:
        check_log_path(args.log, "--log")
        outputs.append(("--log", os.fspath(args.log)))
    for dest in files:
        value = getattr(args, dest)
        if value is not None:
            # A results file replaces what is at its path: no device or FIFO may be there.
            check_output_file(value, "--" + dest.replace("_", "-"), replaced=True)
            outputs.append(("--" + dest.replace("_", "-"), os.fspath(value)))
    check_no_overwrite(args, outputs)


def check_no_overwrite(args: argparse.Namespace, outputs: list[tuple[str, str]]) -> None:
    """No output of ``outputs`` ((flag, path), in order) is the file of an earlier one, of an
    input (:data:`INPUT_FILE_OPTIONS` in ``args``) or the SecOC key's freshness state and
    locks (:func:`check_output_paths`).

    Raises
    ------
    vbus.errors.VbusError
        Naming the output and the file it would overwrite.
    """
    inputs = [
        (flag, os.fspath(path))
        for flag, dest in INPUT_FILE_OPTIONS
        if (path := getattr(args, dest, None)) is not None
    ]
    key = getattr(args, "secoc_key", None)
    state = None if key is None else os.path.realpath(state_path(key))
    for index, (flag, path) in enumerate(outputs):
        for other_flag, other in outputs[:index] + inputs:
            if _same_file(path, other):
                raise VbusError(
                    f"{flag} {path}: the same file as {other_flag} {other}, which it would "
                    "overwrite"
                )
        real = os.path.realpath(path)
        if state is not None and (real == state or real.startswith(state + ".")):
            raise VbusError(
                f"{flag} {path}: the freshness state of --secoc-key {key} (or one of its "
                "locks), which it would overwrite"
            )


def _same_file(a: str, b: str) -> bool:
    """Whether paths ``a`` and ``b`` name one file: the same path once symlinks are resolved,
    or (both existing) the same inode, a hard link."""
    try:
        if os.path.samefile(a, b):
            return True
    except OSError:
        pass  # one of them does not exist (yet)
    return os.path.realpath(a) == os.path.realpath(b)
