"""A plain frame loop: nodes exchange frames with no bus, every frame delivered instantly.

The loop ticks each node at its own ``next_deadline_ns()`` and hands every frame a node returns
to all *other* nodes at the same instant (as on CAN, a sender does not receive its own frame);
frames a receiver returns in response are delivered in turn, first in, first out, before time
moves on. Nodes due at the same instant are ticked in the order they were given. No arbitration,
no frame duration, no loss: the reference against which the simulated bus is compared.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from dbc.frame import Frame
from plant.node import PlantNode


class Node(Protocol):
    """What the loop needs from a node (docs/INTERFACES.md, "Nodes")."""

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Frames to send in response to ``frame`` received at ``now_ns``."""
        ...

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Frames to send at ``now_ns``."""
        ...

    def next_deadline_ns(self) -> int | None:
        """When the node next wants a tick (None: never)."""
        ...


@dataclass(frozen=True, slots=True)
class SentFrame:
    """One frame of the loop: when, by which node (its index in ``nodes``), what."""

    t_ns: int
    sender: int
    frame: Frame


FrameSink = Callable[[SentFrame], None]


def run_frame_loop(
    nodes: Sequence[Node],
    *,
    until_ns: int,
    stop: Callable[[], bool] | None = None,
    sink: FrameSink | None = None,
) -> int:
    """Run ``nodes`` against each other until ``until_ns``, ``stop()`` or no deadline is left.

    Parameters
    ----------
    nodes
        The nodes, e.g. ``[plant, ecu]``.
    until_ns
        Last instant that may be ticked.
    stop
        Checked after each instant, e.g. ``lambda: plant.finished``.
    sink
        Called with every frame sent, in sending order.

    Returns
    -------
    int
        The last instant processed (-1 if none).
    """
    last = -1
    while True:
        deadlines = [(d, i) for i, n in enumerate(nodes) if (d := n.next_deadline_ns()) is not None]
        if not deadlines:
            return last
        now = min(d for d, _ in deadlines)
        if now > until_ns:
            return last
        # A deadline in the past (a node that did not advance its schedule) is ticked now.
        now = max(now, last)
        pending: deque[SentFrame] = deque()
        for d, i in deadlines:
            if d <= now:
                pending.extend(SentFrame(now, i, f) for f in nodes[i].on_tick(now))
        while pending:
            sent = pending.popleft()
            if sink is not None:
                sink(sent)
            for j, node in enumerate(nodes):
                if j != sent.sender:
                    pending.extend(SentFrame(now, j, f) for f in node.on_frame(sent.frame, now))
        last = now
        if stop is not None and stop():
            return last


def run_stop(
    plant: PlantNode, ecu: Node, *, sink: FrameSink | None = None, until_ns: int | None = None
) -> int:
    """Run a plant and an ECU (plant ticked first at equal instants) until the plant finishes.

    ``until_ns`` defaults to the plant's ``max_duration_ns`` (or 60 s).
    """
    limit = until_ns if until_ns is not None else (plant.config.max_duration_ns or 60 * 10**9)
    return run_frame_loop([plant, ecu], until_ns=limit, stop=lambda: plant.finished, sink=sink)
