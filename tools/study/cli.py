"""`brake-study`: the chattering study — run the matrix, write results, report, figures.

Each run stops a quarter car from 80 km/h to 4 km/h under one controller, road, actuator and
timing (:mod:`tools.common.presets`); runs are spread over a process pool. Outputs in ``--out``:
``results.json``, ``report.md``, ``figures/*.png`` and ``logs/*.log`` (candump, simulated runs).
A SIGINT, SIGTERM, SIGHUP or SIGQUIT (to brake-study or its process group) stops the simulated
study before its next run, its workers ended: one line saying how far it got, exit code 128 +
the signal (130 SIGINT, 143 SIGTERM: ``vbus.cli_common``); a run that raises (or whose workers
keep dying) ends it with its ``error:`` line, exit code 1. Either way results.json is written
with the runs that finished, marked partial (``stopped_by``, ``error``, ``runs_not_run``), and
report.md says the study is partial and draws no verdict; no figures (:func:`write_partial`).
A study that runs to its end writes none of these keys. With ``--realtime`` the case under
way is ended (its processes stopped) and the cases that finished are written
(:func:`tools.study.realtime.run`; stopped in its first case, nothing is added), the same exit
code. An ``--out`` another run is writing into is refused before the first run
(:func:`tools.common.output.claimed_output_dir`). Flags that do not go together are argparse's
usage error, exit code 2, before anything runs (:func:`usage_problem`); any other error is one
``error:`` line, exit code 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from plant.instruments import HYDRAULICS, VEHICLE_SPEED_SOURCES, WHEEL_SENSORS
from tools.campaign.records import AttackRow
from tools.campaign.runner import CampaignError, CampaignOptions, WorkerLostError, run_local
from tools.common.cli_args import positive_int
from tools.common.output import (
    OUTPUT_FILES,
    claimed_output_dir,
    make_output_dir,
    write_text_atomic,
)
from tools.common.records import ABSENT, write_json
from tools.common.versions import versions
from tools.study import (
    car,
    car_verdict,
    figures,
    figures_car,
    matrix,
    report,
    report_control,
    report_security,
)
from tools.study.records import (
    RealtimeRun,
    RealtimeSimRun,
    SecurityResults,
    StudyResults,
    StudyRun,
)
from tools.study.rows import FigureTrace, mechanism
from tools.study.runner import (
    RunError,
    RunsLostError,
    StudyCutShortError,
    StudyStoppedError,
    run_all,
)
from vbus.cli_common import (
    StopRequest,
    StopSignalError,
    add_bus_flags,
    add_debug_argument,
    check_no_overwrite,
    parse_checked,
    run_cli,
    stop_signals_raise,
)
from vbus.errors import VbusError
from vbus.log import check_output_dir
from vbus.secoc_store import add_secoc_key_argument

LOG = logging.getLogger(__name__)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``brake-study`` (pure: no side effects)."""
    p = argparse.ArgumentParser(
        prog="brake-study",
        description="Chattering study: FBL vs FBL+PID, continuous and behind a simulated CAN bus.",
    )
    p.add_argument("--out", default="out/study", help="output directory (default out/study)")
    p.add_argument("--quick", action="store_true", help="a small subset for a fast look")
    p.add_argument("--config", metavar="FILE", help="JSON or TOML overriding matrix keys")
    p.add_argument(
        "--workers", type=positive_int, default=None, help="processes (default: cpu count)"
    )
    p.add_argument("--seed", type=int, default=None, help="seed of the simulated bus")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="key cases with the ECU as a separate process on the bus -i/-c; adds the 'Real "
        "bus' section and rows to --out",
    )
    add_bus_flags(p, "CAN bus of --realtime (unset: python-can's config file and CAN_* vars)")
    p.add_argument(
        "--cases",
        metavar="LIST",
        help="with --realtime: controller:road[:actuator[:kmh]],... (default fbl and fblpid on "
        "dry from 80 km/h and icy from 40 km/h, fast actuator; an empty actuator is fast; "
        "with --hydraulics valves, which has no actuator lag, name none)",
    )
    p.add_argument("--stops", type=positive_int, help="with --realtime: stops per case (2)")
    # The real car of --realtime: brake-plant's flags (and brake-ecu's --vehicle-speed), for
    # every case; unset: the ideal car of the paper (a row names the car only when not ideal).
    p.add_argument(
        "--wheel-sensor",
        choices=WHEEL_SENSORS,
        help="with --realtime: the plant's wheel-speed sensor (ideal; tone-wheel: a 48-tooth "
        "tone wheel's edge timing)",
    )
    p.add_argument(
        "--vehicle-speed",
        choices=VEHICLE_SPEED_SOURCES,
        help="with --realtime: plant and ECU measure the vehicle speed or the ECU estimates it "
        "from the wheel speed and an accelerometer (measured)",
    )
    p.add_argument(
        "--hydraulics",
        choices=HYDRAULICS,
        help="with --realtime: the plant's first-order actuator or the ABS modulator's "
        "valves (lag; valves: no --cases actuator)",
    )
    p.add_argument(
        "--secoc",
        action="store_true",
        help="simulated runs with AUTOSAR SecOC on BRAKE_PRESSURE_CMD and BRAKE_DEMAND (a key "
        "per run derived from the seed; the physics is the same as without)",
    )
    add_secoc_key_argument(p)
    add_debug_argument(p)
    return p


