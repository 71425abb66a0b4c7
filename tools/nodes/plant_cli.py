"""``brake-plant`` (also ``python -m plant``): the vehicle as a process on a python-can bus.

Runs one stop or a series of stops (``--stops N``) of the quarter car against whatever ECU is
on the bus, and prints one line per stop on stdout: stopping distance, stop time and the
closed-form limit (friction-limited with drag, ``plant.limits``). A stop that does not reach
4 km/h (``--max-stop-s`` or ``--timeout-s`` reached, or SIGINT/SIGTERM/SIGHUP/SIGQUIT while it
runs) is a ``NOT COMPLETED`` line that says why. Exit code 0 when every stop reached 4 km/h,
128 + the signal after a stop by one (130 SIGINT, 143 SIGTERM), 3 when a stop or the run timed
out, 1 with one ``error: ...`` line for a configuration that needs a file (a DBC, a SecOC key,
an output path) and does not work, a bus that is gone or a ``--log`` that could not be written
(a full disk: the stops run on unlogged, ``wall.log_error`` and ``wall.log_unwritten`` in the
results), 2 with argparse's usage, before anything runs or is written, for a flag value out of
its range or flags that do not go together (:func:`usage_problem`).

``--results FILE`` is rewritten between stops, atomically (a temporary file in the same
directory, then ``os.replace``), by this run alone (another given the same file is refused:
:func:`tools.common.output.claimed_output_file`), and always at the end. A save is made after
the first stop, then after the first stop once the previous one is written and 19 times its
duration has passed since it ended (:class:`tools.nodes.plant_results.StopSaves`): a writer
thread writes them while the stops run on (the run loop only encodes each stop once), and they
take at most a twentieth of the run's wall time, however long the run. A run killed at any
moment leaves the last complete version (``"stop_reason": null`` while the run goes on): every
stop finished up to the last save, losing at most the stops finished since (none while each save
takes under a nineteenth of a stop and its pause). A save between stops that fails (a full disk)
is one warning and does not end the series, a failing final save is the ``error:`` line, which
names the file and what it holds instead (this run's save after stop N, or none). Nothing
received ends the run (``vbus.wall``: undecodable datagrams, error/remote/FD frames and
interface errors are counted by kind, ``wall.rx_dropped`` in the
results, and frames the kernel dropped at the bus's socket, its buffer full, are
``wall.rx_kernel_dropped``: null where not measurable; the frames waiting on the bus when
the run ends are logged, not handled, ``wall.rx_drained_at_stop``); a bus on which every
receive fails for 2 s ends it with ``"stop_reason": "bus gone"``, the reason in
``"stop_detail"``, and the stop in progress recorded as not completed. An exception that
ends the run (the ``error:`` line) is written too, ``"stop_reason": "error"`` with the message
in ``"stop_detail"`` and the stops finished before it: a file left saying ``null`` would say
the run is still going. A run that never began (the bus or the log would not open) leaves an
existing ``--results`` file as it was.

A series of stops is one node on the bus, :class:`tools.nodes.stop_series.StopSeries`. Its
first stop waits for a ready ECU (:mod:`tools.common.ecu_readiness`: a run of E2E-consistent
``ECU_STATUS`` frames and, with ``--secoc-key``, an authenticated ``BRAKE_PRESSURE_CMD``); the
status frames it rejected are in the results (``rejected_status``) and on stderr.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from dbc.codec import Codec
from dbc.secoc import SecOcContext
from plant.actuator import ActuatorParams
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.hydraulics import AUTHORITIES
from plant.instruments import HYDRAULICS, VEHICLE_SPEED_SOURCES, WHEEL_SENSORS
from plant.limits import road_actuator_limited_stopping_distance_m, road_min_stopping_distance_m
from plant.params import VehicleParams
from plant.road import Road
from plant.vehicle import STOP_SPEED_M_S
from tools.common.cli_args import (
    WHEEL_SPEED_PERIOD_MS,
    actuator_unused,
    add_actuator_argument,
    float_range,
    non_negative_float,
    non_negative_seconds,
    positive_float,
    positive_int,
    positive_seconds,
    refused_by,
    wheel_speed_period_ms,
)
from tools.common.ecu_readiness import READY_STATUS_FRAMES
from tools.common.output import claimed_output_file
from tools.common.presets import ACTUATORS, ROADS, make_road_of
from tools.nodes import plant_results
from tools.nodes.config import ConfigError, add_dbc_argument, host_node, load_codec, node_parser
from tools.nodes.stop_series import REASON_TIMEOUT, StopResult, StopSeries, result_line
from tools.nodes.stop_warnings import StopLateness, run_warnings
from vbus.cli_common import StopRequest, check_output_paths, failed_run_exit, run_command, say
from vbus.errors import VbusError, one_line
from vbus.secoc_store import SecOcPersistence, add_secoc_key_argument, secoc_from_args
from vbus.wall import BUS_GONE, MAX_DURATION, STOPPED, WallRunner, WallStats

#: ``"stop_reason"`` of a ``--results`` file whose run an exception ended.
STOP_REASON_ERROR = "error"

PROG = "brake-plant"
_MS = 1_000_000
#: --change-m's default [m]: where a split road changes surface, from the start.
CHANGE_M = 15.0
_S = 1_000_000_000

#: Exit code when a stop or the run timed out.
EXIT_INCOMPLETE = 3

#: Highest --speed-kmh: far above any car, and the closed-form limits stay well-behaved.
MAX_SPEED_KMH = 400.0


def driver_pressure_max_bar(codec: Codec) -> float:
    """The DBC's maximum of ``BRAKE_DEMAND.DriverPressure`` (the plant sends the pedal in it)."""
    signal = codec.database.get_message_by_name("BRAKE_DEMAND").get_signal_by_name("DriverPressure")
    if signal.maximum is None:
        raise ConfigError("BRAKE_DEMAND.DriverPressure needs a maximum in the DBC")
    return float(signal.maximum)


