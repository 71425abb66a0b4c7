"""``brake-plant`` (also ``python -m plant``): the vehicle as a process on a python-can bus.

Runs one stop or a series of stops (``--stops N``) of the quarter car against whatever ECU is
on the bus, and prints one line per stop on stdout: stopping distance, stop time and the
closed-form limit (friction-limited with drag, ``plant.limits``). A stop that does not reach
4 km/h (``--max-stop-s`` or ``--timeout-s`` reached, or SIGINT/SIGTERM/SIGHUP/SIGQUIT while it
runs) is a ``NOT COMPLETED`` line that says why. Exit code 0 when every stop reached 4 km/h (or
after a clean stop by a signal), 3 when a stop or the whole run timed out, 1 with one
``error: ...`` line for a bad configuration or a bus that is gone, 2 with argparse's usage for a
flag value out of its range.

``--results FILE`` is rewritten after every stop, atomically (a temporary file in the same
directory, then ``os.replace``): a run killed at any moment leaves the last complete version,
with every stop finished so far (``"stop_reason": null`` while the run goes on). Nothing
received ends the run (``vbus.wall``: undecodable datagrams, error/remote/FD frames and
interface errors are counted by kind, ``wall.rx_dropped`` in the results); a bus on which every
receive fails for 2 s ends it with ``"stop_reason": "bus gone"``, the reason in
``"stop_detail"``, and the stop in progress recorded as not completed.

A series is hosted as one node, :class:`StopSeries`, on one bus and one log: each stop is a
fresh :class:`plant.node.PlantNode` whose time is shifted to the instant the stop starts.
Between stops the car stands still with the pedal released for ``--pause-s``, and the plant
keeps publishing ``WHEEL_SPEED`` (0 m/s) and ``BRAKE_DEMAND`` (0 bar) with alive counters that
run on across stops: a silent pause, or counters restarting at 0, would make the ECU's receive
supervision fail (timeout, counter jump) and the next stop would begin with the ECU in FAULT.
A released pedal resets the ECU's controller, so every stop of a series starts alike.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cantools.database
from cantools.database.can import Database

from dbc.codec import Codec
from dbc.errors import FrameError
from dbc.frame import Frame
from dbc.schedule import cycle_time_ns
from dbc.secoc import SecOcContext
from plant.actuator import ActuatorParams
from plant.driver import PanicStop
from plant.hydraulics import AUTHORITIES
from plant.limits import road_actuator_limited_stopping_distance_m, road_min_stopping_distance_m
from plant.node import PlantConfig, PlantNode, TraceSample
from plant.params import VehicleParams
from plant.road import Road, constant
from plant.road import step as road_step
from plant.tyre import PaperFriction
from plant.vehicle import STOP_SPEED_M_S
from tools.cli_args import (
    WHEEL_SPEED_PERIOD_MS,
    float_range,
    non_negative_float,
    positive_float,
    positive_int,
    wheel_speed_period_ms,
)
from vbus.cli_common import (
    StopRequest,
    add_bus_arguments,
    add_scheduling_arguments,
    bus_gone_exit,
    check_output_paths,
    run_cli,
    run_node,
    say,
    warn_in_process_bus,
)
from vbus.secoc_store import (
    SecOcHost,
    add_secoc_key_argument,
    secoc_from_args,
    warn_unauthenticated,
)
from vbus.wall import BUS_GONE, WallRunner, WallStats

PROG = "brake-plant"
_MS = 1_000_000
_S = 1_000_000_000

#: Road name -> (μ0 from the start, μ0 after ``--change-m`` or None): the paper's surfaces.
ROADS: dict[str, tuple[float, float | None]] = {
    "dry": (0.85, None),
    "icy": (0.2, None),
    "dry-ice": (0.85, 0.2),
    "ice-dry": (0.2, 0.85),
}
ACTUATORS = {"table2": ActuatorParams.table2, "fast": ActuatorParams.fast}
#: Messages whose alive counter the series keeps running across stops.
_COUNTED = ("WHEEL_SPEED", "BRAKE_DEMAND")

#: Exit code when a stop or the run timed out.
EXIT_INCOMPLETE = 3

#: Highest --speed-kmh: far above any car, and the closed-form limits stay well-behaved.
MAX_SPEED_KMH = 400.0

#: Why a stop did not complete (``StopResult.incomplete_reason``, the NOT COMPLETED line).
REASON_MAX_STOP = "--max-stop-s reached"
REASON_TIMEOUT = "--timeout-s reached"


class ConfigError(ValueError):
    """A flag value that cannot work (one line for the user)."""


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
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="The quarter-car plant as a CAN node: runs braking stops against the ECU "
        "on the bus and reports each stopping distance.",
    )
    add_bus_arguments(parser)
    add_scheduling_arguments(parser)
    stop = parser.add_argument_group("stops")
    stop.add_argument("--road", choices=sorted(ROADS), default="dry", help="surface (dry)")
    stop.add_argument(
        "--change-m",
        type=positive_float,
        default=15.0,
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
    stop.add_argument(
        "--actuator",
        choices=sorted(ACTUATORS),
        default="table2",
        help="hydraulic lag: table2 τ = 0.3 s (the paper), fast τ = 0.03 s (table2)",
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
        "--stops", type=positive_int, default=1, help="number of stops in the series (1)"
    )
    stop.add_argument(
        "--pause-s", type=non_negative_float, default=1.0, help="standstill between stops (1 s)"
    )
    stop.add_argument(
        "--max-stop-s",
        type=positive_float,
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
        type=non_negative_float,
        default=10.0,
        help="before the first stop, stand parked (0 km/h, pedal released) until an ECU "
        "reports STANDBY or ACTIVE, at most this long, then start anyway (the hydraulics then "
        "follow the driver's pressure); 0: start at once (10 s)",
    )
    wire.add_argument(
        "--timeout-s",
        type=positive_float,
        default=None,
        help="end the whole run after this many seconds (default: wait + stops x max-stop-s)",
    )
    wire.add_argument("--results", metavar="FILE", help="write the stops' results as JSON")
    wire.add_argument("--dbc", metavar="FILE", help="a DBC to use instead of the shipped one")
    add_secoc_key_argument(wire)
    return parser


# ---------------------------------------------------------------------------- configuration
def load_codec(path: str | None) -> Codec:
    """The codec of ``path`` (a DBC file) or of the shipped ``brake.dbc``."""
    if path is None:
        return Codec()
    try:
        database = cantools.database.load_file(path, database_format="dbc", strict=True)
    except Exception as exc:  # cantools raises OSError, ParseError, UnicodeError, ...
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ConfigError(f"cannot read DBC {path!r}: {reason}") from exc
    if not isinstance(database, Database):
        raise ConfigError(f"{path!r} is not a CAN database")
    return Codec(database)


def make_road(name: str, change_m: float) -> Road:
    """The plant's road: a named surface, or a change of surface at ``change_m``."""
    first, after = ROADS[name]
    if after is None:
        return constant(PaperFriction(mu0=first))
    return road_step(PaperFriction(mu0=first), PaperFriction(mu0=after), change_m, "distance")


