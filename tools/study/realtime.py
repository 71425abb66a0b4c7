"""``brake-study --realtime``: the key cases with the ECU as a separate process on a real bus.

For each case (controller, road, actuator, start speed, and the car: wheel sensor, vehicle
speed, hydraulics) this process starts ``python -m ecu`` and then ``python -m plant --stops N``
on the given python-can bus, each with ``--log`` (:func:`case_commands`). The
plant's log holds its own frames stamped as sent and the ECU's stamped as received (kernel
time), the ECU's log the reverse, all on this host's ``CLOCK_REALTIME``. From the two logs:

- **sample period and jitter** of ``WHEEL_SPEED``: gaps between consecutive frames as the plant
  sent them and as the ECU received them; jitter is |gap − T| (T the nominal period), p50/p99;
  a *late* sample is a gap at the ECU above 1.5 T;
- **send lateness and skipped slots** of ``WHEEL_SPEED`` on the plant's grid t0 + kT (t0 its
  usual send phase): a late tick sends one frame in place of all the slots due meanwhile,
  so a slot without a send of its own is *skipped* by the sender (a longer gap, not a lost
  frame);
- **one-way delays**: a frame's receive stamp minus the same frame's send stamp (frames matched
  by their bytes, which carry the alive counter and CRC, latest send not after the receive);
  a frame sent and never received is *lost*;
- **ECU latency** (``WHEEL_SPEED`` in → ``BRAKE_PRESSURE_CMD`` out, both in the ECU's log): for
  each received ``WHEEL_SPEED`` the first command sent before the next one;
- **loop latency** (plant sends ``WHEEL_SPEED`` → plant receives the answering command); a
  *late* command arrived more than one period T after the sample it answers.

Only frames inside a stop count (a stop spans the plant's ``PLANT_STATE`` frames, which it
publishes during stops only), and only the frames each process sent of its own messages (the
DBC's senders): a frame on one of them that its log received came from another device on the
bus; it is counted (``RealtimeCaseRun.foreign_frames``, a warning line, the report) and never
part of a trace or a timing, nor is a frame one process received of the other's messages that
the other's log does not hold (by its bytes: :func:`~tools.study.realtime_timing.sent_by`).
The stops found pair with the plant's stop results one to one.
The control metrics of each stop come from ``PLANT_STATE``
(TrueSlip, BrakeTorque, Distance, TrueVehicleSpeed; every 10 ms) and the commands the plant
received, through :func:`tools.common.metrics.run_metrics`; the exact stopping distance and time
come from the plant's ``--results`` JSON.

Each case is then simulated in this process (:mod:`vbus.sim`) with a timing profile built from
what was measured (:func:`tools.study.realtime_twin.measured_profile`), and the simulated run's
metrics are computed twice: from the plant's 1 ms trace (as every study run) and from its log's
``PLANT_STATE`` frames, the same extraction as the real stops, so that real and simulated rows
compare like with like.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from dbc.codec import Codec
from tools.common.cli_args import refused_by
from tools.common.output import claimed_output_dir, make_output_dir, write_text_atomic
from tools.common.presets import DRIVER_PRESSURE_BAR
from tools.common.records import ABSENT
from tools.common.stop import Stop
from tools.study import report_realtime
from tools.study.realtime_cases import (
    DEFAULT_STOPS,
    MAX_STOP_S,
    PAUSE_S,
    TIMEOUT_FACTOR,
    WAIT_ECU_S,
    case_head,
    case_key,
    on_car,
    own_controller,
    parse_cases,
    real_car_of,
    stop_metrics,
)
from tools.study.realtime_output import (
    existing_report,
    existing_results,
    merge_results,
    splice_section,
)
from tools.study.realtime_timing import (
    RealtimeError,
    Record,
    StopEnd,
    WindowTiming,
    decode,
    foreign_frames,
    own_messages,
    read_records,
    select,
    sent_by,
    stop_windows,
    timing_of_window,
    trace_from_log,
    within,
)
from tools.study.realtime_twin import pool_timing, twin_run
from tools.study.records import (
    RealFrames,
    RealtimeCaseRun,
    RealtimeMeta,
    RealtimeRun,
    RealtimeSimRun,
    RealTiming,
)
from vbus.cli_common import IN_PROCESS_INTERFACES, StopSignalError, open_bus_from_args
from vbus.secoc_store import read_key

LOG = logging.getLogger(__name__)


# ----------------------------------------------------------------------------- the real run
@dataclass
class RealRun:
    """Files and exit codes of one case on the real bus."""

    case: Stop
    plant_log: Path
    ecu_log: Path
    results: dict[str, Any]
    plant_rc: int
    ecu_rc: int | None
    wall_s: float


def bus_flags(args: argparse.Namespace) -> list[str]:
    """The shared bus flags (``-i -c -b --bus-config``) given, for the ECU and plant processes."""
    flags: list[str] = []
    for flag, value in (
        ("-i", args.interface),
        ("-c", args.channel),
        ("-b", args.bitrate),
        ("--bus-config", args.bus_config),
    ):
        if value is not None:
            flags += [flag, str(value)]
    return flags


def _stop_process(proc: subprocess.Popen[bytes], timeout_s: float = 10.0) -> int | None:
    """SIGTERM (the CLIs flush their logs on it), then kill if it does not end."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=timeout_s)
        return None


