"""A tiny node for the wall-clock runner tests, importable and runnable as a script.

As a script it hosts one :class:`PingNode` through ``vbus.cli_common`` (the same path the real
``brake-ecu``/``brake-plant`` take) and prints its counts as one JSON line on stdout at exit.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import KW_ONLY, dataclass, field

from dbc.frame import Frame
from vbus.cli_common import (
    StopRequest,
    add_bus_arguments,
    log_failed_exit,
    run_command,
    run_node,
    stopped_run_exit,
)


@dataclass(eq=False)  # a node with state: compared and hashed by identity
class PingNode:
    """Sends ``[seq_lo, seq_hi, done]`` on ``tx_id`` every period; records what it receives.

    ``done`` is set once ``target_rx`` frames were received; the node is finished when it has
    sent a frame saying so and has seen a peer's frame saying so (a two-process handshake).
    ``naive`` nodes only add one period after a late tick (to test the runner's guard);
    ``on_tick_count`` is told the number of ticks after each one.
    """

    tx_id: int = 0x100
    period_ns: int = 10_000_000
    _: KW_ONLY
    target_rx: int | None = None
    naive: bool = False
    on_tick_count: Callable[[int], None] | None = None
    due: int = field(default=0, init=False)
    seq: int = field(default=0, init=False)
    tick_times: list[int] = field(default_factory=list, init=False)
    received: list[tuple[Frame, int]] = field(default_factory=list, init=False)
    peer_done: bool = field(default=False, init=False)
    sent_done: int = field(default=0, init=False)

    def on_tick(self, now_ns: int) -> list[Frame]:
        self.tick_times.append(now_ns)
        done = self.target_rx is not None and len(self.received) >= self.target_rx
        self.sent_done += done
        data = bytes([self.seq & 0xFF, (self.seq >> 8) & 0xFF, int(done)])
        self.seq += 1
        self.due += self.period_ns
        if not self.naive and self.due <= now_ns:
            self.due += ((now_ns - self.due) // self.period_ns + 1) * self.period_ns
        if self.on_tick_count is not None:
            self.on_tick_count(len(self.tick_times))
        return [Frame(self.tx_id, data)]

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        self.received.append((frame, now_ns))
        if len(frame.data) >= 3 and frame.data[2]:
            self.peer_done = True
        return []

    def next_deadline_ns(self) -> int | None:
        return self.due

    @property
    def finished(self) -> bool:
        return self.peer_done and self.sent_done > 0


def _body(args: argparse.Namespace, stop: StopRequest) -> int:
    def announce(count: int) -> None:
        if count == args.announce:
            print(f"ticks {count}", flush=True)

    node = PingNode(
        args.tx_id, round(args.period_ms * 1e6), target_rx=args.target_rx, on_tick_count=announce
    )
    stats = run_node(
        node,
        args,
        stop,
        stop_when=(lambda: node.finished) if args.target_rx is not None else None,
        max_duration_ns=round(args.max_s * 1e9),
    )
    report = {
        "stop_reason": stats.stop_reason,
        "ticks": stats.ticks,
        "tx": stats.frames_tx,
        "rx": stats.frames_rx,
        "rx_drained_at_stop": stats.rx_drained_at_stop,
        "node_rx": len(node.received),
        "echoes": stats.own_echoes_dropped,
        "forged": stats.forged_echoes,
        "late_ticks": stats.late_ticks,
        "rx_times": [t for _, t in node.received],
        "log_unwritten": stats.log_unwritten,
    }
    # A body that takes this long to write its results after the run (a signal meanwhile).
    time.sleep(args.linger_s)
    print(json.dumps(report), flush=True)
    failed = log_failed_exit(stats, args, "wall-dummy-node")
    if failed is not None:
        return failed
    stopped = stopped_run_exit(stats, stop)
    return 0 if stopped is None else stopped


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wall-dummy-node")
    add_bus_arguments(parser)
    parser.add_argument("--tx-id", type=lambda s: int(s, 0), default=0x100)
    parser.add_argument("--period-ms", type=float, default=10.0)
    parser.add_argument("--target-rx", type=int, default=None)
    parser.add_argument("--max-s", type=float, default=30.0)
    parser.add_argument("--announce", type=int, default=0, help="print 'ticks N' after N ticks")
    parser.add_argument("--linger-s", type=float, default=0.0, help="wait before the report")
    return run_command(parser, _body, argv)


if __name__ == "__main__":
    sys.exit(main())