_REALTIME_ONLY = {
    "interface": "-i/--interface",
    "channel": "-c/--channel",
    "bitrate": "-b/--bitrate",
    "bus_config": "--bus-config",
    "cases": "--cases",
    "stops": "--stops",
    "wheel_sensor": "--wheel-sensor",
    "vehicle_speed": "--vehicle-speed",
    "hydraulics": "--hydraulics",
    "secoc_key": "--secoc-key",
}
_SIMULATED_ONLY = {
    "quick": "--quick",
    "config": "--config",
    "workers": "--workers",
    "no_figures": "--no-figures",
    "secoc": "--secoc",
}


def _given(value: object) -> bool:
    return value is not None and value is not False  # 0 is a value given (--workers 0)


def flag_conflict(args: argparse.Namespace) -> str | None:
    """The message for flags that would do nothing in this mode, None if there are none."""
    if args.realtime:
        unused = [flag for dest, flag in _SIMULATED_ONLY.items() if _given(getattr(args, dest))]
        return f"{', '.join(unused)}: not with --realtime" if unused else None
    unused = [flag for dest, flag in _REALTIME_ONLY.items() if _given(getattr(args, dest))]
    return f"{', '.join(unused)}: only with --realtime" if unused else None


def usage_problem(args: argparse.Namespace) -> str | None:
    """``brake-study``'s check (:func:`vbus.cli_common.parse_checked`): the usage error of flags
    that do not go together, None if there are none: flags of the other mode
    (:func:`flag_conflict`), ``--realtime`` flags that cannot work
    (:func:`tools.study.realtime.usage_problem`). A ``--config`` file is read by the study: its
    problems are ``error:`` lines."""
    conflict = flag_conflict(args)
    if conflict is not None or not args.realtime:
        return conflict
    from tools.study import realtime as study_realtime  # the simulated study does without it

    return study_realtime.usage_problem(args)


Done = tuple[StudyRun, FigureTrace | None]
"""A finished run: its row, and its trace when a figure draws it."""