def case_paths(case: Stop, logs: Path) -> dict[str, Path]:
    """The files of a case's processes in ``logs``: CAN logs, the plant's results, outputs."""
    stem = logs / case_key(case)
    return {k: Path(f"{stem}_{k}") for k in ("plant.log", "ecu.log", "plant.json",
                                              "plant.txt", "ecu.txt")}  # fmt: skip


def case_commands(
    case: Stop,
    bus: Sequence[str],
    stops: int,
    paths: Mapping[str, Path],
    python: str = sys.executable,
    secoc: Sequence[str] = (),
) -> tuple[list[str], list[str]]:
    """The argv of a case's ECU and plant processes (:func:`run_real_case`).

    The plant gets the case's wheel sensor, vehicle-speed source and hydraulics, the ECU the
    same vehicle-speed source (both nodes measure or both estimate), as the simulated twin
    configures them (:func:`tools.study.realtime_twin.twin_configs`). A case without our
    controller raises :class:`RealtimeError` (:func:`~tools.study.realtime_cases.own_controller`).
    """
    ecu_cmd = [
        python, "-m", "ecu", *bus, "--controller", own_controller(case),
        "--mu0", f"{case.mu0:g}", "--lambda0", f"{case.lambda0:g}", "--kappa",
        f"{case.kappa:g}", "--timeout-factor", str(TIMEOUT_FACTOR),
        "--vehicle-speed", case.vehicle_speed,
        "--log", str(paths["ecu.log"]), *secoc,
        "--duration-s", f"{WAIT_ECU_S + stops * (MAX_STOP_S + PAUSE_S) + 30.0:g}",
    ]  # fmt: skip
    plant_cmd = [
        python, "-m", "plant", *bus, "--road", case.road, "--speed-kmh", f"{case.speed_kmh:g}",
        # (the valves have no first-order lag: brake-plant refuses an --actuator with them)
        *(["--actuator", case.actuator] if case.hydraulics == "lag" else []),
        "--stops", str(stops), "--pause-s", f"{PAUSE_S:g}",
        "--driver-pressure-bar", f"{DRIVER_PRESSURE_BAR:g}", "--max-stop-s", f"{MAX_STOP_S:g}",
        "--wait-ecu-s", f"{WAIT_ECU_S:g}", "--command-timeout-factor", str(TIMEOUT_FACTOR),
        "--wheel-sensor", case.wheel_sensor, "--vehicle-speed", case.vehicle_speed,
        "--hydraulics", case.hydraulics,
        "--log", str(paths["plant.log"]), "--results", str(paths["plant.json"]), *secoc,
    ]  # fmt: skip
    return ecu_cmd, plant_cmd


