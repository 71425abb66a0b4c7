"""One node (our ECU or our plant) in a process on a python-can bus, for SIGTERM tests.

Stands in for the ``brake-ecu`` / ``brake-plant`` CLIs until they exist: the same
:func:`vbus.cli_common.run_cli` / :func:`vbus.cli_common.run_node` path. Prints ``ticks N``
once the node has been ticked ``--announce`` times, and a JSON line of its statistics at exit.
"""

from __future__ import annotations

import argparse
import json
import sys

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from plant.config import PlantConfig
from plant.node import PlantNode
from vbus.cli_common import add_bus_arguments, run_cli, run_node


class Announcing:
    """Wraps a node; prints ``ticks N`` (flushed) after its N-th tick."""

    def __init__(self, node: EcuNode | PlantNode, announce: int) -> None:
        self.node = node
        self._left = announce

    def next_deadline_ns(self) -> int | None:
        return self.node.next_deadline_ns()

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        return self.node.on_frame(frame, now_ns)

    def on_tick(self, now_ns: int) -> list[Frame]:
        out = self.node.on_tick(now_ns)
        self._left -= 1
        if self._left == 0:
            print(f"ticks {now_ns}", flush=True)
        return out


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--node", choices=("ecu", "plant"), required=True)
    p.add_argument("--announce", type=int, default=50)
    p.add_argument("--speed-kmh", type=float, default=80.0)
    p.add_argument("--max-s", type=float, default=60.0)
    add_bus_arguments(p)
    args = p.parse_args()
    codec = Codec()
    node: EcuNode | PlantNode
    if args.node == "ecu":
        node = EcuNode(EcuConfig(controller_options={"mu0": 0.2}), codec=codec)
    else:
        node = PlantNode(PlantConfig(initial_speed_m_s=args.speed_kmh / 3.6), codec=codec)

    def body(stop):  # type: ignore[no-untyped-def]
        stats = run_node(
            Announcing(node, args.announce), args, stop, max_duration_ns=round(args.max_s * 1e9)
        )
        print(
            json.dumps(
                {"stop_reason": stats.stop_reason, "tx": stats.frames_tx, "rx": stats.frames_rx}
            ),
            flush=True,
        )
        return 0

    return run_cli(body, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