def study(args: argparse.Namespace, stop: StopRequest | None = None) -> int:
    """Run the configured study and write every output; returns the exit code. ``stop``: once
    requested, :class:`StudyStoppedError` before the next run (:func:`run_all`)."""
    config: dict[str, Any] = dict(matrix.QUICK_CONFIG if args.quick else matrix.DEFAULT_CONFIG)
    car_table = None
    if args.config:
        config.update(matrix.load_config(args.config))
        car_table = config.pop("real_car", None)
    car_cfg = car.car_config(car_table, bool(args.quick))
    car_cells = car.build_cells(car_cfg)
    specs = matrix.build_matrix(config)
    if not args.quick:  # the control facts' option tables (FBL+PID's options)
        specs += report_control.comparison_specs()
    if args.secoc:
        specs = [
            dataclasses.replace(spec, stop=dataclasses.replace(spec.stop, secoc=True))
            for spec in specs
        ]
    seed = args.seed if args.seed is not None else matrix.config_seed(config)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    out = make_output_dir(args.out, "logs")
    with claimed_output_dir(out):  # two studies into one --out: the second refused
        print(f"brake-study: {len(specs)} runs on {workers} worker(s) -> {out}", file=sys.stderr)
        started = time.monotonic()
        periods = sorted({s.timing.period_s for s in specs if s.timing.period_s > 0})
        car_specs = car.replicas(car.unique_specs(car_cells), car_cfg.replicas)
        security_cases = report_security.cases(seed, bool(args.quick))
        # Every phase's results so far: a phase cut short leaves its finished runs (matrix,
        # security) or none (the real car: its verdict needs them all) and no later phase.
        done: list[Done] = []
        car_runs: list[dict[str, Any]] | None = None
        security_rows: list[AttackRow] = []
        later = [s.key for s in car_specs] + [c.key for c in security_cases]

        def partial(cut: StudyCutShortError, not_run: list[str]) -> StudyCutShortError:
            doc = StudyResults(
                seed=seed, versions=versions(), quick=bool(args.quick), secoc=bool(args.secoc),
                config=config, wall_time_s=time.monotonic() - started,
                mechanism=mechanism(periods), runs=[row for row, _ in done],
                security=SecurityResults(security_rows),
                real_car=ABSENT if car_runs is None else car_verdict.section_doc(
                    car_cfg, car_cells, car_verdict.group_replicas(car_runs)),
                stopped_by=(cut.stop_name if isinstance(cut, StudyStoppedError) else "error"),
                error=ABSENT if isinstance(cut, StudyStoppedError) else _one_line(cut),
                runs_not_run=not_run,
            )  # fmt: skip
            cut.written = write_partial(out, doc)
            return cut

        try:
            done = run_all(specs, seed, out, workers, stop=stop)
        except StudyCutShortError as cut:
            done = list(cut.finished)
            raise partial(cut, [*cut.not_run, *later]) from None
        try:
            car_runs = run_all(
                car_specs, seed, out, workers, run=car.execute, what="real-car runs", stop=stop
            )
        except StudyCutShortError as cut:
            raise partial(cut, later) from None
        try:
            rows_done = run_local(
                security_cases, report_security.criteria(), workers, CampaignOptions(stop=stop)
            )
        except CampaignError as exc:  # a case raised, or its workers kept dying
            security_rows = [r for r in exc.rows if isinstance(r, AttackRow)]
            finished = {r.case.key for r in security_rows}
            kind = RunsLostError if isinstance(exc, WorkerLostError) else RunError
            raise partial(
                kind(f"security: {_one_line(exc)}"),
                [c.key for c in security_cases if c.key not in finished],
            ) from None
        security_rows = [r for r in rows_done if isinstance(r, AttackRow)]
        if stop is not None and stop.requested:  # run_local returns the cases it finished
            finished = {r.case.key for r in security_rows}
            raise partial(
                StudyStoppedError(
                    stop, f"{len(security_rows)} of {len(security_cases)} security cases"
                ),
                [c.key for c in security_cases if c.key not in finished],
            )
        rows = [row for row, _ in done]
        study_runs: list[StudyRun | RealtimeRun | RealtimeSimRun] = list(rows)
        traces = {row.key: trace for row, trace in done if trace is not None}
        wall = time.monotonic() - started
        real_car = car_verdict.section_doc(car_cfg, car_cells, car_verdict.group_replicas(car_runs))
        doc = StudyResults(
            seed=seed,
            versions=versions(),
            quick=bool(args.quick),
            secoc=bool(args.secoc),
            config=config,
            wall_time_s=wall,
            mechanism=mechanism(periods),
            runs=study_runs,
            security=SecurityResults(security_rows),
            real_car=real_car,
        )
        write_json(out / "results.json", doc)
        figure_files: list[str] = []
        car_figures: list[str] = []  # the report's only: results.json is written before the figures

        def stopped() -> bool:
            return stop is not None and stop.requested

        # A stop signal after the runs (results.json whole) skips the figures not yet made, and
        # the report is still written, with those made: the study was interrupted all the same.
        skipped = ""  # the figures a stop signal skipped
        if not args.no_figures and stopped():
            skipped = " (no figures made)"
        elif not args.no_figures:
            figure_files = figures.make_figures(rows, traces, out / "figures")
            if stopped():
                skipped = " (the real-car figures not made)"
            else:
                car_figures = figures_car.make_figures(real_car, out / "figures")
        text = report.render(doc, figure_files, traces, car_figures)
        write_text_atomic(out / "report.md", text)
        for line in report.headline(doc):
            print(line, file=sys.stderr)
        print(
            f"brake-study: {len(rows)} runs in {wall:.1f} s; wrote {out}/report.md", file=sys.stderr
        )
        interrupted = None if stop is None else stop.interrupted_exit_code
        if stop is not None and interrupted is not None:
            print(
                f"brake-study: stopped by {stop.signal_name} after the runs: "
                f"results.json complete, report.md written{skipped}",
                file=sys.stderr,
            )
            return interrupted
        return 0