def run_real_case(
    case: Stop,
    bus: Sequence[str],
    stops: int,
    logs: Path,
    python: str = sys.executable,
    secoc: Sequence[str] = (),
) -> RealRun:
    """Run one case: ``python -m ecu`` in the background, ``python -m plant`` to the end
    (:func:`case_commands`).

    stdout/stderr of both land in ``logs`` next to their CAN logs. ``secoc``: flags both
    processes get (``--secoc-key FILE``: one key file, its freshness state shared).

    Raises
    ------
    RealtimeError
        The case has no controller of ours; the plant wrote no results (its stderr's last
        line says why).
    """
    paths = case_paths(case, logs)
    ecu_cmd, plant_cmd = case_commands(case, bus, stops, paths, python, secoc)
    for p in paths.values():
        p.unlink(missing_ok=True)
    started = time.monotonic()
    with paths["ecu.txt"].open("wb") as ecu_out, paths["plant.txt"].open("wb") as plant_out:
        ecu = subprocess.Popen(ecu_cmd, stdout=ecu_out, stderr=subprocess.STDOUT,
                               stdin=subprocess.DEVNULL)  # fmt: skip
        try:
            plant = subprocess.run(
                plant_cmd, stdout=plant_out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                timeout=WAIT_ECU_S + stops * (MAX_STOP_S + PAUSE_S) + 60.0, check=False,
            )  # fmt: skip
        finally:
            ecu_rc = _stop_process(ecu)
    wall = time.monotonic() - started
    if not paths["plant.json"].is_file() or not paths["ecu.log"].is_file():
        text = paths["plant.txt"].read_text(errors="replace").strip().splitlines()
        why = text[-1] if text else "no output"
        raise RealtimeError(f"{case_key(case)}: the plant process wrote no results ({why})")
    return RealRun(case, paths["plant.log"], paths["ecu.log"],
                   json.loads(paths["plant.json"].read_text(encoding="utf-8")),
                   plant.returncode, ecu_rc, wall)  # fmt: skip


def _status_faults(
    plant: Sequence[Record], ecu: Sequence[Record], codec: Codec, t0: int, t1: int
) -> int:
    received = sent_by(
        select(plant, "ECU_STATUS", is_rx=True), select(ecu, "ECU_STATUS", is_rx=False)
    )
    return sum(1 for r in within(received, t0, t1) if decode(codec, r).get("EcuState") == "FAULT")


class CaseRows(NamedTuple):
    """What :func:`real_rows` makes of a case's logs."""

    rows: list[RealtimeRun]  #: a row per stop
    pooled: dict[str, Any]  #: the timing pooled over its stops (the twin's input)
    #: frames on the plant's (or the ECU's) own messages that its log received: another
    #: sender's, by message name (:func:`~tools.study.realtime_timing.foreign_frames`)
    foreign: dict[str, int]


def real_rows(run: RealRun, interface: str, codec: Codec) -> CaseRows:
    """The results.json rows of a case's stops, its pooled timing and the other senders'
    frames on its nodes' messages. Only the plant's transmitted frames make a stop's trace
    and timing; its windows pair with the plant's stop results one to one.

    Raises
    ------
    RealtimeError
        No command reached the plant, no stop was found, or the stops in the plant's
        ``PLANT_STATE`` frames and in its results differ in number (they cannot be paired).
    """
    plant = read_records(run.plant_log, codec)
    ecu = read_records(run.ecu_log, codec)
    foreign = foreign_frames(plant, own_messages(codec, "PLANT"))
    foreign.update(foreign_frames(ecu, own_messages(codec, "ECU")))
    period_ns = int(codec.period_ns("WHEEL_SPEED") or 10_000_000)
    car = run.case.car()
    windows = stop_windows(plant, codec)
    stop_results = run.results.get("stops", [])
    if windows and len(windows) != len(stop_results):
        raise RealtimeError(
            f"{case_key(run.case)}: {len(windows)} stop(s) in its PLANT_STATE frames, "
            f"{len(stop_results)} in the plant's results ({run.plant_log}): not paired"
        )
    # The ECU process's commands as the plant received them (another sender's are not its).
    commands = sent_by(select(plant, "BRAKE_PRESSURE_CMD", is_rx=True),
                       select(ecu, "BRAKE_PRESSURE_CMD", is_rx=False))  # fmt: skip
    if not commands:
        raise RealtimeError(
            f"{case_key(run.case)}: the plant received no BRAKE_PRESSURE_CMD from the ECU process "
            f"(see {run.ecu_log.with_suffix('.txt')})"
        )
    rows: list[RealtimeRun] = []
    stops: list[WindowTiming] = []
    for index, (window, result) in enumerate(zip(windows, stop_results, strict=True), start=1):
        t0, t1 = window[0].t_ns, window[-1].t_ns
        measured = timing_of_window(plant, ecu, t0, t1, period_ns)
        stops.append(measured)
        timing = measured.timing
        end = StopEnd(result.get("stopping_distance_m"), result.get("stop_time_s"))
        trace, states = trace_from_log(window, commands, end, car, codec)
        ws_lost, ws_n = timing.ws_lost, timing.ws_sent_n
        name = f"realtime-{interface}"
        rejected = sum(result.get("rejected_commands", {}).values())
        rows.append(RealtimeRun(
            head=case_head(run.case, "realtime", f"{name}_stop{index}"),
            timing=RealTiming(
                name=name,
                period_s=timing.ws_sent.period_s,
                latency_s=timing.ws_delay.p50_s,
                jitter_s=timing.ws_received.jitter.p99_s,
                drop_rate=ws_lost / ws_n if ws_n else 0.0,
                bus_load=0.0, bus=True, quantize=True, quantized=True,
                interface=interface,
            ),
            stop=index,
            trace_source="PLANT_STATE",
            stopped=bool(result.get("completed")),
            metrics=stop_metrics(run.case, trace, states, car),
            measured_timing=timing,
            ecu_fault_status_frames=_status_faults(plant, ecu, codec, t0, t1),
            driver_fallback_s=float(result.get("driver_fallback_s", 0.0)),
            frames=RealFrames(
                sent=ws_n + timing.cmd_sent_n,
                received=ws_n - ws_lost + timing.cmd_sent_n - timing.cmd_lost,
                dropped=ws_lost + timing.cmd_lost,
                rejected=rejected,
                rejected_plant=rejected,
            ),
        ))  # fmt: skip
    if not rows:
        raise RealtimeError(f"{case_key(run.case)}: no stop found in {run.plant_log}")
    return CaseRows(rows, pool_timing(stops, period_ns), foreign)


