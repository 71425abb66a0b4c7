"""The ECU process's watch on its node: state changes and frame counts for the summary.

:class:`EcuMonitor` hosts an :class:`ecu.node.EcuNode` for ``brake-ecu`` (it is a ``vbus``
Node itself) and reports each state change as it happens. It also counts the frames it
receives on the ids the ECU itself sends (``BRAKE_PRESSURE_CMD``, ``ECU_STATUS``,
``ECU_SPEED_ESTIMATE``): the ECU never receives its own (a wall runner drops its echoes), so
they came from another sender on its ids, a second ECU or a spoofer, whose commands the plant
saw besides ours (a warning at the first, the count in the summary).
"""

from __future__ import annotations

from collections import Counter

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.node import EcuNode
from ecu.status import EcuState
from vbus.cli_common import say

PROG = "brake-ecu"
"""The program name of every line the ECU process writes."""


class EcuMonitor:
    """An :class:`EcuNode` with its state changes watched (the Node protocol of ``vbus``).

    Parameters
    ----------
    node
        The hosted ECU.
    codec
        The ECU's codec: the ids of the messages counted (``BRAKE_PRESSURE_CMD``,
        ``ECU_STATUS``, ``ECU_SPEED_ESTIMATE``).
    echo
        Print each state change on stderr as it happens.
    """

    def __init__(self, node: EcuNode, codec: Codec, *, echo: bool = True) -> None:
        self.node = node
        self._echo = echo
        self._last = node.state
        self._controller_faults = 0  # the node's count at the last state change
        self.transitions: Counter[tuple[str, str]] = Counter()
        self.fault_entries = 0
        #: Frames sent, by message: ``BRAKE_PRESSURE_CMD``, ``ECU_STATUS`` and (estimating the
        #: vehicle speed) ``ECU_SPEED_ESTIMATE``.
        self.commands = 0
        self.status_frames = 0
        self.speed_estimates = 0
        self._cmd_id = codec.frame_id("BRAKE_PRESSURE_CMD")
        self._status_id = codec.frame_id("ECU_STATUS")
        self._own_ids = frozenset(
            codec.frame_id(name)
            for name in ("BRAKE_PRESSURE_CMD", "ECU_STATUS", "ECU_SPEED_ESTIMATE")
        )
        #: Frames received on an id the ECU sends, by message (module docstring).
        self.foreign_on_own_ids: Counter[str] = Counter()
        self._codec = codec

    def next_deadline_ns(self) -> int | None:
        """The ECU's next deadline."""
        return self.node.next_deadline_ns()

    def expected_frame_ns(self) -> int | None:
        """When the ECU expects its next ``WHEEL_SPEED`` (the runner's poll window)."""
        return self.node.expected_frame_ns()

    def settle(self) -> None:
        """The ECU's deferred work, once its answer is on the bus (``EcuNode.settle``)."""
        self.node.settle()

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Tick the ECU and watch its state."""
        return self._watch(self.node.on_tick(now_ns), now_ns)

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Give the ECU a frame and watch its state; count it if it is on one of the ECU's own
        ids (module docstring)."""
        if not frame.is_extended_id and frame.arbitration_id in self._own_ids:
            name = self._codec.message_name(frame.arbitration_id) or hex(frame.arbitration_id)
            if not self.foreign_on_own_ids and self._echo:
                say(
                    f"{PROG}: warning: {now_ns / 1e9:.3f} s: a {name} frame from another sender "
                    "on the ids the ECU sends (a second ECU or a spoofer: the plant sees its "
                    "frames besides ours); counted in the summary"
                )
            self.foreign_on_own_ids[name] += 1
        return self._watch(self.node.on_frame(frame, now_ns), now_ns)

    def _watch(self, frames: list[Frame], now_ns: int) -> list[Frame]:
        for frame in frames:
            ident = frame.arbitration_id
            if ident == self._cmd_id:
                self.commands += 1
            elif ident == self._status_id:
                self.status_frames += 1
            else:  # the only other frame an ECU node sends
                self.speed_estimates += 1
        state = self.node.state
        if state is not self._last:
            self.transitions[(self._last.name, state.name)] += 1
            if state is EcuState.FAULT:
                self.fault_entries += 1
            controller_faults = self.node.controller_faults
            if self._echo:
                faults = ",".join(sorted(self.node.faults(now_ns))) or "-"
                if controller_faults != self._controller_faults:
                    faults += f", controller fault: {self.node.last_controller_error}"
                say(
                    f"{PROG}: {now_ns / 1e9:9.3f} s {self._last.name} -> {state.name} "
                    f"(faults {faults})"
                )
            self._controller_faults = controller_faults
            self._last = state
        return frames

    def summary(self) -> str:
        """One line for humans: state, fault entries, controller faults (the last one's
        error; only if any), frames sent, rejected frames by reason, frames on our ids from
        another sender (only if any)."""
        node = self.node
        rejected = {r.value: n for r, n in node.rejected.items() if n}
        controller = node.controller_faults
        return (
            f"{PROG}: state {node.state.name}, fault entries {self.fault_entries}, "
            + (
                f"controller faults {controller} (last: {node.last_controller_error}), "
                if controller
                else ""
            )
            + f"commands {self.commands}, status frames {self.status_frames}, "
            + (f"speed estimates {self.speed_estimates}, " if self.speed_estimates else "")
            + f"rejected {sum(rejected.values())} {rejected or ''}".rstrip()
            + (
                f", frames on our ids from another sender {sum(foreign.values())} {dict(foreign)}"
                if (foreign := self.foreign_on_own_ids)
                else ""
            )
        )