def write_partial(out: Path, doc: StudyResults) -> str:
    """Write the results.json of a study cut short (``doc.stopped_by`` set) and a report.md
    that says so and draws no verdict (:func:`tools.study.report.render_partial`); no figures.
    Returns what was written, for the line that reports the stop or the error; a file that
    cannot be written is said there too (the study's own exit code stands)."""
    try:
        write_json(out / "results.json", doc)
    except OSError as exc:
        return f"partial results.json not written ({_one_line(exc)})"
    n_not_run = len(doc.runs_not_run) if isinstance(doc.runs_not_run, list) else 0
    what = f"partial results.json ({len(doc.runs)} finished runs, {n_not_run} not run)"
    try:
        write_text_atomic(out / "report.md", report.render_partial(doc))
    except OSError as exc:
        return f"wrote {what}; report.md not written ({_one_line(exc)})"
    return f"wrote {what} and a report.md that says so"


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


PROG = "brake-study"


def _error(message: object) -> int:
    """One ``brake-study: error: ...`` line on stderr (as the other tools), exit code 1."""
    print(f"{PROG}: error: {' '.join(str(message).split())}", file=sys.stderr)
    return 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``brake-study``."""
    args = parse_checked(build_parser(), argv, usage_problem)
    logging.basicConfig(
        level=logging.DEBUG if args.debug else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        check_output_dir(args.out, "--out")
        # e.g. --config out/results.json: the results would replace it after the last run.
        check_no_overwrite(args, [("--out", str(Path(args.out) / n)) for n in OUTPUT_FILES])
    except VbusError as exc:
        return _error(exc)
    if args.realtime:
        from tools.study import realtime as study_realtime
        from tools.study.realtime_timing import RealtimeError

        try:
            # A stop signal unwinds the case under way: its plant process killed, its ECU
            # stopped (SIGTERM: its log closed), none left running.
            with stop_signals_raise():
                return study_realtime.run(args)
        except StopSignalError as exc:
            print(
                f"{PROG}: {exc} (no --realtime case had finished: nothing added)", file=sys.stderr
            )
            return exc.exit_code
        except (RealtimeError, VbusError, OSError) as exc:
            if args.debug:
                raise
            return _error(exc)
    # A stop signal (Ctrl-C, SIGTERM, a closed terminal's SIGHUP) ends the study in one line,
    # its workers ended; anything else unforeseen is one error line too (run_cli).
    return run_cli(
        lambda stop: _simulated(args, stop), debug=args.debug, prog=PROG, configure_logging=False
    )


def _simulated(args: argparse.Namespace, stop: StopRequest) -> int:
    """The simulated study of ``main`` (:func:`study`): its errors, or a stop, in one line."""
    try:
        return study(args, stop)
    except StudyStoppedError as exc:
        print(f"{PROG}: {exc}; {exc.written}", file=sys.stderr)
        return exc.exit_code
    except (RunsLostError, RunError) as exc:
        if args.debug:
            raise
        return _error(f"{exc}; {exc.written}" if exc.written else exc)
    except (matrix.ConfigError, VbusError, OSError, ValueError) as exc:
        if args.debug:
            raise
        return _error(exc)


if __name__ == "__main__":
    sys.exit(main())