def realtime_cases(args: argparse.Namespace) -> list[Stop]:
    """The cases of ``--cases`` (:func:`~tools.study.realtime_cases.parse_cases`) on the car
    of ``--wheel-sensor``, ``--vehicle-speed`` and ``--hydraulics``
    (:func:`~tools.study.realtime_cases.on_car`); RealtimeError for flags they refuse."""
    hydraulics = getattr(args, "hydraulics", None)
    return on_car(parse_cases(args.cases, valves=hydraulics == "valves"),
                  getattr(args, "wheel_sensor", None), getattr(args, "vehicle_speed", None),
                  hydraulics)  # fmt: skip


def usage_problem(args: argparse.Namespace) -> str | None:
    """The usage error of ``--realtime`` flags that cannot work, None if there is none (part of
    ``brake-study``'s check, before anything runs): an interface that does not cross
    processes, or what :func:`realtime_cases` refuses (``--cases`` items that do not parse or
    name a case twice, an actuator behind the valves)."""
    if args.interface in IN_PROCESS_INTERFACES:
        return (
            f"interface {args.interface!r} does not cross processes; use udp_multicast, "
            "socketcan or an adapter"
        )
    return refused_by(lambda: realtime_cases(args))


def run(args: argparse.Namespace) -> int:
    """``brake-study --realtime``: run the cases, write results.json rows and the report section;
    returns the exit code (0; 128 + the signal when a stop signal ended it after its first
    case, ``StopSignalError.exit_code``: the cases that finished are written,
    ``RealtimeMeta.stopped_by`` says so).

    Raises
    ------
    RealtimeError, vbus.errors.VbusError
        A bad configuration, a bus that cannot be opened (``BusConfigError``), an ``--out``
        that cannot be made or whose results.json cannot be added to, a run without data.
    vbus.cli_common.StopSignalError
        A stop signal (under :func:`vbus.cli_common.stop_signals_raise`) during the first case.
    """
    problem = usage_problem(args)  # (brake-study's check refuses it first, exit code 2)
    if problem is not None:
        raise RealtimeError(problem)
    cases = realtime_cases(args)
    stops = DEFAULT_STOPS if args.stops is None else args.stops
    if stops < 1:
        raise RealtimeError("--stops must be at least 1")
    existing_results(Path(args.out) / "results.json")  # one it cannot add to: refused now
    existing_report(Path(args.out) / "report.md")  # (likewise)
    # Open the bus once here: a bad interface or channel is one line before any process starts.
    # python-can logs its own ERROR line before raising; the user gets ours alone.
    can_log = logging.getLogger("can")
    level = can_log.level
    can_log.setLevel(logging.CRITICAL)
    try:
        open_bus_from_args(args).shutdown()
    finally:
        can_log.setLevel(level)
    out = make_output_dir(args.out, "logs/realtime")
    # A simulated study (or another --realtime) writing into the same --out would replace this
    # one's results.json, or have it replaced: the second is refused.
    with claimed_output_dir(out):
        return _run_cases(args, cases, stops, out)