#: Highest --driver-pressure-bar: the shipped DBC's range of BRAKE_DEMAND.DriverPressure (a
#: ``--dbc`` with a lower one is checked against its own when loaded).
MAX_DRIVER_PRESSURE_BAR = driver_pressure_max_bar(Codec())


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``brake-plant`` (pure: builds the parser, parses nothing)."""
    parser = node_parser(
        PROG,
        "The quarter-car plant as a CAN node: runs braking stops against the ECU on the bus "
        "and reports each stopping distance.",
    )
    stop = parser.add_argument_group("stops")
    stop.add_argument("--road", choices=sorted(ROADS), default="dry", help="surface (dry)")
    stop.add_argument(
        "--change-m",
        type=positive_float,
        default=CHANGE_M,
        help="where dry-ice / ice-dry change surface, distance from the start (15 m)",
    )
    stop_kmh = STOP_SPEED_M_S * 3.6
    stop.add_argument(
        "--speed-kmh",
        # Above the speed where a stop ends, or there would be no stop to run.
        type=float_range(stop_kmh, MAX_SPEED_KMH, low_open=True),
        default=80.0,
        help=f"initial speed, above {stop_kmh:g} (where a stop ends) and at most "
        f"{MAX_SPEED_KMH:g} km/h (80 km/h)",
    )
    add_actuator_argument(
        stop,
        sorted(ACTUATORS),
        "table2",
        "hydraulic lag of --hydraulics lag: table2 τ = 0.3 s (the paper), fast τ = 0.03 s (table2)",
    )
    stop.add_argument(
        "--driver-pressure-bar",
        type=float_range(0.0, MAX_DRIVER_PRESSURE_BAR, low_open=True),
        default=150.0,
        help=f"the driver's pedal pressure, at most {MAX_DRIVER_PRESSURE_BAR:g} bar (150 bar: "
        "1500 Nm at kb = 10, the actuator saturates)",
    )
    stop.add_argument(
        "--ramp-s",
        type=non_negative_float,
        default=0.0,
        help="pedal rise time (0: a step at the start)",
    )
    stop.add_argument(
        "--hydraulics-authority",
        choices=AUTHORITIES,
        default="conventional",
        help="conventional: the ABS modulator holds or dumps, the wheel pressure never exceeds "
        "the driver's; brake-by-wire: the ECU's command is applied even above the driver's. "
        "Either way the hydraulics follow the driver when the ECU hands back (AbsActive 0) or "
        "its commands time out (conventional)",
    )
    stop.add_argument(
        "--hydraulics",
        choices=HYDRAULICS,
        default="lag",
        help="lag: the first-order actuator of --actuator (the paper's); valves: the ABS "
        "modulator's inlet/outlet valves realise the pressure command (orifice flow, caliper "
        "curve, dead time, minimum on-time, accumulator and return pump; conventional "
        "authority only; an --actuator with it is an error) (lag)",
    )
    stop.add_argument(
        "--wheel-sensor",
        choices=WHEEL_SENSORS,
        default="ideal",
        help="ideal: WheelSpeed is the true wheel speed; tone-wheel: what a 48-tooth tone "
        "wheel's edge-timing interface measures (pitch error, few edges at low speed) (ideal)",
    )
    stop.add_argument(
        "--vehicle-speed",
        choices=VEHICLE_SPEED_SOURCES,
        default="measured",
        help="measured: VehicleSpeed is the true speed (an oracle sensor); estimated: no such "
        "sensor (VehicleSpeedValid 0) and LONG_ACCEL carries an accelerometer for the ECU's "
        "estimator; give the ECU the same (measured)",
    )
    stop.add_argument(
        "--stops", type=positive_int, default=1, help="number of stops in the series (1)"
    )
    stop.add_argument(
        "--pause-s", type=non_negative_seconds, default=1.0, help="standstill between stops (1 s)"
    )
    stop.add_argument(
        "--max-stop-s",
        type=positive_seconds,
        default=60.0,
        help="a stop not done by then fails (60 s)",
    )
    wire = parser.add_argument_group("wire and run")
    ws_low, ws_high = WHEEL_SPEED_PERIOD_MS
    wire.add_argument(
        "--wheel-speed-period-ms",
        type=wheel_speed_period_ms,
        default=None,
        help=f"WHEEL_SPEED period, {ws_low:g}-{ws_high:g} ms (the DBC's 10 ms); give the ECU "
        "the same",
    )
    wire.add_argument(
        "--command-timeout-factor",
        type=positive_int,
        default=4,
        help="fall back to the driver's pressure after this many command periods without a "
        "valid BRAKE_PRESSURE_CMD (4 x 10 ms); raise it on a host that stalls",
    )
    wire.add_argument(
        "--wait-ecu-s",
        type=non_negative_seconds,
        default=10.0,
        help="before the first stop, stand parked (0 km/h, pedal released) until the ECU is "
        f"ready: {READY_STATUS_FRAMES} ECU_STATUS frames in a row with a valid E2E CRC and "
        "alive counter, each STANDBY or ACTIVE, and with --secoc-key an authenticated "
        "BRAKE_PRESSURE_CMD too; at most this long, then start anyway (the hydraulics then "
        "follow the driver's pressure); 0: start at once (10 s). Without --secoc-key the "
        "ECU's identity cannot be proven (ECU_STATUS carries no MAC): E2E stops a one-off "
        "or replayed frame, not a forger sending a consistent status stream",
    )
    wire.add_argument(
        "--timeout-s",
        type=positive_seconds,
        default=None,
        help="end the whole run after this many seconds (default: wait + stops x max-stop-s)",
    )
    wire.add_argument("--results", metavar="FILE", help="write the stops' results as JSON")
    add_dbc_argument(wire)
    add_secoc_key_argument(wire)
    return parser


# ---------------------------------------------------------------------------- configuration
def make_road(name: str, change_m: float) -> Road:
    """The plant's road: a named surface of :data:`tools.common.presets.ROADS`, changing at
    ``change_m`` if it changes."""
    return make_road_of(name, change_m=change_m)


def plant_config(args: argparse.Namespace) -> PlantConfig:
    """The :class:`PlantConfig` of one stop as the flags describe it (their argparse types
    have checked the ranges; ConfigError: ``--change-m`` on a road of one surface)."""
    if args.change_m != CHANGE_M and ROADS[args.road][1] is None:
        raise ConfigError(
            f"--change-m is where dry-ice or ice-dry changes surface; --road {args.road} has one"
        )
    ms = args.wheel_speed_period_ms
    period_ns = None if ms is None else round(ms * _MS)
    return PlantConfig(
        vehicle=VehicleParams(),
        actuator=ACTUATORS[args.actuator](),
        road=make_road(args.road, args.change_m),
        initial_speed_m_s=args.speed_kmh / 3.6,
        driver=PanicStop(pressure_bar=args.driver_pressure_bar, ramp_s=args.ramp_s),
        wheel_speed_period_ns=period_ns,
        max_duration_ns=round(args.max_stop_s * _S),
        command_timeout_factor=args.command_timeout_factor,
        hydraulics_authority=args.hydraulics_authority,
        wheel_sensor=args.wheel_sensor,
        vehicle_speed=args.vehicle_speed,
        hydraulics=args.hydraulics,
    )


def usage_problem(args: argparse.Namespace) -> str | None:
    """``brake-plant``'s check (:func:`vbus.cli_common.parse_checked`): the usage error of flags
    that do not go together, None if there are none: an ``--actuator`` behind the valves
    (:func:`tools.common.cli_args.actuator_unused`), or what :func:`plant_config`, built from
    the flags alone, refuses (``--change-m`` on a road of one surface, the valves with the
    brake-by-wire authority). The DBC's range of the pedal is checked once it is loaded."""
    return actuator_unused(args) or refused_by(lambda: plant_config(args))


