"""The ECU process's watch on its node: state changes and frame counts for the summary.

:class:`EcuMonitor` hosts an :class:`ecu.node.EcuNode` for ``brake-ecu`` (it is a ``vbus``
Node itself) and reports each state change as it happens, at a bounded rate: a token bucket
of :data:`STATE_LINES_BURST` lines refilled at :data:`STATE_LINES_PER_S` (in the run's time),
so an input that flaps, or a hostile sender that makes it flap, cannot flood the terminal or
a log; the changes it leaves unprinted are said once as they start and counted in the
summary, beside the exact count of every state change.

It also counts the frames it receives on the ids the ECU itself sends
(``BRAKE_PRESSURE_CMD``, ``ECU_STATUS``, ``ECU_SPEED_ESTIMATE``): a wall runner drops the
ECU's own echoes, so they came from another sender on its ids, a second ECU or a spoofer,
whose commands the plant saw besides ours (a warning at the first, the count in the
summary). Unless the runner's echo filter forgot echoes it awaited (``echoes_forgotten`` of
``vbus.wall.WallStats``: a flood held them back too long): such an echo that comes back after
is delivered as a stranger's frame, so the warning and the summary then say that some of the
frames may be the ECU's own (:meth:`EcuMonitor.read_echoes_of`).

It also warns once each (on stderr, nothing else changes) of what the node's own output
would leave cryptic when the plant is configured otherwise than the ECU:

- ``WHEEL_SPEED`` arriving at another period than the one the ECU expects (the DBC's, or
  ``--wheel-speed-period-ms``): the median of the last :data:`PERIOD_SAMPLES` intervals
  between valid arrivals more than :data:`PERIOD_TOLERANCE` off it (the timeouts are then
  wrong, and ``--step-dt counter`` steps the controller by the wrong time);
- a consumed message never received while others are (the plant is there), or received but
  never valid, while the ECU has waited in INIT or FAULT for :data:`INPUT_WARNING_NS`: the
  message, and the flag that usually explains it (``--vehicle-speed``);
- the first SecOC rejection (``auth`` or ``resync``) of a consumed message.

The bookkeeping of a received frame is done in :meth:`EcuMonitor.settle`, after the ECU's
answer is on the bus (or at the next call), so it adds nothing to the reaction time.
"""

from __future__ import annotations

import statistics
from collections import Counter, deque
from collections.abc import Callable

from dbc.codec import Codec
from dbc.errors import FrameError
from dbc.frame import Frame
from dbc.schedule import cycle_time_ns
from ecu.node import EcuNode
from ecu.status import EcuState
from ecu.supervision import Reason
from vbus.busconfig import ECHO_OUTSTANDING_MAX
from vbus.cli_common import say
from vbus.wall import WallRunner

PROG = "brake-ecu"
"""The program name of every line the ECU process writes."""

PERIOD_SAMPLES = 20
"""Intervals between valid ``WHEEL_SPEED`` arrivals whose median is the measured period."""
PERIOD_TOLERANCE = 0.25
"""Relative difference of the measured from the expected ``WHEEL_SPEED`` period warned of."""
INPUT_WARNING_NS = 1_000_000_000
"""Time in INIT or FAULT, an input never received or never valid, before the warning."""

STATE_LINES_BURST = 20
"""State-change lines printed back to back at most (the bucket's depth): every change of a
run of stops and plant restarts, a few each, is printed."""
STATE_LINES_PER_S = 5
"""State-change lines a second past the burst (the bucket's refill)."""