def _run_cases(args: argparse.Namespace, cases: list[Stop], stops: int, out: Path) -> int:
    """The body of :func:`run`, ``out`` made and held: the cases, then results and report."""
    interface = args.interface or "configured"
    seed = 1 if args.seed is None else int(args.seed)
    logs = out / "logs" / "realtime"
    codec = Codec()
    bus = bus_flags(args)
    secoc: list[str] = []
    if getattr(args, "secoc_key", None) is not None:
        read_key(args.secoc_key)  # a bad key file is one line before any process starts
        secoc = ["--secoc-key", os.path.abspath(args.secoc_key)]
    started = time.monotonic()
    real_car = real_car_of(cases[0])  # the flags apply to every case alike
    car = "" if real_car is ABSENT else f" on a real car ({report_realtime.car_text(real_car)})"
    print(f"brake-study --realtime: {len(cases)} case(s) x {stops} stop(s){car} on {interface} "
          f"{args.channel or ''} -> {out}", file=sys.stderr)  # fmt: skip
    real: list[tuple[RealRun, CaseRows]] = []
    stopped: StopSignalError | None = None
    failed: RealtimeError | None = None  # a case that gave no measurement
    # The whole loop is the try: a signal raises wherever it lands, also in the line that
    # announces a case (a Ctrl-C prompted by it arrives there) or between two cases.
    try:
        for i, case in enumerate(cases, start=1):
            print(f"  [{i}/{len(cases)}] {case_key(case)} on the bus ...", file=sys.stderr,
                  flush=True)  # fmt: skip
            rr = run_real_case(case, bus, stops, logs, secoc=secoc)
            made = real_rows(rr, interface, codec)
            real.append((rr, made))
            for line in report_realtime.foreign_lines({case_key(case): made.foreign}):
                print(f"brake-study --realtime: warning: {line}", file=sys.stderr, flush=True)
    except StopSignalError as exc:
        # The case under way is no measurement (its processes were ended mid-stop); the
        # finished ones are, and minutes of a real bus are not thrown away with it: they are
        # written below (stop_signals_raise ignores the signals after the first).
        stopped = exc
    except RealtimeError as exc:
        failed = exc  # so for a case that gave none: the finished ones are written, then raised
    ended = stopped or failed
    if ended is not None:
        if not real:
            raise ended
        print(f"brake-study --realtime: {'error: ' if failed else ''}{ended} during case "
              f"{len(real) + 1}; writing the {len(real)} case(s) that finished",
              file=sys.stderr)  # fmt: skip
    # Simulations only after every real run: they would compete for the cores.
    all_rows: list[RealtimeRun | RealtimeSimRun] = []
    for rr, made in real:
        all_rows.append(twin_run(rr.case, made.pooled, interface, seed, logs, codec))
        all_rows += made.rows
    wall = time.monotonic() - started
    not_run = [case_key(c) for c in cases[len(real) :]]
    meta = RealtimeMeta(
        interface=interface,
        channel=args.channel,
        stops_per_case=stops,
        timeout_factor=TIMEOUT_FACTOR,
        seed=seed,
        wall_time_s=wall,
        cases=[
            RealtimeCaseRun(key=case_key(rr.case), plant_exit=rr.plant_rc, ecu_exit=rr.ecu_rc,
                            wall_s=rr.wall_s, pooled_timing=made.pooled,
                            plant_log=str(rr.plant_log.relative_to(out)),
                            ecu_log=str(rr.ecu_log.relative_to(out)),
                            foreign_frames=made.foreign)
            for rr, made in real
        ],
        stopped_by=stopped.signal_name if stopped else "error" if failed else ABSENT,
        cases_not_run=ABSENT if ended is None else not_run,
        error=ABSENT if failed is None else " ".join(str(failed).split()),
    )  # fmt: skip
    results = out / "results.json"
    doc = merge_results(results, all_rows, meta)
    write_text_atomic(results, json.dumps(doc, indent=1) + "\n")
    report = out / "report.md"
    old = existing_report(report)
    if not old:
        old = "# Chattering study: real bus\n"
    section = report_realtime.section(all_rows, meta)
    write_text_atomic(report, splice_section(old, section))
    for line in report_realtime.headline(all_rows):
        print(line, file=sys.stderr)
    if ended is not None:
        print(f"brake-study --realtime: {ended}: {len(real)} of {len(cases)} case(s) in "
              f"{wall:.1f} s; wrote {report}; not run: {', '.join(not_run)}",
              file=sys.stderr)  # fmt: skip
        if failed is not None:
            raise failed  # the study's error: line and exit code 1
        assert stopped is not None
        return stopped.exit_code
    print(f"brake-study --realtime: {len(cases)} case(s) in {wall:.1f} s; wrote {report}",
          file=sys.stderr)  # fmt: skip
    return 0
