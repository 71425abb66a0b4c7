"""`brake-jitter`: the timing-jitter test suite, run against an ECU.

Braking scenarios (roads × speeds) under a grid (period × jitter on a base perturbation, plus
each content fault at the base timing) or a seeded random sample of the specified envelope; each
case is judged by the criteria of :mod:`tools.campaign.criteria` (defaults, or ``--criteria
FILE``). Targets:

- ``--target sim`` (default): our ECU node in this process, simulated time, deterministic;
  cases spread over ``--workers`` processes or a Dask cluster (``--dask ADDRESS``), with the
  same results for the same seeds.
- ``--target bus``: any ECU on a python-can bus (``-i -c -b``), wall clock: our plant drives it,
  injecting the perturbations on the sending side (background load is not injected there).
  That ECU's controller is not ours to know: its cases are named ``bus_...`` and their
  scenarios in ``results.json`` have ``controller`` and ``friction`` null. Each case's stop
  starts once the ECU is ready, after a standstill with the pedal released (``--pause-s``,
  ``--wait-ecu-s``: :class:`tools.campaign.bus.BusCase`). A case whose bus went
  away (every receive failed for 2 s) or whose log could not be written fails, its row saying
  why (``wall.stop_reason``, ``wall.log_error``), with one ``error:`` line each, as brake-ecu
  and brake-plant report them; a bus that is gone ends the campaign (``"stopped_by": "bus
  gone"``).

Output: a summary table on stdout, ``DIR/results.json`` with every case (also saved as cases
finish: :mod:`tools.jitter.output`), ``DIR/passmap.png`` (period × jitter per scenario) with
``--out DIR``; with ``--log FILE.SUF`` one frame log per case on either target,
``FILE-<index>-<case>.SUF`` (format by the suffix: .log, .asc, .blf); exit code 0 iff every
judged case passed and one was (``--attacks``: the E2E-only cases and those on ``WHEEL_SPEED``
are not judged, so ``--attacks forge-wheel`` alone is exit 1); flags that do not go together
are argparse's usage error, exit code 2, before anything runs (:func:`usage_problem`).
``--log`` and ``--out`` are checked before the first case; an ``--out`` another run is
writing into (:func:`tools.common.output.claimed_output_dir`) is refused then.
A SIGINT, SIGTERM, SIGHUP or SIGQUIT stops the campaign, sent to brake-jitter or to its whole
process group (Ctrl-C, a closed terminal): the finished cases are reported (the table, then
how many cases were not run: on the bus target the case the signal interrupted among them,
never judged), exit code 128 + the signal (130 SIGINT, 143 SIGTERM; ``vbus.cli_common``), unless
an error ended it too (exit 1); local workers ignore all but SIGTERM, and the parent ends them
with SIGKILL. A local worker that dies (the OOM killer, a ``kill``) costs no case: the case it
ran runs again on a new worker, the others run on; a case whose workers keep dying ends the
campaign with an ``error:`` line, the finished cases reported and written (``"stopped_by":
"worker lost"``), exit code 1. So does any other exception once the campaign has started (a
case that raises, on either target; a bus that will not open; a lost Dask scheduler): one
``error:`` line, the finished cases reported and written with ``"stopped_by": "error"`` and
the message in ``"error"``, never left saying ``"running"``; when no case finished, nothing is
written, and what an earlier campaign left in ``--out`` stays as it was.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
import traceback
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import cast

from ecu.control.factory import CONTROLLERS
from plant.hydraulics import AUTHORITIES
from plant.instruments import HYDRAULICS, VEHICLE_SPEED_SOURCES, WHEEL_SENSORS
from tools.campaign import attacks as attack_suite
from tools.campaign import bus as bus_campaign
from tools.campaign import replicas as case_replicas
from tools.campaign import runner as jitter_campaign
from tools.campaign.attacks import ATTACK_KINDS, AttackCase, attack_cases
from tools.campaign.cases import (
    DEFAULT_FAULTS,
    MAX_SAMPLE_CASES,
    Case,
    Envelope,
    Perturbation,
    grid,
    sample,
    unique_keys,
    with_secoc,
)
from tools.campaign.criteria import Criteria, load_criteria
from tools.campaign.inject import FAULT_KINDS, FaultKind
from tools.campaign.records import AttackRow, JitterRow
from tools.common.cli_args import (
    actuator_unused,
    add_actuator_argument,
    int_range,
    non_negative_float,
    non_negative_seconds,
    positive_int,
    positive_seconds,
    probability,
    refused_by,
)
from tools.common.output import claimed_output_dir
from tools.common.presets import ACTUATOR_TAU
from tools.common.progress import Progress
from tools.common.stop import Stop
from tools.jitter.flags import (
    JITTER_LIST,
    PERIOD_LIST,
    ROAD_LIST,
    SPEED_LIST,
    at_least_one,
    attack_kinds,
    check_flags,
    load_share,
    names,
)
from tools.jitter.logs import CampaignLogs
from tools.jitter.output import ResultsFile
from tools.jitter.records import ERROR, WORKER_LOST
from tools.jitter.report import pass_map, summary
from vbus.cli_common import StopRequest, add_bus_arguments, check_no_overwrite, run_command
from vbus.errors import VbusError, one_line
from vbus.log import check_log_path, check_output_dir, check_output_file
from vbus.secoc_store import add_secoc_key_argument

LOG = logging.getLogger(__name__)

# The grid's defaults, shown by --help as they are.
DEFAULT_ROADS = ("dry", "icy", "dry-ice")
DEFAULT_SPEEDS_KMH = (50.0, 80.0)
DEFAULT_PERIODS_MS = (5.0, 10.0, 20.0)
DEFAULT_JITTERS_MS = (0.0, 1.0, 2.0)
ATTACK_ROADS = ("dry",)
ATTACK_SPEEDS_KMH = (80.0,)
_OUR_ECU = Stop()  # the controller and friction of our ECU unless told otherwise


def _listed(values: Sequence[object]) -> str:
    """``values`` as the command line takes them: ``5,10,20``; ``''`` for none."""
    text = ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in values)
    return text or "''"


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``brake-jitter`` (pure)."""
    p = argparse.ArgumentParser(prog="brake-jitter", description=__doc__.split("\n\n")[0])
    p.add_argument("--target", choices=("sim", "bus"), default="sim", help="default: sim")
    p.add_argument("--roads", type=ROAD_LIST,
                   help=f"default: {_listed(DEFAULT_ROADS)} (--attacks: "
                        f"{_listed(ATTACK_ROADS)})")  # fmt: skip
    p.add_argument("--speeds", type=SPEED_LIST,
                   help=f"km/h, default: {_listed(DEFAULT_SPEEDS_KMH)} (--attacks: "
                        f"{_listed(ATTACK_SPEEDS_KMH)})")  # fmt: skip
    add_actuator_argument(
        p,
        ["fast", "table2"],
        "fast",
        "brake actuator of --hydraulics lag: fast (τ = 0.03 s, default) or table2 (τ = 0.3 s, "
        "the paper's)",
    )
    p.add_argument(
        "--hydraulics-authority",
        choices=AUTHORITIES,
        default="conventional",
        help="the plant's hydraulics: conventional (default: the wheel pressure never exceeds "
        "the driver's) or brake-by-wire (the ECU's command even above it)",
    )
    p.add_argument(
        "--wheel-sensor",
        choices=WHEEL_SENSORS,
        default="ideal",
        help="the plant's wheel-speed sensor: ideal (default) or tone-wheel (edge timing)",
    )
    p.add_argument(
        "--vehicle-speed",
        choices=VEHICLE_SPEED_SOURCES,
        default="measured",
        help="measured (default: the ECU is told the true speed) or estimated (the plant sends "
        "an accelerometer, our ECU estimates the speed; an ECU on the bus must do the same)",
    )
    p.add_argument(
        "--hydraulics",
        choices=HYDRAULICS,
        default="lag",
        help="the plant's hydraulics model: lag (default, --actuator) or valves (inlet/outlet "
        "valve modulator, conventional authority only; an --actuator with it is an error)",
    )
    # Defaults None: with --target bus either flag is an error, the ECU there is not ours.
    p.add_argument(
        "--friction",
        choices=["nominal", "estimated"],
        help="FBL/FBL+PID friction model (sim target): nominal (start road's μ0, the paper's) "
        f"or estimated; default: {_OUR_ECU.friction}",
    )
    p.add_argument(
        "--controller",
        choices=sorted(CONTROLLERS),
        help=f"our ECU's controller (sim target); default: {_OUR_ECU.controller}",
    )
    p.add_argument("--periods", type=PERIOD_LIST, default=list(DEFAULT_PERIODS_MS),
                   help=f"ms, default: {_listed(DEFAULT_PERIODS_MS)}")  # fmt: skip
    p.add_argument("--jitters", type=JITTER_LIST, default=list(DEFAULT_JITTERS_MS),
                   help=f"ms, default: {_listed(DEFAULT_JITTERS_MS)}")  # fmt: skip
    p.add_argument("--latency", type=non_negative_float, default=0.0, help="ms, every grid case")
    p.add_argument("--loss", type=probability, default=0.0, help="independent loss probability")
    p.add_argument("--burst", type=probability, default=0.0, help="probability of entering a burst")
    p.add_argument("--burst-frames", type=at_least_one, default=4.0, help="mean burst length")
    p.add_argument("--duplicate", type=probability, default=0.0, help="duplicate probability")
    p.add_argument(
        "--load",
        type=load_share,
        default=0.0,
        help="background bus load, share of the bit rate in [0, 1) (sim)",
    )
    kinds = ", ".join(FAULT_KINDS[1:])
    p.add_argument("--faults", type=names, default=list(DEFAULT_FAULTS),
                   help=f"content-fault cases, of {kinds}; '' for none; "
                        f"default: {_listed(DEFAULT_FAULTS)}")  # fmt: skip
    p.add_argument(
        "--sample",
        type=int_range(1, MAX_SAMPLE_CASES),
        metavar="N",
        help=f"N random cases instead of the grid (at most {MAX_SAMPLE_CASES})",
    )
    p.add_argument(
        "--attacks",
        nargs="?",
        const=",".join(ATTACK_KINDS),
        type=attack_kinds,
        metavar="LIST",
        help="the attack cases instead of the grid (sim target), each with E2E only and with "
        f"E2E + SecOC; LIST: some of {','.join(ATTACK_KINDS)} (default: all; replay-cmd at "
        "every counter distance 1-14)",
    )
    p.add_argument(
        "--fault-share", type=probability, default=0.2, help="share of faults (--sample)"
    )
    p.add_argument(
        "--seed",
        type=int,
        default=1,
        help="seed of the cases' bus timing and faults and of --sample's draw (1); the same "
        "seed gives the same results",
    )
    p.add_argument("--criteria", metavar="FILE", help="TOML/JSON overriding the criteria")
    p.add_argument("--print-criteria", action="store_true", help="print the criteria and exit")
    p.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        help="local processes (sim target; 1: in this one)",
    )
    p.add_argument("--dask", metavar="ADDRESS", help="Dask scheduler address (sim target)")
    p.add_argument("--out", metavar="DIR", help="write results.json and passmap.png here")
    p.add_argument("--no-figure", action="store_true", help="with --out: skip passmap.png")
    p.add_argument(
        "--max-s",
        type=positive_seconds,
        default=30.0,
        help="bus target: per-case limit from the start of its stop, s (30)",
    )
    p.add_argument(
        "--pause-s",
        type=non_negative_seconds,
        default=bus_campaign.PAUSE_S,
        help="bus target: before each case's stop the car stands parked, pedal released, on "
        f"alive counters that run on across the cases, this long ({bus_campaign.PAUSE_S:g} s)",
    )
    p.add_argument(
        "--wait-ecu-s",
        type=non_negative_seconds,
        default=bus_campaign.WAIT_ECU_S,
        help="bus target: after the pause, wait at most this long for the ECU to be ready "
        "(as brake-plant --wait-ecu-s: an E2E-consistent run of STANDBY/ACTIVE ECU_STATUS, "
        "with --secoc-key an authenticated command), then start anyway "
        f"({bus_campaign.WAIT_ECU_S:g} s)",
    )
    p.add_argument(
        "--secoc",
        action="store_true",
        help="sim target: AUTOSAR SecOC on BRAKE_PRESSURE_CMD and BRAKE_DEMAND with a key "
        "derived from each case's seed (cases named <case>_secoc)",
    )
    case_replicas.add_argument(p)
    add_secoc_key_argument(p)
    add_bus_arguments(p)
    for action in p._actions:  # the shared --log help, plus where each case's file goes
        if action.dest == "log":
            action.help = (
                "log every frame, one file per case: FILE.SUF -> FILE-<index>-<case>.SUF; "
                "format by suffix: .log (candump), .asc, .blf"
            )
    return p


