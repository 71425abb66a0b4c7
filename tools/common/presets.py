"""The tables every tool shares: roads, actuators, controller variants, timings.

One place for the presets the study, the real-bus study, the jitter suite, the benchmarks and
the plant's command line build their runs from (a :class:`tools.common.stop.Stop` names them,
:mod:`tools.common.runs` builds them): the roads of the paper (:data:`ROADS`, built by
:func:`make_road_of`), the actuators (:data:`ACTUATORS`), the controller variants
(:data:`VARIANTS`), the timings of the study (:data:`TIMINGS`, :data:`ABLATION_TIMINGS`) and the
panic stop's constants.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

from plant.actuator import ActuatorParams
from plant.road import Road, constant
from plant.road import step as road_step
from plant.tyre import PaperFriction

V0_KMH = 80.0
DEFAULT_LAMBDA0 = 0.2
DEFAULT_KAPPA = 50.0
ICE_CHANGE_M = 15.0
"""Where the dry→ice road turns to ice [m] (about halfway through a dry stop)."""

ROADS: dict[str, tuple[float, float | None]] = {
    "dry": (0.85, None),
    "icy": (0.2, None),
    "dry-ice": (0.85, 0.2),
    "ice-dry": (0.2, 0.85),
}
"""Road name -> (μ0 at the start, μ0 after the change of surface or None): the paper's
surfaces. The study changes at :data:`ICE_CHANGE_M`, the jitter suite halfway through the
closed-form dry stop, the plant's command line at ``--change-m``
(:func:`make_road_of` builds each)."""

ACTUATORS: dict[str, Callable[[], ActuatorParams]] = {
    "fast": ActuatorParams.fast,
    "table2": ActuatorParams.table2,
}
"""Actuator presets by name (:mod:`plant.actuator`): τ = 0.03 s, and Table 2's τ = 0.3 s."""
ACTUATOR_TAU = {name: preset().time_constant_s for name, preset in ACTUATORS.items()}
"""Time constant [s] of each actuator preset."""


def make_road_of(
    road_name: str, lambda0: float = DEFAULT_LAMBDA0, change_m: float = ICE_CHANGE_M
) -> Road:
    """The plant's road ``road_name`` of :data:`ROADS`: slip optimum ``lambda0``, the surface
    changing ``change_m`` into the stop (by distance) if it changes."""
    first, after = ROADS[road_name]
    model = PaperFriction(mu0=first, lambda0=lambda0)
    if after is None:
        return constant(model)
    return road_step(model, PaperFriction(mu0=after, lambda0=lambda0), change_m, "distance")


PLANT_STEP_S = 1e-3
"""The plant's integration step of every simulated run [s]."""
MAX_RUN_S = 30.0
"""Longest simulated stop [s]: a run not stopped by then ends (and says so)."""
DRIVER_PRESSURE_BAR = 150.0
"""A panic stop from t = 0 (a step): 150 bar × 10 Nm/bar > 1200 Nm, the driver cap never binds."""

VARIANTS: dict[str, dict[str, Any]] = {
    "default-fbl": {"controller": "fbl"},
    "default-fblpid": {"controller": "fblpid"},
    "printed-eq12": {"controller": "fbl", "options": {"slip_model": "printed"}},
    "structure-b": {"controller": "fblpid", "options": {"structure": "virtual"}},
    "structure-c": {"controller": "fblpid", "options": {"structure": "both"}},
    "antiwindup": {"controller": "fblpid", "options": {"anti_windup": "clamping"}},
    "no-abs": {"controller": "none"},
    "pi": {"controller": "pi"},
    "rule": {"controller": "rule"},
    "estimated-fbl": {"controller": "fbl", "friction": "estimated"},
    "estimated-fblpid": {"controller": "fblpid", "friction": "estimated"},
}
"""Variant name -> its fields of a :class:`tools.common.stop.Stop` (controller, friction
knowledge, further make_controller options)."""


class ConfigError(ValueError):
    """A study configuration the user gave is not valid."""


@dataclass(frozen=True, slots=True)
class TimingSpec:
    """How the ECU sees the plant.

    ``continuous`` (period 0): the controller runs at the plant's step on exact measurements.
    Otherwise the simulated CAN bus: WHEEL_SPEED every ``period_s``, event-triggered ECU;
    ``latency_s`` and uniform release jitter ``jitter_s`` on every message (the loop sees both
    the sensor frame's and the command frame's), independent loss ``drop_rate`` of every message,
    ``bus_load`` background traffic (ids interleaved with ours), DBC quantisation.
    With ``bus`` False and a period (the ablation): the direct loop sampled every ``period_s``
    with zero-order hold, no frames; ``quantize`` rounds its measurements to the DBC's
    resolutions.
    """

    name: str
    period_s: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    drop_rate: float = 0.0
    bus_load: float = 0.0
    bus: bool = True
    quantize: bool = True

    @property
    def continuous(self) -> bool:
        """True for the paper's setting (no bus)."""
        return self.period_s == 0.0

    @property
    def on_bus(self) -> bool:
        """True when the run goes through the simulated CAN bus."""
        return self.bus and not self.continuous

    @property
    def quantized(self) -> bool:
        """Measurements pass the DBC scaling (always on the bus, optionally in the ablation)."""
        return not self.continuous and (self.bus or self.quantize)

    def as_dict(self) -> dict[str, Any]:
        """The results.json ``timing`` object."""
        out = asdict(self)
        out["quantized"] = self.quantized
        return out


def _can(
    name: str,
    period_ms: float,
    *,
    latency_s: float = 0.0,
    jitter_s: float = 0.0,
    drop_rate: float = 0.0,
    bus_load: float = 0.0,
) -> TimingSpec:
    return TimingSpec(name, period_ms / 1000.0, latency_s, jitter_s, drop_rate, bus_load)


TIMINGS: dict[str, TimingSpec] = {
    t.name: t
    for t in (
        TimingSpec("continuous"),
        _can("can-1ms", 1),
        _can("can-5ms", 5),
        _can("can-10ms", 10),
        _can("can-20ms", 20),
        _can("can-10ms-lat2ms", 10, latency_s=0.002),
        _can("can-10ms-lat5ms", 10, latency_s=0.005),
        _can("can-10ms-jit1ms", 10, jitter_s=0.001),
        _can("can-10ms-jit2ms", 10, jitter_s=0.002),
        _can("can-10ms-loss1", 10, drop_rate=0.01),
        _can("can-10ms-loss5", 10, drop_rate=0.05),
        _can("can-10ms-load50", 10, bus_load=0.5),
    )
}

ABLATION_TIMINGS: dict[str, TimingSpec] = {
    t.name: t
    for ms in (1, 5, 10, 20)
    for t in (
        TimingSpec(f"zoh-{ms}ms", period_s=ms / 1000.0, bus=False, quantize=False),
        TimingSpec(f"zohq-{ms}ms", period_s=ms / 1000.0, bus=False, quantize=True),
    )
}
"""The direct loop at each bus period: exact (``zoh-``) and DBC-quantised (``zohq-``)."""

ALL_TIMINGS: dict[str, TimingSpec] = {**TIMINGS, **ABLATION_TIMINGS}
