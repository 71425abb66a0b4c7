"""Timing profiles: how each message and the ECU task behave in time.

One immutable object read by two parties. The tools layer reads the *schedules* when it builds
the nodes (a message's ``period_ns``/``phase_ns``, the ECU task's mode, period and phase: the
nodes own their schedules). The simulated bus reads the *impairments* (latency, jitter, loss,
bursts, duplicates, processing time) and applies them to frames in flight.

Delay model (CAN "release jitter"): a frame a node outputs at ``t`` becomes ready to arbitrate at
``t + processing_ns + latency_ns + J`` with ``0 <= J <= jitter.bound_ns``, so a frame never
leaves before it was made and ``latency_ns`` is the minimum delay. It then waits for the bus
(arbitration) and is delivered at the end of its transmission.

The law of J is a `Jitter` kind: none, uniform, truncated normal, or *empirical* (a quantile
table of J, e.g. measured on a real host, whose lateness is 0 for most frames with a heavy tail
that neither uniform nor normal has). Every kind keeps ``0 <= J <= bound_ns``; for an empirical
table ``bound_ns`` is its last (largest) quantile, so the bound and the per-id FIFO clamp of the
bus (a frame never overtakes an earlier one of its id) hold for every kind alike.
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from dbc import load_database

from .errors import ProfileError
from .frame_time import DEFAULT_BITRATE

__all__ = [
    "Burst",
    "BusProfile",
    "EcuTask",
    "Jitter",
    "MessageProfile",
    "TimingProfile",
]

JitterKind = Literal["none", "uniform", "normal", "empirical"]
EcuMode = Literal["event", "time"]


def _non_negative_int(owner: str, name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ProfileError(f"{owner}: {name} must be a non-negative integer of ns, got {value!r}")


def _dbc_standard_ids() -> dict[int, str]:
    """The standard (11-bit) ids the DBC defines, with their message names."""
    return {
        int(m.frame_id): str(m.name) for m in load_database().messages if not m.is_extended_frame
    }


def _probability(owner: str, name: str, value: object) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not ok or not 0.0 <= float(value) <= 1.0:  # type: ignore[arg-type]
        raise ProfileError(f"{owner}: {name} must be a probability in [0, 1], got {value!r}")


@dataclass(frozen=True, slots=True)
class Jitter:
    """Bounded random delay J added to a frame's latency, 0 <= J <= ``bound_ns``.

    Parameters
    ----------
    kind : {'none', 'uniform', 'normal', 'empirical'}
        'uniform': J ~ U[0, bound]. 'normal': J ~ N(bound/2, sigma) truncated to [0, bound].
        'empirical': J has the piecewise-linear quantile function through ``quantiles_ns``.
    bound_ns : int
        Upper bound of J in ns. For 'empirical' it is the table's last value: leave it 0 (it is
        set from the table) or give exactly that value.
    sigma_ns : int
        Standard deviation of the untruncated normal (kind 'normal' only), ns.
    quantiles_ns : tuple of int
        Kind 'empirical' only: N + 1 >= 2 non-decreasing, non-negative integer delays [ns], the
        quantiles of J at probabilities 0, 1/N, ..., 1. A draw is the inverse CDF at a uniform
        u, linear between neighbouring quantiles (so J is continuous between the table's values,
        and a constant table is that delay exactly).
    """

    kind: JitterKind = "none"
    bound_ns: int = 0
    sigma_ns: int = 0
    quantiles_ns: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in ("none", "uniform", "normal", "empirical"):
            raise ProfileError(
                f"jitter kind must be none, uniform, normal or empirical, got {self.kind!r}"
            )
        _non_negative_int("jitter", "bound_ns", self.bound_ns)
        _non_negative_int("jitter", "sigma_ns", self.sigma_ns)
        if self.kind == "normal" and self.sigma_ns == 0:
            raise ProfileError("jitter: a normal jitter needs sigma_ns > 0")
        if self.kind != "empirical":
            if self.quantiles_ns:
                raise ProfileError(f"jitter: quantiles are for kind empirical, not {self.kind!r}")
            return
        table = self.quantiles_ns
        if isinstance(table, (str, bytes)) or not isinstance(table, (tuple, list)):
            raise ProfileError(f"jitter: quantiles_ns must be a sequence of ns, got {table!r}")
        if len(table) < 2:
            raise ProfileError(
                "jitter: an empirical jitter needs at least 2 quantiles (at probabilities 0 and 1)"
                f", got {len(table)}"
            )
        for i, q in enumerate(table):
            _non_negative_int("jitter", f"quantiles_ns[{i}]", q)
        for i in range(1, len(table)):
            if table[i] < table[i - 1]:
                raise ProfileError(
                    f"jitter: quantiles_ns must be non-decreasing, but [{i}] = {table[i]}"
                    f" < [{i - 1}] = {table[i - 1]}"
                )
        if self.sigma_ns:
            raise ProfileError("jitter: sigma_ns is for kind normal, not empirical")
        top = table[-1]
        if self.bound_ns not in (0, top):
            raise ProfileError(
                f"jitter: an empirical bound_ns is its largest quantile {top}, got {self.bound_ns}"
            )
        # Frozen: normalise through object.__setattr__ (a tuple, so the profile stays hashable).
        object.__setattr__(self, "quantiles_ns", tuple(table))
        object.__setattr__(self, "bound_ns", top)

    @property
    def active(self) -> bool:
        """True when J can be non-zero."""
        return self.kind != "none" and self.bound_ns > 0

    def quantile_ns(self, u: float) -> int:
        """The empirical J at probability ``u`` in [0, 1]: its inverse CDF, rounded to the ns.

        With the table q_0, ..., q_N, u N falls in step i (the last step for u = 1), between
        the quantiles at i / N and (i + 1) / N, and J is linear between them: q_i + round((q_{i+1}
        − q_i)(u N − i)). So ``quantile_ns(0)`` is q_0, ``quantile_ns(1)`` is q_N = ``bound_ns``
        and every value lies between two table values. The simulated bus draws J as this at one
        uniform u in [0, 1) per frame (:mod:`vbus.impair`).

        Raises
        ------
        ValueError
            For a kind other than 'empirical', or ``u`` outside [0, 1].
        """
        table = self.quantiles_ns
        if self.kind != "empirical":
            raise ValueError(f"jitter: quantile_ns is for kind empirical, not {self.kind!r}")
        if not 0.0 <= u <= 1.0:
            raise ValueError(f"jitter: u must be a probability in [0, 1], got {u!r}")
        x = u * (len(table) - 1)
        i = min(int(x), len(table) - 2)
        lo = table[i]
        return lo + round((table[i + 1] - lo) * (x - i))


@dataclass(frozen=True, slots=True)
class Burst:
    """Gilbert–Elliott burst loss: a two-state Markov chain stepped once per frame.

    In the good state a frame is lost only by the message's independent ``drop``; the chain
    enters the bad state with ``p_enter`` and leaves it with ``p_exit`` (so a burst lasts
    1 / p_exit frames on average, and a fraction p_enter / (p_enter + p_exit) of frames fall in
    one); in the bad state a frame is also lost with probability ``loss``.
    """

    p_enter: float
    p_exit: float
    loss: float = 1.0

    def __post_init__(self) -> None:
        for name in ("p_enter", "p_exit", "loss"):
            _probability("burst", name, getattr(self, name))
        if self.p_exit == 0.0:
            raise ProfileError("burst: p_exit must be > 0 (a burst that never ends)")


@dataclass(frozen=True, slots=True)
class MessageProfile:
    """Timing of one message.

    Parameters
    ----------
    period_ns : int or None
        Sending period for the node that builds the message; None: the profile imposes none
        (an event-triggered message, or the node's DBC ``GenMsgCycleTime``).
    phase_ns : int
        Offset of the first periodic send from t = 0.
    latency_ns : int
        Fixed delay from output to ready-for-arbitration.
    jitter : Jitter
        Bounded random extra delay.
    drop : float
        Independent probability that a frame is lost before it reaches the bus.
    burst : Burst or None
        Gilbert–Elliott burst loss on top of ``drop``.
    duplicate : float
        Probability that a frame is sent twice, back to back.
    """

    period_ns: int | None = None
    phase_ns: int = 0
    latency_ns: int = 0
    jitter: Jitter = field(default_factory=Jitter)
    drop: float = 0.0
    burst: Burst | None = None
    duplicate: float = 0.0

    def __post_init__(self) -> None:
        if self.period_ns is not None and (
            isinstance(self.period_ns, bool)
            or not isinstance(self.period_ns, int)
            or self.period_ns <= 0
        ):
            raise ProfileError(f"period_ns must be a positive integer or None: {self.period_ns!r}")
        _non_negative_int("message", "phase_ns", self.phase_ns)
        _non_negative_int("message", "latency_ns", self.latency_ns)
        _probability("message", "drop", self.drop)
        _probability("message", "duplicate", self.duplicate)
        if not isinstance(self.jitter, Jitter):
            raise ProfileError(f"jitter must be a Jitter, got {self.jitter!r}")
        if self.burst is not None and not isinstance(self.burst, Burst):
            raise ProfileError(f"burst must be a Burst or None, got {self.burst!r}")

    @property
    def impaired(self) -> bool:
        """True when the bus must do anything to this message's frames."""
        return bool(
            self.latency_ns
            or self.jitter.active
            or self.drop
            or self.duplicate
            or (self.burst is not None and self.burst.p_enter > 0.0)
        )


@dataclass(frozen=True, slots=True)
class EcuTask:
    """When the ECU runs its control step.

    Parameters
    ----------
    mode : {'event', 'time'}
        'event': one step per received WHEEL_SPEED; 'time': at its own period and phase.
    period_ns : int or None
        Task period (required for mode 'time').
    phase_ns : int
        Offset of the first time-triggered step.
    processing_ns : int
        The ECU's outputs are queued this long after the input (frame or tick) that caused them.
    """

    mode: EcuMode = "event"
    period_ns: int | None = None
    phase_ns: int = 0
    processing_ns: int = 0

    def __post_init__(self) -> None:
        if self.mode not in ("event", "time"):
            raise ProfileError(f"ecu: mode must be 'event' or 'time', got {self.mode!r}")
        if self.mode == "time" and self.period_ns is None:
            raise ProfileError("ecu: mode 'time' needs period_ns")
        if self.period_ns is not None:
            _non_negative_int("ecu", "period_ns", self.period_ns)
            if self.period_ns == 0:
                raise ProfileError("ecu: period_ns must be > 0")
        _non_negative_int("ecu", "phase_ns", self.phase_ns)
        _non_negative_int("ecu", "processing_ns", self.processing_ns)


@dataclass(frozen=True, slots=True)
class BusProfile:
    """The bus itself.

    Parameters
    ----------
    bitrate : int
        Bit rate in bit/s.
    background_load : float
        Offered background traffic as a fraction of the bit rate, in [0, 1).
    background_ids : tuple of int
        11-bit ids the background frames use, drawn uniformly (lower id: higher priority).
        None of them may be an id the DBC defines: random payloads on a real message's id
        would reach its receivers, and on a real bus two senders of one id are an error.
    background_dlc : int
        Payload length of background frames (random bytes).
    """

    bitrate: int = DEFAULT_BITRATE
    background_load: float = 0.0
    background_ids: tuple[int, ...] = tuple(range(0x700, 0x710))
    background_dlc: int = 8

    def __post_init__(self) -> None:
        if isinstance(self.bitrate, bool) or not isinstance(self.bitrate, int) or self.bitrate <= 0:
            raise ProfileError(f"bus: bitrate must be a positive integer, got {self.bitrate!r}")
        load = self.background_load
        if (
            isinstance(load, bool)
            or not isinstance(load, (int, float))
            or not math.isfinite(load)
            or not 0.0 <= load < 1.0
        ):
            raise ProfileError(f"bus: background_load must be in [0, 1), got {load!r}")
        if not self.background_ids:
            raise ProfileError("bus: background_ids must not be empty")
        for ident in self.background_ids:
            if isinstance(ident, bool) or not isinstance(ident, int) or not 0 <= ident < 0x800:
                raise ProfileError(f"bus: background id {ident!r} is not an 11-bit id")
        defined = _dbc_standard_ids()
        for ident in self.background_ids:
            if ident in defined:
                raise ProfileError(
                    f"bus: background id 0x{ident:03X} is {defined[ident]} in the DBC;"
                    " background traffic must use ids the DBC does not define"
                )
        if not isinstance(self.background_dlc, int) or not 0 <= self.background_dlc <= 8:
            raise ProfileError(f"bus: background_dlc must be 0..8, got {self.background_dlc!r}")


@dataclass(frozen=True, slots=True)
class TimingProfile:
    """Everything about time in one run: per-message timing, the ECU task, the bus, the seed.

    Parameters
    ----------
    name : str
        Shown in reports.
    messages : Mapping[str, MessageProfile]
        Per message name (DBC names; ``0x123`` for ids the DBC does not know).
    default : MessageProfile
        For every message not in ``messages``.
    ecu : EcuTask
        The ECU task.
    bus : BusProfile
        Bit rate and background load.
    seed : int
        Seed of every random draw of a run.
    """

    name: str = "custom"
    messages: Mapping[str, MessageProfile] = field(default_factory=dict)
    default: MessageProfile = field(default_factory=MessageProfile)
    ecu: EcuTask = field(default_factory=EcuTask)
    bus: BusProfile = field(default_factory=BusProfile)
    seed: int = 0

    def __post_init__(self) -> None:
        for key, value in self.messages.items():
            if not isinstance(key, str) or not isinstance(value, MessageProfile):
                raise ProfileError(f"messages: {key!r} must map a name to a MessageProfile")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ProfileError(f"seed must be an integer, got {self.seed!r}")

    def message(self, name: str) -> MessageProfile:
        """The profile of message ``name`` (``default`` when it is not listed)."""
        return self.messages.get(name, self.default)
