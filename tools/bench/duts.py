"""The processes under test of the wall-clock benchmarks (rows 4 and 5), one per process.

``python -m tools.bench.duts ROLE -i IFACE -c CHANNEL --period-ms P --duration-s D``:

- ``ecu``: :class:`ecu.node.EcuNode` (event-triggered, ``WHEEL_SPEED`` expected every P) hosted
  by :class:`vbus.wall.WallRunner` on a bus from :func:`vbus.busconfig.open_bus`.
- ``echo``: the floor: a bare python-can loop that answers every ``WHEEL_SPEED`` with a frame
  of the ``BRAKE_PRESSURE_CMD`` id carrying the same bytes.
- ``plant``: :class:`plant.node.PlantNode` (coasting, no brake, so it never stops) hosted by
  ``WallRunner``: publishes ``WHEEL_SPEED`` every P.
- ``periodic``: python-can's ``send_periodic`` of one ``WHEEL_SPEED`` frame every P.

Each prints ``ready`` on stdout once its bus is open, runs for D seconds (or until a stop
signal: SIGINT, SIGTERM, SIGHUP or SIGQUIT, :data:`vbus.cli_common.STOP_SIGNALS`) and exits 0.
``--cpu LIST`` and ``--rt-priority N`` apply :mod:`vbus.scheduling` first (the same calls as
``brake-ecu``/``brake-plant`` make for those flags), whatever the role.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from types import FrameType

import can

from dbc.codec import Codec
from ecu.config import EcuConfig
from ecu.node import EcuNode
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.node import PlantNode
from vbus.busconfig import open_bus, resolve_bus_settings
from vbus.cli_common import STOP_SIGNALS
from vbus.clock import MonotonicClock
from vbus.convert import to_message
from vbus.scheduling import SchedulingError, apply_scheduling, cpu_list, rt_priority
from vbus.wall import WallRunner

ROLES = ("ecu", "echo", "plant", "periodic")


def build_parser() -> argparse.ArgumentParser:
    """Command line of the benchmark processes (pure)."""
    p = argparse.ArgumentParser(prog="python -m tools.bench.duts")
    p.add_argument("role", choices=ROLES)
    p.add_argument("-i", "--interface", required=True)
    p.add_argument("-c", "--channel", default=None)
    p.add_argument("--period-ms", type=float, default=10.0)
    p.add_argument("--duration-s", type=float, default=5.0)
    p.add_argument("--cpu", type=cpu_list, help="pin the process to these CPUs")
    p.add_argument("--rt-priority", type=rt_priority, help="run under SCHED_FIFO at N")
    return p


def _ready() -> None:
    sys.stdout.write("ready\n")
    sys.stdout.flush()


def _on_stop(stop: Callable[[], object]) -> None:
    """Every stop signal of the project (:data:`vbus.cli_common.STOP_SIGNALS`) calls ``stop``:
    the run ends, the bus is shut down, exit code 0."""

    def handler(signum: int, frame: FrameType | None) -> None:
        stop()

    for signum in STOP_SIGNALS:
        signal.signal(signum, handler)


def _run_node(node: EcuNode | PlantNode, bus: can.BusABC, duration_s: float) -> None:
    runner = WallRunner(node, bus, MonotonicClock(), max_duration_ns=round(duration_s * 1e9))
    _on_stop(runner.stop)
    _ready()
    runner.run()


def _echo(bus: can.BusABC, duration_s: float, codec: Codec) -> None:
    stop = threading.Event()
    _on_stop(stop.set)
    ws_id, cmd_id = codec.frame_id("WHEEL_SPEED"), codec.frame_id("BRAKE_PRESSURE_CMD")
    end = time.monotonic() + duration_s
    _ready()
    while not stop.is_set() and time.monotonic() < end:
        msg = bus.recv(0.1)
        if msg is not None and msg.arbitration_id == ws_id:
            bus.send(can.Message(arbitration_id=cmd_id, data=msg.data, is_extended_id=False))


def _periodic(bus: can.BusABC, period_s: float, duration_s: float, codec: Codec) -> None:
    stop = threading.Event()
    _on_stop(stop.set)
    signals = {"WheelSpeed": 70.0, "VehicleSpeed": 22.0, "WheelSpeedValid": 1}
    frame = codec.encode("WHEEL_SPEED", signals | {"VehicleSpeedValid": 1}, 0)
    task = bus.send_periodic(to_message(frame, 0.0, is_rx=False), period_s)
    _ready()
    stop.wait(duration_s)
    task.stop()


def main(argv: Sequence[str] | None = None) -> int:
    """Run one process under test; see the module docstring."""
    args = build_parser().parse_args(argv)
    try:
        apply_scheduling(args.cpu, args.rt_priority)
    except SchedulingError as exc:
        print(f"bench_duts: error: {exc}", file=sys.stderr)  # no "ready": the caller reports it
        return 1
    period_ns = round(args.period_ms * 1e6)
    codec = Codec()
    # The echo floor and send_periodic get python-can's bus as is; the nodes get ours.
    if args.role in ("echo", "periodic"):
        bus = can.Bus(interface=args.interface, channel=args.channel)
    else:
        bus = open_bus(resolve_bus_settings(args.interface, args.channel))
    try:
        if args.role == "ecu":
            ecu = EcuNode(EcuConfig(wheel_speed_period_ns=period_ns), codec=codec)
            _run_node(ecu, bus, args.duration_s)
        elif args.role == "plant":
            config = PlantConfig(
                driver=PanicStop(pressure_bar=0.0), wheel_speed_period_ns=period_ns,
                max_duration_ns=None,
            )  # fmt: skip
            _run_node(PlantNode(config, codec=codec), bus, args.duration_s)
        elif args.role == "echo":
            _echo(bus, args.duration_s, codec)
        else:
            _periodic(bus, period_ns / 1e9, args.duration_s, codec)
    finally:
        bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