_WAITING = (EcuState.INIT, EcuState.FAULT)
_SECOC_REASONS = frozenset({Reason.AUTH.value, Reason.RESYNC.value})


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
        #: State changes not printed, the line rate bound reached (module docstring).
        self.unprinted_changes = 0
        self._line_tokens = float(STATE_LINES_BURST)
        self._line_tokens_ns: int | None = None  # when the bucket was last filled up
        #: The echoes the runner's echo filter has forgotten so far (0: none, or no runner;
        #: :meth:`read_echoes_of`).
        self.echoes_forgotten: Callable[[], int] = lambda: 0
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
        self._warned: set[str] = set()
        config = node.config
        consumed = ["WHEEL_SPEED", "BRAKE_DEMAND"]
        if config.vehicle_speed == "estimated":
            consumed.append("LONG_ACCEL")
        self._consumed = {
            (
                codec.frame_id(name),
                bool(codec.database.get_message_by_name(name).is_extended_frame),
            ): name
            for name in consumed
        }
        self._ws_expected_ns = cycle_time_ns(codec, "WHEEL_SPEED", config.wheel_speed_period_ns)
        self._ws_intervals: deque[int] = deque(maxlen=PERIOD_SAMPLES)
        self._ws_last_ns: int | None = None  # the last valid WHEEL_SPEED's arrival
        self._pending: tuple[str, Frame, int] | None = None  # a consumed frame to account
        self._rejected_seen = node.rejected_total
        self._auth_seen = node.auth_failures
        self._conflicts_seen = 0
        self._first_input_ns: int | None = None  # the first consumed frame of any message
        self._received: set[str] = set()
        #: Per consumed message: the first rejection since its last valid frame, and the last.
        self._unusable_since: dict[str, int] = {}
        self._last_rejected: dict[str, Frame] = {}
        self._waiting_since_ns: int | None = None  # when the ECU last entered INIT or FAULT

    def read_echoes_of(self, runner: WallRunner) -> None:
        """Read the echoes forgotten from ``runner``'s statistics, afresh each time
        (``run_node``'s ``on_runner``): a few attribute reads, at the first frame on the ECU's
        ids and at the summary only."""

        def forgotten() -> int:
            runner.count_echoes()
            return runner.stats.echoes_forgotten

        self.echoes_forgotten = forgotten

    def next_deadline_ns(self) -> int | None:
        """The ECU's next deadline."""
        return self.node.next_deadline_ns()

    def expected_frame_ns(self) -> int | None:
        """When the ECU expects its next ``WHEEL_SPEED`` (the runner's poll window)."""
        return self.node.expected_frame_ns()

    def settle(self) -> None:
        """The ECU's deferred work, once its answer is on the bus (``EcuNode.settle``), and
        the monitor's: the accounting of the last consumed frame (module docstring)."""
        self.node.settle()
        self._account()

    def on_tick(self, now_ns: int) -> list[Frame]:
        """Tick the ECU and watch its state."""
        self._account()
        frames = self._watch(self.node.on_tick(now_ns), now_ns)
        self._check_inputs(now_ns)
        return frames

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        """Give the ECU a frame and watch its state; count it if it is on one of the ECU's own
        ids (module docstring)."""
        self._account()
        if not frame.is_extended_id and frame.arbitration_id in self._own_ids:
            name = self._codec.message_name(frame.arbitration_id) or hex(frame.arbitration_id)
            if not self.foreign_on_own_ids and self._echo:
                say(f"{PROG}: warning: {now_ns / 1e9:.3f} s: {self._foreign_words(name)}")
            self.foreign_on_own_ids[name] += 1
        frames = self._watch(self.node.on_frame(frame, now_ns), now_ns)
        consumed = self._consumed.get((frame.arbitration_id, frame.is_extended_id))
        if consumed is not None:
            self._pending = (consumed, frame, now_ns)
        return frames

    def _foreign_words(self, name: str) -> str:
        """The warning of a first frame on the ECU's ids, named ``name`` (module docstring)."""
        forgotten = self.echoes_forgotten()
        if not forgotten:
            return (
                f"a {name} frame from another sender on the ids the ECU sends (a second ECU or "
                "a spoofer: the plant sees its frames besides ours); counted in the summary"
            )
        return (
            f"a {name} frame on the ids the ECU sends that is no echo awaited: another "
            "sender's (a second ECU or a spoofer), or the ECU's own echo come back after the "
            f"runner forgot it ({forgotten} echoes forgotten so far, at most "
            f"{ECHO_OUTSTANDING_MAX} awaited: a flood); counted in the summary"
        )

    def _warn(self, key: str, text: str | None) -> None:
        """Say ``text`` as a warning, once per ``key`` in a run (None: nothing to add, and
        nothing later either)."""
        if key not in self._warned:
            self._warned.add(key)
            if self._echo and text is not None:
                say(f"{PROG}: warning: {text}")

    def _account(self) -> None:
        """The last consumed frame given to the node: valid or rejected (its counts), the
        ``WHEEL_SPEED`` period, SecOC, the inputs of a waiting ECU (module docstring)."""
        if self._pending is None:
            return
        name, frame, now_ns = self._pending
        self._pending = None
        if self._first_input_ns is None:
            self._first_input_ns = now_ns
        self._received.add(name)
        total = self.node.rejected_total
        if total == self._rejected_seen:  # accepted: valid
            self._unusable_since.pop(name, None)
            if name == "WHEEL_SPEED":
                self._wheel_speed_arrival(now_ns)
        else:
            self._rejected_seen = total
            self._unusable_since.setdefault(name, now_ns)
            self._last_rejected[name] = frame
            conflicts = self.node.rejected[Reason.CONFLICT]
            if conflicts != self._conflicts_seen:
                self._conflicts_seen = conflicts
                self._warn(
                    "conflict",
                    f"a {name} frame repeated the alive counter of the one before it with other "
                    "values: a second sender on that id (a spoofer sending each counter just "
                    "before or after the genuine frame, or two plants), or a sender whose "
                    "counter froze; rejected as a conflict, an error (counted in the summary)",
                )
            auth = self.node.auth_failures
            if auth != self._auth_seen:
                self._auth_seen = auth
                self._warn(
                    "secoc",
                    f"{name} failed SecOC authentication (the two processes' keys differ, one "
                    "side has none, or a forger): counted in the summary",
                )
        self._check_inputs(now_ns)

    def _wheel_speed_arrival(self, now_ns: int) -> None:
        """A valid ``WHEEL_SPEED`` at ``now_ns``: its interval, the period warning."""
        last, self._ws_last_ns = self._ws_last_ns, now_ns
        if last is None or "period" in self._warned:
            return
        intervals = self._ws_intervals
        intervals.append(now_ns - last)
        if len(intervals) < PERIOD_SAMPLES:
            return
        measured = statistics.median(intervals)
        expected = self._ws_expected_ns
        if abs(measured - expected) <= PERIOD_TOLERANCE * expected:
            return
        if self.node.rejected_by_message["WHEEL_SPEED"][Reason.CONFLICT]:
            return  # two senders on the id: their mixed intervals say nothing of the period
        override = self.node.config.wheel_speed_period_ns
        source = (
            "the DBC's; --wheel-speed-period-ms"
            if override is None
            else f"--wheel-speed-period-ms {override / 1e6:g}"
        )
        counter = ""
        config = self.node.config
        if config.step_dt == "counter" and config.trigger == "event":
            counter = (
                f"; --step-dt counter steps the controller {expected / 1e6:g} ms a frame, "
                f"{expected / measured:.2f} times the real time"
            )
        self._warn(
            "period",
            f"WHEEL_SPEED arrives every {measured / 1e6:.1f} ms (median of {len(intervals)}), "
            f"the ECU expects {expected / 1e6:g} ms ({source}): give both processes the same "
            f"period{counter}",
        )

    def _check_inputs(self, now_ns: int) -> None:
        """Warn of each consumed message never received (others are) or never valid, once
        the ECU has waited in INIT or FAULT for :data:`INPUT_WARNING_NS`."""
        state = self.node.state
        if state not in _WAITING:
            self._waiting_since_ns = None
            return
        if self._waiting_since_ns is None:
            self._waiting_since_ns = now_ns
        first = self._first_input_ns
        if first is None:  # no plant at all: nothing to single out
            return
        if first is None or now_ns - self._waiting_since_ns < INPUT_WARNING_NS:
            return  # no plant at all (nothing to single out), or not waited long enough
        for name in self._consumed.values():
            if name in self._warned:
                continue
            if name not in self._received:
                since: int | None = first
                problem = self._never_received
            else:
                since = self._unusable_since.get(name)
                problem = self._never_valid
            if since is not None and now_ns - since >= INPUT_WARNING_NS:
                self._warn(name, problem(name, state, now_ns - since))

    def _never_received(self, name: str, state: EcuState, for_ns: int) -> str | None:
        """The warning of a consumed message not received in ``for_ns`` of the plant's
        traffic."""
        if name == "LONG_ACCEL":
            hint = "does the plant run with --vehicle-speed estimated?"
        else:
            hint = "does the plant send it with the same DBC (--dbc)?"
        return (
            f"{name} never received in {for_ns / 1e9:.1f} s of the plant's traffic (the ECU "
            f"waits in {state.name} for it): {hint}"
        )

    def _never_valid(self, name: str, state: EcuState, for_ns: int) -> str | None:
        """The warning of a consumed message received but rejected for ``for_ns``: its
        validity bits at 0 (decoded from its last rejected frame) or its rejections; None
        when they are SecOC rejections only (the SecOC warning has named them)."""
        rejected = {r.value: n for r, n in self.node.rejected_by_message[name].items() if n}
        if set(rejected) <= _SECOC_REASONS:
            return None
        try:
            signals = self._codec.decode(self._last_rejected[name]).signals
        except FrameError:
            signals = {}
        zeros = [s for s, v in signals.items() if s.endswith("Valid") and v == 0]
        if self.node.config.vehicle_speed == "estimated" and "VehicleSpeedValid" in zeros:
            zeros.remove("VehicleSpeedValid")  # not read: not why it is rejected
        what = " ".join(f"{z} 0" for z in zeros) if zeros else "never valid"
        text = (
            f"{name} {what} for {for_ns / 1e9:.1f} s (the ECU waits in {state.name}; rejected "
            f"{rejected})"
        )
        if name == "WHEEL_SPEED" and zeros == ["VehicleSpeedValid"]:
            return (
                f"{text}: the plant has no vehicle-speed sensor, give brake-ecu --vehicle-speed "
                "estimated (or the plant --vehicle-speed measured)"
            )
        if zeros:
            return f"{text}: its sender declares it invalid"
        return f"{text}: counted in the summary"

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
            if self._echo and self._may_print(now_ns):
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

    def _may_print(self, now_ns: int) -> bool:
        """Whether the state change at ``now_ns`` is printed: a token taken from the bucket
        (module docstring); if none is left, it is counted, and the first one said."""
        last, self._line_tokens_ns = self._line_tokens_ns, now_ns
        if last is not None and now_ns > last:
            refill = (now_ns - last) * STATE_LINES_PER_S / 1e9
            self._line_tokens = min(float(STATE_LINES_BURST), self._line_tokens + refill)
        if self._line_tokens >= 1.0:
            self._line_tokens -= 1.0
            return True
        if not self.unprinted_changes:
            say(
                f"{PROG}: warning: {now_ns / 1e9:.3f} s: the ECU's state changes faster than "
                f"{STATE_LINES_PER_S} times a second (a flapping input or a hostile sender): "
                f"past {STATE_LINES_BURST} in a row, at most {STATE_LINES_PER_S} a second are "
                "printed, the others not printed (said once) but counted in the summary"
            )
        self.unprinted_changes += 1
        return False

    def _foreign_summary(self) -> str:
        """The summary's part on frames on our ids (only if any: module docstring)."""
        foreign = self.foreign_on_own_ids
        if not foreign:
            return ""
        counts = f"{sum(foreign.values())} {dict(foreign)}"
        forgotten = self.echoes_forgotten()
        if not forgotten:
            return f", frames on our ids from another sender {counts}"
        return (
            f", frames on our ids {counts} (another sender's, or some of them the ECU's own "
            f"echoes that came back after {forgotten} were forgotten)"
        )

    def summary(self) -> str:
        """One line for humans: state, state changes (those not printed, if any), fault
        entries, controller faults (the last one's error; only if any), frames sent, rejected
        frames by reason, frames on our ids (only if any: another sender's, or late echoes of
        our own)."""
        self._account()
        node = self.node
        rejected = {r.value: n for r, n in node.rejected.items() if n}
        controller = node.controller_faults
        unprinted = self.unprinted_changes
        return (
            f"{PROG}: state {node.state.name}, state changes {self.transitions.total()}"
            + (f" ({unprinted} not printed)" if unprinted else "")
            + f", fault entries {self.fault_entries}, "
            + (
                f"controller faults {controller} (last: {node.last_controller_error}), "
                if controller
                else ""
            )
            + f"commands {self.commands}, status frames {self.status_frames}, "
            + (f"speed estimates {self.speed_estimates}, " if self.speed_estimates else "")
            + f"rejected {sum(rejected.values())} {rejected or ''}".rstrip()
            + self._foreign_summary()
        )