def build_cases(args: argparse.Namespace) -> list[Case] | list[AttackCase]:
    """The cases the flags describe (ValueError: flags that do not fit, two cases of one name)."""
    unknown = [f for f in args.faults if f not in FAULT_KINDS[1:]]
    if unknown:
        raise ValueError(
            f"unknown fault(s) {', '.join(unknown)}; known: {', '.join(FAULT_KINDS[1:])}"
        )
    check_flags(args, build_parser())
    if args.target == "bus":
        controller, friction = None, None
    else:
        controller = args.controller or _OUR_ECU.controller
        friction = args.friction or _OUR_ECU.friction
    attacks = getattr(args, "attacks", None) is not None
    case_replicas.check(args.replicas, args.target, attacks)
    roads = args.roads or list(ATTACK_ROADS if attacks else DEFAULT_ROADS)
    speeds = args.speeds or list(ATTACK_SPEEDS_KMH if attacks else DEFAULT_SPEEDS_KMH)
    scenarios = [
        Stop(road=r, speed_kmh=v, controller=controller, tau_s=ACTUATOR_TAU[args.actuator],
             friction=friction, hydraulics_authority=args.hydraulics_authority,
             wheel_sensor=args.wheel_sensor, vehicle_speed=args.vehicle_speed,
             hydraulics=args.hydraulics)
        for r in roads
        for v in speeds
    ]  # fmt: skip
    if attacks:
        return unique_keys(attack_cases(scenarios, args.seed, kinds=args.attacks))
    if args.sample is not None:
        env = Envelope(fault_share=args.fault_share,
                       faults=tuple(cast("list[FaultKind]", args.faults)))  # fmt: skip
        cases = sample(scenarios, args.sample, args.seed, env)
    else:
        base = Perturbation(
            latency_ms=args.latency, loss=args.loss, burst_enter=args.burst,
            burst_frames=args.burst_frames, duplicate=args.duplicate, bus_load=args.load,
        )  # fmt: skip
        faults = cast("list[FaultKind]", args.faults)
        cases = grid(scenarios, args.periods, args.jitters, base, faults, args.seed)
    # On a bus SecOC is the key file's: the cases are named and marked as such too.
    secured = args.secoc or (args.target == "bus" and args.secoc_key is not None)
    return unique_keys(with_secoc(cases) if secured else cases)