def closed_form_limit_m(road: str, change_m: float, vehicle: VehicleParams, v0_m_s: float) -> float:
    """Shortest possible stop from ``v0`` to 4 km/h: peak friction all the way, with drag.

    :func:`plant.limits.road_min_stopping_distance_m` on the road :func:`make_road` builds: on a
    split road the first surface's closed form up to ``change_m``, the second's from the speed
    reached there.
    """
    return road_min_stopping_distance_m(make_road(road, change_m), vehicle, v0_m_s, STOP_SPEED_M_S)


def actuator_limit_m(
    road: str, change_m: float, vehicle: VehicleParams, actuator: ActuatorParams, v0_m_s: float
) -> float:
    """Shortest stop behind the actuator's lag on the same road
    (:func:`plant.limits.road_actuator_limited_stopping_distance_m`)."""
    return road_actuator_limited_stopping_distance_m(
        make_road(road, change_m), vehicle, actuator, v0_m_s, STOP_SPEED_M_S
    )


# ---------------------------------------------------------------------------- main
def _body(args: argparse.Namespace, stop: StopRequest) -> int:
    # Another brake-plant saving into the same --results would replace these at every save.
    with claimed_output_file(args.results, "--results"):
        return _series_body(args, stop)


def _series_body(args: argparse.Namespace, stop: StopRequest) -> int:
    codec = load_codec(args.dbc)
    pressure_max = driver_pressure_max_bar(codec)
    if args.driver_pressure_bar > pressure_max:
        raise ConfigError(
            f"--driver-pressure-bar {args.driver_pressure_bar:g} is above the DBC's range of "
            f"BRAKE_DEMAND.DriverPressure (at most {pressure_max:g} bar)"
        )
    config = plant_config(args)
    timeout_s = args.timeout_s
    if timeout_s is None:
        timeout_s = args.wait_ecu_s + args.stops * (args.max_stop_s + args.pause_s) + 1.0
    check_output_paths(args, "results")
    with secoc_from_args(args, codec, PROG, ["BRAKE_DEMAND"], ["BRAKE_PRESSURE_CMD"]) as secoc:
        return _run_series(args, stop, codec, config, timeout_s, secoc)


