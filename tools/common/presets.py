"""The tables every tool shares: roads, actuators, controller variants, timings, run specs.

One place for the presets the study, the real-bus study, the jitter suite, the benchmarks and
the plant's command line build their runs from (:mod:`tools.common.runs` builds them): the
roads of the paper (:data:`ROADS`, changed at :data:`ICE_CHANGE_M` or a given distance), the
actuators (:data:`ACTUATORS`), the controller variants (:data:`VARIANTS`), the timings of the
study (:data:`TIMINGS`, :data:`ABLATION_TIMINGS`), the panic stop's constants, the plant's tyre
models (:data:`TYRES`), how the ECU's model may differ from the plant (:class:`EcuMismatch`) and
one run of the study (:class:`RunSpec`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from plant.actuator import ActuatorParams
from plant.hydraulics import Authority
from plant.instruments import Hydraulics, VehicleSpeedSource, WheelSensor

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
(:func:`tools.common.runs.make_road_of` builds each)."""

ACTUATORS: dict[str, Callable[[], ActuatorParams]] = {
    "fast": ActuatorParams.fast,
    "table2": ActuatorParams.table2,
}
"""Actuator presets by name (:mod:`plant.actuator`): τ = 0.03 s, and Table 2's τ = 0.3 s."""

Tyre = Literal["paper", "burckhardt"]
TYRES: tuple[Tyre, ...] = ("paper", "burckhardt")
"""The plant's tyre model: ``paper``, eq. (6) corrected (what the ECU's model is, so the ECU
knows the tyre exactly); ``burckhardt``, Burckhardt's eq. (5) with its speed term
(:class:`plant.tyre.Burckhardt`) in the shape of :data:`BURCKHARDT_SHAPES`, scaled to the
surface's μ0 (:func:`tools.common.runs.friction_of` builds either)."""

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

PLANT_STEP_S = 1e-3
"""The plant's integration step of every simulated run [s]."""
MAX_RUN_S = 30.0
"""Longest simulated stop [s]: a run not stopped by then ends (and says so)."""
DRIVER_PRESSURE_BAR = 150.0
"""A panic stop from t = 0 (a step): 150 bar × 10 Nm/bar > 1200 Nm, the driver cap never binds."""

VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "default-fbl": ("fbl", {}),
    "default-fblpid": ("fblpid", {}),
    "printed-eq12": ("fbl", {"slip_model": "printed"}),
    "structure-b": ("fblpid", {"structure": "virtual"}),
    "structure-c": ("fblpid", {"structure": "both"}),
    "antiwindup": ("fblpid", {"anti_windup": "clamping"}),
    "no-abs": ("none", {}),
    "pi": ("pi", {}),
    "rule": ("rule", {}),
    "estimated-fbl": ("fbl", {"friction": "estimated"}),
    "estimated-fblpid": ("fblpid", {"friction": "estimated"}),
}
"""Variant name -> (controller, make_controller options)."""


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


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One run of the study (see the module docstring)."""

    group: str
    variant: str
    controller: str
    road: str
    tau_s: float
    timing: TimingSpec
    lambda0: float = DEFAULT_LAMBDA0
    kappa: float = DEFAULT_KAPPA
    options: Mapping[str, Any] = field(default_factory=dict)
    log: bool = False
    hydraulics_authority: Authority = "conventional"
    #: SecOC on the simulated bus (a key per run, :func:`vbus.secoc_store.run_key`); the
    #: physics is the same as without, only the frames' bytes 4-7 and their cost differ.
    secoc: bool = False
    #: The real-car options (:mod:`plant.instruments`), on the simulated bus only: the
    #: plant's wheel-speed sensor, whether plant and ECU measure or estimate the vehicle
    #: speed (both nodes alike), and the plant's hydraulics. The defaults are the paper's.
    wheel_sensor: WheelSensor = "ideal"
    vehicle_speed: VehicleSpeedSource = "measured"
    hydraulics: Hydraulics = "lag"
    #: The plant's tyre model (:data:`TYRES`); the ECU's stays eq. (6).
    tyre: Tyre = "paper"
    #: How the ECU's model differs from the plant's (:class:`EcuMismatch`).
    ecu_mismatch: EcuMismatch = NO_MISMATCH

    def __post_init__(self) -> None:
        real_car = self.real_car_suffix
        if real_car and not self.timing.on_bus:
            raise ConfigError(
                f"{real_car.strip('_')}: the wheel sensor, speed estimation and valve "
                "hydraulics are node options, for timings on the simulated bus only"
            )

    @property
    def real_car_suffix(self) -> str:
        """The non-default real-car options as a key suffix ('' at the defaults)."""
        extra = ""
        if self.wheel_sensor != "ideal":
            extra += f"_ws-{self.wheel_sensor}"
        if self.vehicle_speed != "measured":
            extra += f"_v-{self.vehicle_speed}"
        if self.hydraulics != "lag":
            extra += f"_hyd-{self.hydraulics}"
        return extra

    @property
    def mu0(self) -> float:
        """μ0 at the start of the stop."""
        return ROADS[self.road][0]

    @property
    def key(self) -> str:
        """A unique, file-name-safe name."""
        extra = ""
        if self.lambda0 != DEFAULT_LAMBDA0:
            extra += f"_l0-{self.lambda0:g}"
        if self.kappa != DEFAULT_KAPPA:
            extra += f"_k-{self.kappa:g}"
        if self.tyre != "paper":
            extra += f"_tyre-{self.tyre}"
        extra += self.ecu_mismatch.key
        extra += self.real_car_suffix
        return f"{self.variant}_{self.road}_tau{self.tau_s:g}_{self.timing.name}{extra}"