def usage_problem(args: argparse.Namespace) -> str | None:
    """``brake-jitter``'s check (:func:`vbus.cli_common.parse_checked`): the usage error of
    flags that do not go together, None if there are none: an ``--actuator`` behind the valves
    (:func:`tools.common.cli_args.actuator_unused`), or what :func:`build_cases`, from the
    flags alone, refuses (a flag the campaign would not use, :func:`tools.jitter.flags.check_flags`;
    an unknown fault, ``--replicas`` where it does not apply, a value given twice). A
    ``--criteria`` file is read by the campaign: its problems are ``error:`` lines."""
    return actuator_unused(args) or refused_by(lambda: build_cases(args))


def body(args: argparse.Namespace, stop: StopRequest) -> int:
    """Build, run, judge and report the cases; returns the exit code."""
    criteria = load_criteria(args.criteria)
    if args.print_criteria:
        for f in fields(Criteria):
            print(f"{f.name} = {getattr(criteria, f.name)!r}")
        return 0
    cases = build_cases(args)
    # Outputs are checked before the first case runs, not after the last.
    if args.log is not None:
        check_log_path(args.log, "--log")
    if args.out:
        check_output_dir(args.out, "--out")
        if Path(args.out).is_dir():
            # A name in the way (a directory results.json) would fail only after the last case.
            for name in ("results.json", "passmap.png"):
                # results.json replaces what is at its path: no device or FIFO may be there.
                check_output_file(Path(args.out) / name, "--out", replaced=name == "results.json")
        files = [("--out", str(Path(args.out) / n)) for n in ("results.json", "passmap.png")]
        check_no_overwrite(args, files)  # e.g. --criteria DIR/results.json
    claims = contextlib.ExitStack()
    if args.out:  # two campaigns into one --out: the second refused before its first case
        try:
            Path(args.out).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise VbusError(f"--out {args.out}: cannot create it ({exc.strerror or exc})") from exc
        claims.enter_context(claimed_output_dir(args.out))
    with claims:
        print(f"brake-jitter: {len(cases)} cases, target {args.target}", file=sys.stderr)
        progress = Progress("cases", "brake-jitter: ")
        lost: str | None = None
        error: str | None = None
        results = None
        if args.out:
            results = ResultsFile(Path(args.out), args.target, args.seed, criteria, len(cases))
        on_row = None if results is None else results.save_running  # the finished cases so far
        # What is at the logs' names before the first case: what the campaign wrote is counted.
        logs = None if args.log is None else CampaignLogs(args.log, cases, args.replicas)
        try:
            if args.target == "bus":
                bus_cases = [c for c in cases if isinstance(c, Case)]  # build_cases: no attacks
                rows = bus_campaign.run_bus(bus_cases, criteria, args, stop, progress, on_row)
                waited = args.pause_s + args.wait_ecu_s > 0  # else each stop started at once
                lost = bus_campaign.report_bus_faults(rows, args.log, waited)
            else:
                options = jitter_campaign.CampaignOptions(
                    progress=progress,
                    log=args.log,
                    stop=stop,
                    on_row=on_row,
                    replicas=args.replicas,
                )
                if args.dask:
                    rows = jitter_campaign.run_dask(cases, criteria, args.dask, options)
                else:
                    rows = jitter_campaign.run_local(cases, criteria, args.workers, options)
        except Exception as exc:
            # The finished cases are still reported and written, with how the campaign ended: a
            # file left saying "running" would tell its reader the campaign is still going.
            if args.debug:
                traceback.print_exception(exc)
            finished = exc.rows if isinstance(exc, jitter_campaign.CampaignError) else []
            rows, error = finished, one_line(exc)
            lost = WORKER_LOST if isinstance(exc, jitter_campaign.WorkerLostError) else ERROR
            print(f"brake-jitter: error: {error}", file=sys.stderr)
        if stop.requested:
            print(
                f"brake-jitter: stopped by {stop.signal_name or 'request'} after "
                f"{len(rows)}/{len(cases)} cases",
                file=sys.stderr,
            )
        attacked = bool(cases) and isinstance(cases[0], AttackCase)
        attack_rows = [r for r in rows if isinstance(r, AttackRow)]
        jitter_rows = [r for r in rows if isinstance(r, JitterRow)]
        print(attack_suite.summary(attack_rows) if attacked else summary(jitter_rows))
        if len(rows) < len(cases):
            # The table's 'k/k cases passed' counts the cases that ran: stdout alone (a file it
            # was redirected to) must not read as a whole campaign.
            how = (
                f"stopped by {stop.signal_name or 'request'}"
                if stop.requested and error is None
                else f"ended by: {error or lost}"
            )
            print(f"{len(cases) - len(rows)} of {len(cases)} cases not run: the campaign was {how}")
        logs_line = None if logs is None else logs.line({r.case.key for r in rows})
        if logs_line is not None:
            print(logs_line, file=sys.stderr)
        if results is not None and not rows and error is not None:
            # No case ran (the bus would not open, the first case failed): an earlier
            # campaign's results there are worth more than a file of none.
            print(
                f"brake-jitter: no case ran: {results.path} not written (what is there is "
                "left as it was)",
                file=sys.stderr,
            )
        elif results is not None:
            out = Path(args.out)
            # An error says how the campaign ended even if a stop had been asked for meanwhile.
            signal_name = (stop.signal_name or "request") if stop.requested else None
            try:
                results.write(rows, lost if error is not None else signal_name or lost, error)
            except OSError as exc:
                raise VbusError(results.unsaved(exc)) from exc
            if (
                not args.no_figure
                and not attacked
                and pass_map(jitter_rows, out / "passmap.png", sampled=args.sample is not None)
            ):
                print(f"brake-jitter: wrote {out}/results.json, {out}/passmap.png", file=sys.stderr)
        ended = lost is not None or error is not None  # (its error line is out): exit 1
        # A stop signal, even after the last case: the campaign was interrupted, and said so.
        interrupted = None if ended else stop.interrupted_exit_code
        if interrupted is not None:
            return interrupted
        complete = len(rows) == len(cases) and not stop.requested and not ended
        # Attack cases without SecOC, or on WHEEL_SPEED, are not judged (passed None): they
        # show what an attack does. A campaign that judged none of its cases passed nothing.
        judged = [r for r in rows if r.passed is not None]
        if rows and not judged:
            print(
                f"brake-jitter: none of the {len(rows)} cases was judged (E2E only, or an "
                "attack on WHEEL_SPEED, which SecOC does not protect): no pass, exit 1",
                file=sys.stderr,
            )
        return 0 if judged and all(r.passed for r in judged) and complete else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``brake-jitter``."""
    return run_command(build_parser(), body, argv, check=usage_problem)


if __name__ == "__main__":
    sys.exit(main())
