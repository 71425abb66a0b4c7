"""The tables every tool shares: roads, actuators, controller variants, timings.

One place for the presets the study, the real-bus study, the jitter suite, the benchmarks and
the plant's command line build their runs from (a :class:`tools.common.stop.Stop` names them,
:mod:`tools.common.runs` builds them): the roads of the paper (:data:`ROADS`, built by
:func:`make_road_of`), the actuators (:data:`ACTUATORS`), the controller variants
(:data:`VARIANTS`), the timings of the study (:data:`TIMINGS`, :data:`ABLATION_TIMINGS`), the
panic stop's constants, the plant's tyre models (:data:`TYRES`, :func:`friction_of`) and how the
ECU's model may differ from the plant's (:class:`EcuMismatch`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any, Literal

from plant.actuator import ActuatorParams
from plant.road import Road, constant
from plant.road import step as road_step
from plant.tyre import BURCKHARDT_SURFACES, Burckhardt, FrictionModel, PaperFriction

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


Tyre = Literal["paper", "burckhardt"]
TYRES: tuple[Tyre, ...] = ("paper", "burckhardt")
"""The plant's tyre model: ``paper``, eq. (6) corrected (what the ECU's model is, so the ECU
knows the tyre exactly); ``burckhardt``, Burckhardt's eq. (5) with its speed term
(:class:`plant.tyre.Burckhardt`) in the shape of :data:`BURCKHARDT_SHAPES`, scaled to the
surface's μ0 (:func:`friction_of` builds either)."""

BURCKHARDT_SHAPES: dict[float, str] = {0.85: "dry_asphalt", 0.2: "snow"}
"""μ0 of a paper surface -> the Burckhardt coefficient set (:data:`plant.tyre.BURCKHARDT_SURFACES`)
whose shape the ``burckhardt`` tyre takes on it. Dry asphalt for the paper's dry road; for its
icy road (μ0 = 0.2) snow, the published set whose peak (0.19) is nearest: Burckhardt's ice
peaks at 0.05 and, with c3 = 0, has no falling branch at all. The set's c1 and c3 are scaled so
that the peak at v = 0 is the surface's μ0: the level stays the paper's (a wrong level is the
μ0 mismatch of :class:`EcuMismatch`), the shape does not (dry: peak at λ = 0.17, μ(1) = 0.65 of
the peak where eq. (6) gives 0.385; snow: peak at λ = 0.06, nearly flat beyond) and μ falls with
speed by e^(−c4 λ v) (c4 = 0.02 s/m: 7 % at the dry peak from 80 km/h)."""


@dataclass(frozen=True, slots=True)
class EcuMismatch:
    """How the ECU's model (:class:`ecu.model.NominalModel`) differs from the plant it drives.

    The defaults are no mismatch: the ECU's μ0 is the road's at the start of the stop and its
    m, r and kb are the plant's. A factor f makes the ECU's value f × the plant's.

    Parameters
    ----------
    mu0
        The μ0 the ECU's friction model uses; None: the road's at the start of the stop.
    gain_factor, radius_factor, mass_factor
        The ECU's kb, wheel radius r and mass m ÷ the plant's (> 0).
    """

    mu0: float | None = None
    gain_factor: float = 1.0
    radius_factor: float = 1.0
    mass_factor: float = 1.0

    def __post_init__(self) -> None:
        if self.mu0 is not None and not (math.isfinite(self.mu0) and self.mu0 > 0.0):
            raise ConfigError(f"EcuMismatch.mu0 must be positive, got {self.mu0!r}")
        for name in ("gain_factor", "radius_factor", "mass_factor"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"EcuMismatch.{name} must be positive, got {value!r}")

    @property
    def key(self) -> str:
        """The part of a run's key that names the mismatch ("" for none)."""
        parts = [] if self.mu0 is None else [f"_ecumu0-{self.mu0:g}"]
        for tag, value in (("kb", self.gain_factor), ("r", self.radius_factor),
                           ("m", self.mass_factor)):  # fmt: skip
            if value != 1.0:
                parts.append(f"_ecu{tag}x{value:g}")
        return "".join(parts)

    def as_dict(self) -> dict[str, Any]:
        """The mismatch as a results.json object."""
        return asdict(self)


NO_MISMATCH = EcuMismatch()
"""The ECU's model equal to the plant's."""


def friction_of(
    mu0: float, lambda0: float = DEFAULT_LAMBDA0, tyre: Tyre = "paper"
) -> FrictionModel:
    """The plant's friction model of a surface of peak ``mu0`` (:data:`TYRES`).

    ``paper``: eq. (6) corrected with slip optimum ``lambda0``. ``burckhardt``: the Burckhardt
    set of :data:`BURCKHARDT_SHAPES` for ``mu0`` with c1 and c3 multiplied by μ0 ÷ the set's
    own peak, so that its peak at v = 0 is ``mu0`` (the set's peak slip and speed term are its
    own; ``lambda0`` is not used).

    Raises
    ------
    ConfigError
        An unknown tyre, or a μ0 without a Burckhardt shape.
    """
    if tyre == "paper":
        return PaperFriction(mu0=mu0, lambda0=lambda0)
    if tyre != "burckhardt":
        raise ConfigError(f"unknown tyre {tyre!r}; known: {', '.join(TYRES)}")
    shape = BURCKHARDT_SHAPES.get(mu0)
    if shape is None:
        known = ", ".join(f"{m:g}" for m in BURCKHARDT_SHAPES)
        raise ConfigError(f"no Burckhardt shape for μ0 = {mu0:g}; known: {known}")
    base = BURCKHARDT_SURFACES[shape]
    scale = mu0 / base.peak_mu
    return Burckhardt(base.c1 * scale, base.c2, base.c3 * scale, base.c4)


def make_road_of(
    road_name: str,
    lambda0: float = DEFAULT_LAMBDA0,
    change_m: float = ICE_CHANGE_M,
    *,
    tyre: Tyre = "paper",
) -> Road:
    """The plant's road ``road_name`` of :data:`ROADS`: slip optimum ``lambda0``, the surface
    changing ``change_m`` into the stop (by distance) if it changes, each surface on the tyre
    model ``tyre`` (:func:`friction_of`)."""
    first, after = ROADS[road_name]
    model = friction_of(first, lambda0, tyre)
    if after is None:
        return constant(model)
    return road_step(model, friction_of(after, lambda0, tyre), change_m, "distance")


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
