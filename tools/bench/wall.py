"""Wall-clock benchmarks on one python-can bus (rows 4 and 5), run where that bus lives.

``python -m tools.bench.wall -i IFACE -c CHANNEL --out FILE.json``: this process is the
stimulus and the monitor; the processes under test are :mod:`tools.bench.duts` children on the
same bus. The caller puts this whole command inside the private network namespace
(udp_multicast) or the vcan VM (socketcan).

Reaction (row 4)
    This process sends ``BRAKE_DEMAND`` every 20 ms and ``WHEEL_SPEED`` every ``period``, at
    absolute deadlines, and receives its own frames back (udp_multicast always echoes;
    SocketCAN with ``receive_own_messages``), so both ends of a reaction carry a timestamp of
    the same receiving socket: reaction = stamp of the answer - stamp of the ``WHEEL_SPEED``
    before it. First the ECU process answers, then the echo floor, alternating per repeat.
Period (row 5)
    Passive: the stamps of the ``WHEEL_SPEED`` frames of the plant process (``WallRunner``), then
    of ``send_periodic``, alternating per repeat; gap error = gap - period.
Placement
    With two or more CPUs this process (stimulus and monitor) is pinned to one and every process
    under test to another (``--cpu``, as ``brake-ecu --cpu``), the same for both sides of a
    comparison: otherwise the kernel may wake the stimulus on the very core where the process
    under test is about to answer, and the reaction then measures that placement (on the 2-core
    host unpinned runs put 20-40 µs on the ECU's p50 in some runs and not in others). With one
    CPU (the vcan VM) nothing is pinned.
Real-time variants
    ``--rt-priority N`` (default 50; 0: none) adds, per repeat, the same processes under
    ``SCHED_FIFO`` at N (``--rt-priority``, as ``brake-ecu --rt-priority``), both sides of
    each comparison alike: roles ``ecu_rt``/``echo_rt`` and ``plant_rt``/``periodic_rt``. On
    SocketCAN ``send_periodic`` is the kernel's broadcast manager, a kernel timer that no process
    priority changes: there the real-time plant is compared with the same kernel timer.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from itertools import pairwise
from pathlib import Path

import can

from dbc.codec import Codec
from tools.bench.records import Percentiles, WallBench
from tools.bench.stats import percentile, summary
from vbus.busconfig import enlarge_receive_buffer
from vbus.convert import to_message
from vbus.scheduling import rt_priority

WARMUP_SAMPLES = 20
READY_TIMEOUT_S = 30.0


def _percentiles_us(samples_s: Sequence[float]) -> Percentiles:
    if not samples_s:
        return Percentiles(n=0)
    us = [s * 1e6 for s in samples_s]
    return Percentiles(
        p50=percentile(us, 50),
        p99=percentile(us, 99),
        p99_9=percentile(us, 99.9),
        max=max(us),
        n=len(us),
    )


class _Dut:
    """One process under test, started and waited for ready; ended by SIGTERM."""

    def __init__(
        self,
        role: str,
        args: argparse.Namespace,
        period_ms: float,
        span_s: float,
        dut_cpu: int | None,
    ):
        base, _, variant = role.partition("_")
        cmd = [sys.executable, "-m", "tools.bench.duts", base, "-i", args.interface]
        if args.channel:
            cmd += ["-c", args.channel]
        cmd += ["--period-ms", str(period_ms), "--duration-s", str(span_s + READY_TIMEOUT_S)]
        if dut_cpu is not None:
            cmd += ["--cpu", str(dut_cpu)]
        if variant == "rt":
            cmd += ["--rt-priority", str(args.rt_priority)]
        # The child inherits this (pinned) process's affinity: give it back the CPUs of the
        # start, so that its own --cpu may choose among them.
        self.proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            text=True,
            preexec_fn=_unpin if dut_cpu is not None else None,
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if line.strip() != "ready":
            self.close()
            raise RuntimeError(f"{role} process did not start (exit {self.proc.returncode})")

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
        if self.proc.stdout is not None:
            self.proc.stdout.close()


def _open(args: argparse.Namespace) -> can.BusABC:
    if args.interface == "socketcan":
        bus = can.Bus(interface="socketcan", channel=args.channel, receive_own_messages=True)
    else:
        bus = can.Bus(interface=args.interface, channel=args.channel)
        enlarge_receive_buffer(bus)
    return bus


def _stimulate(bus: can.BusABC, codec: Codec, period_ns: int, span_s: float) -> list[float]:
    """Send for ``span_s``; return the reaction samples (s)."""
    ws_id, cmd_id = codec.frame_id("WHEEL_SPEED"), codec.frame_id("BRAKE_PRESSURE_CMD")
    start = time.monotonic_ns()
    end = start + round(span_s * 1e9)
    next_ws, next_bd, k_ws, k_bd = start, start, 0, 0
    samples: list[float] = []
    last_ws: float | None = None
    while True:
        now = time.monotonic_ns()
        if now >= end:
            break
        if now >= next_bd:
            bd = codec.encode("BRAKE_DEMAND", {"DriverPressure": 150.0, "PedalPressed": 1}, k_bd)
            bus.send(to_message(bd, time.time(), is_rx=False))
            k_bd += 1
            next_bd += 20_000_000
        if now >= next_ws:
            speed = 20.0 - 1e-4 * k_ws
            ws = codec.encode(
                "WHEEL_SPEED",
                {"WheelSpeed": speed / 0.3 * 0.9, "VehicleSpeed": speed,
                 "WheelSpeedValid": 1, "VehicleSpeedValid": 1},
                k_ws,
            )  # fmt: skip
            bus.send(to_message(ws, time.time(), is_rx=False))
            k_ws += 1
            next_ws += period_ns
        wait_ns = min(next_ws, next_bd, end) - time.monotonic_ns()
        msg = bus.recv(max(wait_ns, 0) / 1e9)
        while msg is not None:
            if msg.arbitration_id == ws_id:
                last_ws = msg.timestamp
            elif msg.arbitration_id == cmd_id and last_ws is not None:
                samples.append(msg.timestamp - last_ws)
                last_ws = None
            msg = bus.recv(0.0)
    return samples[WARMUP_SAMPLES:]


def _listen(bus: can.BusABC, ws_id: int, span_s: float) -> list[float]:
    """Stamps (s) of every ``WHEEL_SPEED`` received within ``span_s``."""
    end = time.monotonic() + span_s
    stamps = []
    while (left := end - time.monotonic()) > 0:
        msg = bus.recv(left)
        if msg is not None and msg.arbitration_id == ws_id:
            stamps.append(msg.timestamp)
    return stamps


#: The CPUs this process could use at import, before measure() pins it.
_START_CPUS = frozenset(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None


def _unpin() -> None:
    if _START_CPUS is not None:
        os.sched_setaffinity(0, _START_CPUS)


#: SCHED_FIFO priority of the real-time variants: mid-range, above every normal process.
RT_PRIORITY = 50


def rt_priority_or_none(text: str) -> int:
    """argparse type: 0 (no real-time variants) or a SCHED_FIFO priority 1-99."""
    return 0 if text.strip() == "0" else rt_priority(text)


def real_time_refusal(priority: int) -> str | None:
    """Why a child process may not run under SCHED_FIFO at ``priority`` here (None: it may).

    Probed in a throw-away child, as the processes under test will ask: a host without the
    permission (no root or CAP_SYS_NICE, a container without a real-time budget) then skips the
    real-time variants with the reason instead of failing the whole row.
    """
    code = (
        "import sys\nfrom vbus.scheduling import SchedulingError, apply_scheduling\n"
        f"try:\n    apply_scheduling(priority={int(priority)})\n"
        "except SchedulingError as exc:\n    print(exc)\n    sys.exit(1)\n"
    )
    probe = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=READY_TIMEOUT_S,
        preexec_fn=_unpin,
    )
    if probe.returncode == 0:
        return None
    return probe.stdout.strip() or probe.stderr.strip() or f"exit {probe.returncode}"


def placement() -> tuple[int | None, int | None, str]:
    """(stimulus CPU, CPU of the processes under test, description); None: not pinned."""
    allowed = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if len(allowed) < 2:
        return None, None, f"not pinned ({len(allowed) or 'unknown'} CPU available)"
    stimulus, dut = allowed[0], allowed[1]
    return stimulus, dut, f"stimulus on CPU {stimulus}, process under test on CPU {dut}"


def measure(args: argparse.Namespace) -> WallBench:
    """Rows 4 and 5 on this bus; see the module docstring."""
    codec = Codec()
    stimulus_cpu, dut_cpu, where = placement() if args.pin else (None, None, "not pinned")
    if stimulus_cpu is not None:
        os.sched_setaffinity(0, {stimulus_cpu})
    bus = _open(args)
    refusal = real_time_refusal(args.rt_priority) if args.rt_priority else None
    rt = ("", "_rt") if args.rt_priority and refusal is None else ("",)
    reaction: dict[str, list[float]] = {f"{r}{v}": [] for v in rt for r in ("ecu", "echo")}
    reaction_p50: dict[str, list[float]] = {role: [] for role in reaction}
    gaps: dict[str, list[float]] = {f"{r}{v}": [] for v in rt for r in ("plant", "periodic")}
    periods: dict[str, list[float]] = {role: [] for role in gaps}
    try:
        for _ in range(args.repeats):
            for role in reaction:
                dut = _Dut(role, args, args.reaction_period_ms, args.span_s, dut_cpu)
                try:
                    got = _stimulate(bus, codec, round(args.reaction_period_ms * 1e6), args.span_s)
                finally:
                    dut.close()
                reaction[role] += got
                if got:
                    reaction_p50[role].append(percentile(got, 50) * 1e6)
            for role in gaps:
                dut = _Dut(role, args, args.send_period_ms, args.span_s, dut_cpu)
                try:
                    stamps = _listen(bus, codec.frame_id("WHEEL_SPEED"), args.span_s)
                finally:
                    dut.close()
                diffs = [b - a for a, b in pairwise(stamps[1:])]  # the first gap is start-up
                gaps[role] += [abs(d - args.send_period_ms / 1e3) for d in diffs]
                if diffs:
                    periods[role].append(sum(diffs) / len(diffs) * 1e3)
    finally:
        bus.shutdown()
    return WallBench(
        interface=args.interface,
        channel=args.channel,
        reaction_period_ms=args.reaction_period_ms,
        send_period_ms=args.send_period_ms,
        placement=where,
        rt_priority=args.rt_priority if len(rt) == 2 else None,
        rt_unavailable=refusal,
        reaction_us={role: _percentiles_us(v) for role, v in reaction.items()},
        reaction_p50_us_per_repeat={role: summary(v) for role, v in reaction_p50.items() if v},
        gap_error_us={role: _percentiles_us(v) for role, v in gaps.items()},
        mean_period_ms_per_repeat={role: summary(v) for role, v in periods.items() if v},
    )


def build_parser() -> argparse.ArgumentParser:
    """Command line of the bus-side measurement (pure)."""
    p = argparse.ArgumentParser(prog="python -m tools.bench.wall")
    p.add_argument("-i", "--interface", required=True)
    p.add_argument("-c", "--channel", default=None)
    p.add_argument("--out", required=True, help="JSON file to write")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--span-s", type=float, default=4.0, help="seconds per process and repeat")
    p.add_argument("--reaction-period-ms", type=float, default=5.0)
    p.add_argument("--send-period-ms", type=float, default=10.0)
    p.add_argument(
        "--no-pin", dest="pin", action="store_false", help="leave CPU placement to the kernel"
    )
    p.add_argument(
        "--rt-priority",
        type=rt_priority_or_none,
        default=RT_PRIORITY,
        help=f"SCHED_FIFO variants at N, 1-99 (0: none; default {RT_PRIORITY})",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Measure and write the JSON (see the module docstring)."""
    args = build_parser().parse_args(argv)
    result = measure(args)
    Path(args.out).write_text(json.dumps(result.to_json(), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