def _run_series(
    args: argparse.Namespace,
    stop: StopRequest,
    codec: Codec,
    config: PlantConfig,
    timeout_s: float,
    secoc: tuple[SecOcContext, SecOcPersistence] | None,
) -> int:
    """The series of stops on the bus, its results and exit code (``secoc`` open)."""
    v0 = config.initial_speed_m_s
    limit_m = closed_form_limit_m(args.road, args.change_m, config.vehicle, v0)
    # The actuator-limited bound is the first-order lag's: behind the valves (another build
    # law) it would not be a bound, so none is claimed.
    act_limit_m = (
        None
        if args.hydraulics == "valves"
        else actuator_limit_m(args.road, args.change_m, config.vehicle, config.actuator, v0)
    )

    runner: list[WallRunner] = []

    def results(stats: WallStats | None) -> dict[str, Any]:
        """The results file: ``stats`` None while the run goes on."""
        if stats is None and runner:
            runner[0].count_kernel_drops()  # the counts so far, into the statistics saved
            runner[0].count_echoes()
        live = stats if stats is not None else (runner[0].stats if runner else None)
        return {
            "settings": {
                "road": args.road,
                "change_m": args.change_m,
                "speed_kmh": args.speed_kmh,
                "actuator": None if args.hydraulics == "valves" else args.actuator,  # (unused)
                "driver_pressure_bar": args.driver_pressure_bar,
                "ramp_s": args.ramp_s,
                "hydraulics_authority": args.hydraulics_authority,
                "hydraulics": args.hydraulics,
                "wheel_sensor": args.wheel_sensor,
                "vehicle_speed": args.vehicle_speed,
                # The period used, also when the DBC's default (no flag) gave it.
                "wheel_speed_period_ms": series.wheel_speed_period_ns / _MS,
                "stops": args.stops,
            },
            "closed_form_limit_m": limit_m,
            "actuator_limited_m": act_limit_m,
            "completed": sum(r.completed for r in series.results),
            # None: the run had not ended when this was written.
            "stop_reason": None if stats is None else stats.stop_reason,
            "stop_detail": None if stats is None else stats.stop_detail or None,
            "stops": [vars(r) for r in series.results],
            # The whole run's (each stop's share is in its "rejected_status").
            "rejected_status": dict(series.readiness.status_rejected),
            "rejected_commands_between_stops": dict(series.readiness.commands_rejected),
            # Another sender's frames on our ids (the stops' "foreign_on_own_ids" and parked).
            "foreign_on_own_ids": series.foreign_on_own_ids,
            "wall": None if live is None else plant_results.wall_summary(live),
        }

    lateness = StopLateness()

    saves: list[plant_results.StopSaves] = []  # the saves between stops (made with the series)

    def say_warning(line: str | None) -> None:
        if line is not None:
            say(f"{PROG}: warning: {line}")

    def report(result: StopResult) -> None:
        if runner:
            lateness.mark(result, runner[0].stats, series.wheel_speed_period_ns)
        print(result_line(result, limit_m, act_limit_m), flush=True)
        if args.results is not None and not series.finished:
            # A full disk must not end the series: the stops run on, the file keeps its last
            # version, and the save at the end (which raises) is tried as always.
            say_warning(saves[0].warning(ended=False))
            if saves[0].due():  # every finished stop, as it ends, while a save is due
                saves[0].save(results(None), result.index)

    series = StopSeries(
        config,
        args.stops,
        round(args.pause_s * _S),
        round(args.wait_ecu_s * _S),
        codec,
        on_result=report,
        secoc=None if secoc is None else secoc[0],
        on_start=lambda: lateness.start(runner[0].stats) if runner else None,
    )
    if args.results is not None:
        saves.append(plant_results.StopSaves(args.results))

    try:
        stats = host_node(
            series,
            args,
            stop,
            secoc,
            prog=PROG,
            stop_when=lambda: series.finished,
            max_duration_ns=round(timeout_s * _S),
            on_runner=runner.append,
        )
    except Exception as exc:
        # A run that never began (the bus or the log would not open) leaves an existing
        # --results as it was: it ran nothing to replace it with.
        if args.results is not None and not runner:
            say(f"{PROG}: the run never began: --results {args.results} left as it was")
        elif args.results is not None:
            ended = results(None)
            ended["stop_reason"], ended["stop_detail"] = STOP_REASON_ERROR, one_line(exc)
            held, _ = saves[0].before_final()  # (the final save is the last write)
            try:
                plant_results.write_results(args.results, ended)
            except OSError as save_error:  # the error that ended the run is the one to report
                line = plant_results.unsaved_line(args.results, save_error, held)
                say(f"{PROG}: warning: {line}")
        raise
    # A stop still running when the run ends is reported, not dropped (the series is inert
    # after, and a finished series has no stop running).
    if stats.stop_reason == STOPPED:
        series.end(f"stopped by {stop.signal_name}" if stop.signal_name else "stopped")
    elif stats.stop_reason == MAX_DURATION:
        series.end(REASON_TIMEOUT)
    elif stats.stop_reason == BUS_GONE:
        series.end(f"{BUS_GONE}: {stats.stop_detail}")
    done = sum(r.completed for r in series.results)
    rejected = series.readiness.rejections()
    if rejected is not None:
        say(f"{PROG}: {rejected}")
    for warning in run_warnings(series, stats, args.wait_ecu_s):
        say(f"{PROG}: warning: {warning}")
    if args.results is not None:
        held, failed_save = saves[0].before_final()  # (the final save is the last write)
        say_warning(failed_save)
        try:
            plant_results.write_results(args.results, results(stats))
        except OSError as exc:
            raise VbusError(plant_results.unsaved_line(args.results, exc, held)) from exc
        saves[0].raise_broken()
    failed = failed_run_exit(stats, args, PROG)
    if failed is not None:
        return failed
    if stats.stop_reason == STOPPED:
        say(f"{PROG}: stopped: {done} of {series.stops} stops completed")
        return stop.interrupted_exit_code or 0  # (128 + the signal; a stop by code: 0)
    if done < series.stops:
        say(f"{PROG}: {done} of {series.stops} stops completed ({stats.stop_reason})")
        return EXIT_INCOMPLETE
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``brake-plant``; returns the exit code (module docstring)."""
    return run_command(build_parser(), _body, argv, check=usage_problem)