def plant_config(args: argparse.Namespace) -> PlantConfig:
    """The :class:`PlantConfig` of one stop as the flags describe it (their argparse types
    have checked the ranges)."""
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
    )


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


# ---------------------------------------------------------------------------- the series node
@dataclass
class StopResult:
    """One stop of a series (SI units; times of the plant's physics)."""

    index: int
    completed: bool
    stopping_distance_m: float | None
    stop_time_s: float | None
    distance_at_end_m: float
    speed_at_end_m_s: float
    commands_accepted: int
    rejected_commands: dict[str, int]
    driver_fallback_s: float
    started_at_s: float
    ecu_ready_at_start: bool
    #: Why the stop did not complete (:data:`REASON_MAX_STOP`, :data:`REASON_TIMEOUT`,
    #: ``"stopped by SIGINT"``, ...); None when it did.
    incomplete_reason: str | None = None


@dataclass
class _Running:
    node: PlantNode
    start_ns: int
    fallback_s: list[float] = field(default_factory=lambda: [0.0])


class StopSeries:
    """A series of stops as one node (module docstring); the Node protocol of ``vbus``.

    Parameters
    ----------
    config
        The configuration of every stop.
    stops
        Number of stops.
    pause_ns
        Standstill between two stops.
    wait_ecu_ns
        Before the first stop, wait at most this long for an ``ECU_STATUS`` frame (0: don't).
    codec
        Shared codec.
    on_result
        Called with each :class:`StopResult` as the stop ends (printing, saving).
    secoc
        SecOC on: every stop's node verifies commands with it, and the series secures the
        ``BRAKE_DEMAND`` it sends (renumbered or parked) with its one transmitter, so the
        freshness value runs on across stops as the alive counters do.
    """

    def __init__(
        self,
        config: PlantConfig,
        stops: int,
        pause_ns: int,
        wait_ecu_ns: int,
        codec: Codec,
        on_result: Any = None,
        secoc: SecOcContext | None = None,
    ) -> None:
        self.config = config
        self._secoc = secoc
        demand_spec = codec.secoc_spec("BRAKE_DEMAND")
        self._demand_tx = (
            None if secoc is None or demand_spec is None else secoc.transmitter(demand_spec)
        )
        self.stops = stops
        self._pause_ns = pause_ns
        self._codec = codec
        self._on_result = on_result
        self._status_id = (codec.frame_id("ECU_STATUS"), False)
        self._counters = dict.fromkeys(_COUNTED, 0)
        # The periods every stop's PlantNode publishes at, so the pauses keep the same rate.
        self._periods = {
            "WHEEL_SPEED": cycle_time_ns(codec, "WHEEL_SPEED", config.wheel_speed_period_ns),
            "BRAKE_DEMAND": cycle_time_ns(codec, "BRAKE_DEMAND", config.brake_demand_period_ns),
        }
        self.results: list[StopResult] = []
        self._ended = False
        self.ecu_ready = False
        self._running: _Running | None = None
        # While waiting or pausing: when the next stop starts and when parked frames are due.
        self._start_at_ns: int | None = wait_ecu_ns if wait_ecu_ns > 0 else 0
        self._waiting = wait_ecu_ns > 0
        # While waiting the car stands parked on the wire: an ECU left in FAULT by an earlier
        # plant recovers on these frames before the first stop, instead of during it.
        self._parked_due: dict[str, int] | None = (
            dict.fromkeys(_COUNTED, 0) if self._waiting else None
        )
        self._ecu_ready_at_start = False

    # ------------------------------------------------------------------ status
    @property
    def finished(self) -> bool:
        """True after the last stop, or once :meth:`end` was called."""
        return self._ended or len(self.results) >= self.stops

    @property
    def wheel_speed_period_ns(self) -> int:
        """The ``WHEEL_SPEED`` period the series publishes at: the configured one, else the
        DBC's."""
        return self._periods["WHEEL_SPEED"]

    @property
    def running(self) -> PlantNode | None:
        """The plant node of the stop in progress."""
        return None if self._running is None else self._running.node

    # ------------------------------------------------------------------ node protocol
    def next_deadline_ns(self) -> int | None:
        """The running stop's deadline (shifted), or the next parked frame / stop start."""
        if self.finished:
            return None
        run = self._running
        if run is not None:
            inner = run.node.next_deadline_ns()
            return None if inner is None else inner + run.start_ns
        deadlines = [] if self._start_at_ns is None else [self._start_at_ns]
        if self._parked_due is not None:
            deadlines += self._parked_due.values()
        return min(deadlines) if deadlines else None

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Run the stop in progress, or publish the standstill and start the next stop."""
        run = self._running
        if run is not None:
            out = self._recount(run.node.on_tick(now_ns - run.start_ns))
            self._check_finished(now_ns)
            return out
        out = self._parked(now_ns)
        if self._start_at_ns is not None and now_ns >= self._start_at_ns:
            out += self._start(now_ns)
        return out

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Give the running stop its commands; note the ECU's status frames."""
        if (frame.arbitration_id, frame.is_extended_id) == self._status_id:
            self.ecu_ready = self._ecu_ready(frame)
            if self._waiting and self.ecu_ready:
                return self._start(now_ns)
        run = self._running
        if run is None:
            return []
        out = self._recount(run.node.on_frame(frame, now_ns - run.start_ns))
        self._check_finished(now_ns)
        return out

    def end(self, reason: str) -> None:
        """The run is over: record the stop in progress, if any, as not completed for
        ``reason`` (reported through ``on_result`` like a stop that ran out of
        ``--max-stop-s``); nothing runs after."""
        run = self._running
        self._ended = True
        self._start_at_ns = None
        self._parked_due = None
        if run is not None:
            self._record(run, reason)

    # ------------------------------------------------------------------ internals
    def _ecu_ready(self, frame: Frame) -> bool:
        """An ECU_STATUS of an ECU that supervises us healthily (STANDBY or ACTIVE)."""
        try:
            state = self._codec.decode(frame).signals.get("EcuState")
        except FrameError:
            return False  # a corrupt status says nothing; the next one will
        return state in ("STANDBY", "ACTIVE")

    def _start(self, now_ns: int) -> list[Frame]:
        self._waiting = False
        self._start_at_ns = None
        self._parked_due = None
        fallback = [0.0]
        node_ref: list[PlantNode] = []
        last_t = [0.0]

        def trace(sample: TraceSample) -> None:
            # Time the hydraulics followed the driver because no valid command held (ECU
            # absent, restarting or late), judged at mid-step, where the segment cut it.
            mid_ns = round(0.5 * (last_t[0] + sample.t_s) * 1e9)
            if not node_ref[0].command_active(mid_ns):
                fallback[0] += sample.t_s - last_t[0]
            last_t[0] = sample.t_s

        node = PlantNode(self.config, codec=self._codec, trace=trace, secoc=self._secoc)
        node_ref.append(node)
        self._running = _Running(node, now_ns, fallback)
        self._ecu_ready_at_start = self.ecu_ready
        out = self._recount(node.on_tick(0))
        self._check_finished(now_ns)
        return out

    def _check_finished(self, now_ns: int) -> None:
        run = self._running
        if run is None or not run.node.finished:
            return
        # A finished node without a stopping distance ran out of its time (--max-stop-s).
        self._record(run, None if run.node.stopping_distance_m is not None else REASON_MAX_STOP)
        if not self.finished:
            # Strictly after now: a runner that just ticked at now_ns wants a later deadline.
            self._start_at_ns = now_ns + max(self._pause_ns, 1)
            self._parked_due = dict.fromkeys(_COUNTED, now_ns + 1)

    def _record(self, run: _Running, incomplete_reason: str | None) -> None:
        """The stop of ``run`` is over: its result, kept and handed to ``on_result``."""
        node = run.node
        result = StopResult(
            index=len(self.results) + 1,
            completed=incomplete_reason is None,
            stopping_distance_m=node.stopping_distance_m,
            stop_time_s=node.stop_time_s,
            distance_at_end_m=node.state.distance_m,
            speed_at_end_m_s=node.state.v_m_s,
            commands_accepted=node.commands_accepted,
            rejected_commands=dict(node.rejected),
            driver_fallback_s=run.fallback_s[0],
            started_at_s=run.start_ns / 1e9,
            ecu_ready_at_start=self._ecu_ready_at_start,
            incomplete_reason=incomplete_reason,
        )
        self.results.append(result)
        self._running = None
        if self._on_result is not None:
            self._on_result(result)

    def _parked(self, now_ns: int) -> list[Frame]:
        due = self._parked_due
        if due is None:
            return []
        out: list[Frame] = []
        for name in _COUNTED:
            if now_ns < due[name]:
                continue
            period = self._periods[name]
            due[name] += ((now_ns - due[name]) // period + 1) * period
            if name == "WHEEL_SPEED":
                signals: dict[str, float | int | str] = {
                    "WheelSpeed": 0.0,
                    "VehicleSpeed": 0.0,
                    "WheelSpeedValid": 1,
                    "VehicleSpeedValid": 1,
                }
            else:
                signals = {"DriverPressure": 0.0, "PedalPressed": 0}
            self._append_secured(out, name, self._codec.encode(name, signals, self._counters[name]))
            self._counters[name] += 1
        return out

    def _append_secured(self, out: list[Frame], name: str, frame: Frame) -> None:
        """Append `frame`, secured first if it is a BRAKE_DEMAND and SecOC is on (a frame
        without a freshness value left is not sent: counted by the transmitter)."""
        tx = self._demand_tx
        if tx is None or name != "BRAKE_DEMAND":
            out.append(frame)
            return
        secured = tx.secure(frame)
        if secured is not None:
            out.append(secured)

    def _recount(self, frames: list[Frame]) -> list[Frame]:
        """Re-encode the stop's protected frames with the series' running alive counters."""
        out: list[Frame] = []
        for frame in frames:
            name = self._codec.message_name(frame.arbitration_id)
            if name not in self._counters:
                out.append(frame)
                continue
            decoded = self._codec.decode(frame)
            renumbered = self._codec.encode(name, decoded.signals, self._counters[name])
            self._append_secured(out, name, renumbered)
            self._counters[name] += 1
        return out


# ---------------------------------------------------------------------------- output
def result_line(result: StopResult, limit_m: float, actuator_limit_m: float | None) -> str:
    """The one line printed per stop."""
    head = f"stop {result.index}: "
    if result.completed and result.stopping_distance_m is not None:
        assert result.stop_time_s is not None
        head += f"{result.stopping_distance_m:.2f} m in {result.stop_time_s:.3f} s"
    else:
        why = f" ({result.incomplete_reason})" if result.incomplete_reason else ""
        head += (
            f"NOT COMPLETED{why}: {result.speed_at_end_m_s * 3.6:.1f} km/h after "
            f"{result.distance_at_end_m:.2f} m"
        )
    head += f"; closed-form limit {limit_m:.2f} m"
    if actuator_limit_m is not None:
        head += f", actuator-limited {actuator_limit_m:.2f} m"
    head += (
        f"; commands {result.commands_accepted}, driver fallback {result.driver_fallback_s:.3f} s"
    )
    rejected = sum(result.rejected_commands.values())
    if rejected:
        head += f", rejected {rejected}"
    return head


def _write_json(path: str, data: dict[str, Any]) -> None:
    """Replace ``path`` with ``data`` atomically: a reader, or a process killed at any moment,
    sees the old file or the new one whole, never a part (temporary file in the same
    directory, then ``os.replace``). No ``fsync``: this runs between two events of the run
    (after each stop), where a disk flush could stall the loop for tens of ms; the rename is
    atomic for every crash of the process, only not for a power cut."""
    target = Path(path)
    # Named after this process (two plants writing one path never share a temporary file);
    # created as any file the user writes (umask), not private as mkstemp's.
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        with tmp.open("w", encoding="utf-8") as out:
            out.write(json.dumps(data, indent=2) + "\n")
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def wall_summary(stats: WallStats) -> dict[str, Any]:
    """The runner's statistics as the results file gives them."""
    return {
        "ticks": stats.ticks,
        "late_ticks": stats.late_ticks,
        "lateness_p50_ms": stats.lateness_percentile_ns(50) / 1e6,
        "lateness_p99_ms": stats.lateness_percentile_ns(99) / 1e6,
        "frames_rx": stats.frames_rx,
        "frames_tx": stats.frames_tx,
        "tx_errors": stats.tx_errors,
        "own_echoes_dropped": stats.own_echoes_dropped,
        "rx_dropped": dict(sorted(stats.rx_dropped.items())),
        "drained_frames": stats.drained_frames,
    }


# ---------------------------------------------------------------------------- main
def _body(args: argparse.Namespace, stop: StopRequest) -> int:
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
    secoc = secoc_from_args(args, codec, PROG, ["BRAKE_DEMAND"], ["BRAKE_PRESSURE_CMD"])
    warn_in_process_bus(args, PROG)

    v0 = config.initial_speed_m_s
    limit_m = closed_form_limit_m(args.road, args.change_m, config.vehicle, v0)
    act_limit_m = actuator_limit_m(args.road, args.change_m, config.vehicle, config.actuator, v0)

    runner: list[WallRunner] = []

    def results(stats: WallStats | None) -> dict[str, Any]:
        """The results file: ``stats`` None while the run goes on."""
        live = stats if stats is not None else (runner[0].stats if runner else None)
        return {
            "settings": {
                "road": args.road,
                "change_m": args.change_m,
                "speed_kmh": args.speed_kmh,
                "actuator": args.actuator,
                "driver_pressure_bar": args.driver_pressure_bar,
                "ramp_s": args.ramp_s,
                "hydraulics_authority": args.hydraulics_authority,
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
            "wall": None if live is None else wall_summary(live),
        }

    def report(result: StopResult) -> None:
        print(result_line(result, limit_m, act_limit_m), flush=True)
        if args.results is not None and not series.finished:
            _write_json(args.results, results(None))  # every finished stop, as it ends

    series = StopSeries(
        config,
        args.stops,
        round(args.pause_s * _S),
        round(args.wait_ecu_s * _S),
        codec,
        on_result=report,
        secoc=None if secoc is None else secoc[0],
    )
    stats = run_node(
        series if secoc is None else SecOcHost(series, secoc[1]),
        args,
        stop,
        stop_when=lambda: series.finished,
        max_duration_ns=round(timeout_s * _S),
        prog=PROG,
        on_open=(lambda: warn_unauthenticated(PROG)) if secoc is None else None,
        on_runner=runner.append,
    )
    if secoc is not None:
        secoc[1].close()  # the last save (each event has saved what it moved already)
    # A stop still running when the run ends is reported, not dropped (the series is inert
    # after, and a finished series has no stop running).
    if stats.stop_reason == "stopped":
        series.end(f"stopped by {stop.signal_name}" if stop.signal_name else "stopped")
    elif stats.stop_reason == "max duration":
        series.end(REASON_TIMEOUT)
    elif stats.stop_reason == BUS_GONE:
        series.end(f"{BUS_GONE}: {stats.stop_detail}")
    done = sum(r.completed for r in series.results)
    if args.wait_ecu_s > 0 and series.results and not series.results[0].ecu_ready_at_start:
        say(
            f"{PROG}: warning: no ECU ready within {args.wait_ecu_s:g} s; the first stop "
            "started anyway"
        )
    if args.results is not None:
        _write_json(args.results, results(stats))
    gone = bus_gone_exit(stats, PROG)
    if gone is not None:
        return gone
    if stats.stop_reason == "stopped":
        say(f"{PROG}: stopped: {done} of {series.stops} stops completed")
        return 0
    if done < series.stops:
        say(f"{PROG}: {done} of {series.stops} stops completed ({stats.stop_reason})")
        return EXIT_INCOMPLETE
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``brake-plant``; returns the exit code (module docstring)."""
    args = build_parser().parse_args(None if argv is None else list(argv))
    return run_cli(lambda stop: _body(args, stop), debug=args.debug, prog=PROG)
