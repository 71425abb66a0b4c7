"""The study's "A real car" section: the matrix of real-car factors, its runs and rows, the verdict.

Every controller of :data:`CONTROLLERS` stops on every road of :data:`ROADS_COMPARED` behind the
simulated CAN bus (:data:`TIMING`, the fast actuator τ = :data:`TAU_S`) under each
configuration of :func:`configurations`: the *ideal* car of the paper's reproduction, each
real-car factor alone (the wheel-speed sensor, the estimated vehicle speed, the valve
hydraulics, and each model-mismatch case of :data:`MISMATCH_CASES`) and all of them together.

A factor is data: the :class:`tools.common.stop.Stop` fields it sets. A factor whose fields the
stop does not have (yet) is listed as not available and runs nowhere, so a new factor drops in
by the fields it names.

Mismatch cases. The tyre (the plant on Burckhardt's model, the ECU on eq. 6) is the mismatch
every real car has: it goes into *all*. The ECU's μ0 of the other paper surface (it believes
ice on the dry road and dry on the icy one) is a wrong friction level in both directions; on
dry→ice the ECU of every configuration already believes dry on the ice after the change. The
calibration errors kb ±25 %, r ±3 % and m ±10 % each run in both directions: a calibration
does not know the sign of its error, so *all* takes none of them (picking a sign would pick
the answer).

Replicas. A stop behind the valve modulator has no single stopping distance: the valve logic
switches on thresholds, so a frame some microseconds later or another accelerometer noise gives
another pulse train and, through a late wheel lock, a distance some ±10 % away. So every cell
runs :attr:`CarConfig.replicas` times (:class:`Replica`), the replicas differing in what a real
car does not control: replica k of N starts the plant's schedules k/N of the WHEEL_SPEED period
after the pedal and seeds the accelerometer's noise (and the bus) k further. Replica 0 is the
unshifted run, so one replica is the single run of before.

The verdict (:func:`tools.study.car_verdict.verdict`) compares FBL+PID with FBL and with the
rule-based ECU by the stopping distance ÷ its closed-form limit: the *gain* of FBL+PID over B
is 1 − ratio(FBL+PID) ÷ ratio(B), per replica pair (the same k for both). It is an *advantage*
when the gain is at or above :data:`MARGIN` in every replica, a *disadvantage* at or below
−:data:`MARGIN` in every replica, *even* when every replica is within ±:data:`MARGIN`, and
*within the spread* when the replicas disagree. The advantage *survives a real car* on a road
where it is an advantage in the ideal car and still one under *all*. The factor that *decides*
it is the single factor (a mismatch case counts as one) whose configuration lowers the median
gain most, on average over the roads where the ideal car has the advantage (over all roads when
it has none); it is settled only when it lowers the gain most in every replica. A road without
an advantage in the ideal car where *all* makes FBL+PID worse is named beside.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plant.limits import road_min_stopping_distance_m
from plant.params import VehicleParams
from plant.vehicle import STOP_SPEED_M_S
from tools.common import metrics
from tools.common.presets import (
    ACTUATOR_TAU,
    ICE_CHANGE_M,
    ROADS,
    TIMINGS,
    VARIANTS,
    ConfigError,
    EcuMismatch,
    TimingSpec,
)
from tools.common.replica import MAX_REPLICAS, StartShift, StopReplica
from tools.common.runs import run_can, trace_of
from tools.common.stop import RunSpec, Stop
from tools.study import report_chattering
from tools.study.car_records import CarSectionConfig
from tools.study.matrix import config_names
from tools.study.rows import slip_reference

GROUP = "real-car"
"""The :attr:`tools.common.stop.RunSpec.group` of the section's runs."""

CONTROLLERS: tuple[tuple[str, str], ...] = (
    ("default-fbl", "FBL"),
    ("default-fblpid", "FBL+PID"),
    ("pi", "PI"),
    ("rule", "rule-based"),
    ("no-abs", "no ABS"),
)
"""(variant of :data:`tools.common.presets.VARIANTS`, label) of every controller compared."""

ROADS_COMPARED: tuple[str, ...] = ("dry", "icy", "dry-ice")
"""The roads of the section."""

TIMING = "can-10ms"
"""The bus of every run: the ECU event-triggered on WHEEL_SPEED every 10 ms."""

TAU_S = ACTUATOR_TAU["fast"]
"""The lag actuator's τ [s] (the fast one: the valves of a real car build and dump in tens of
milliseconds, not in the paper's 0.3 s)."""

MARGIN = 0.01
"""|gain| below which two controllers' distances count as even (1 %: 0.3 m on dry, 1 m on ice)."""

REPLICAS = 5
"""Replicas of every cell by default (:class:`Replica`): each costs one more pass of the
section's runs (about 30 s on two cores)."""

QUICK_REPLICAS = 2
"""Replicas of every cell under ``--quick``."""

Settings = Callable[[str], Mapping[str, Any]]
"""A factor's Stop field values for a road."""


def _fixed(**fields: Any) -> Settings:
    return lambda road: fields


def other_surface_mu0(road: str) -> float:
    """μ0 of the paper surface (dry or icy) the road does not start on."""
    start = ROADS[road][0]
    return next(mu for mu in (ROADS["dry"][0], ROADS["icy"][0]) if mu != start)


@dataclass(frozen=True)
class Factor:
    """One real-car factor (or mismatch case) as the :class:`tools.common.stop.Stop` fields it
    sets.

    ``name`` is its results key, ``factor`` the factor it belongs to (``sensor``,
    ``estimation``, ``valves``, ``mismatch``), ``label`` the report's words, ``settings`` the
    field values per road, ``fields`` the Stop fields they need.
    """

    name: str
    factor: str
    label: str
    settings: Settings
    fields: tuple[str, ...]

    @property
    def available(self) -> bool:
        """True when a stop has every field the factor sets."""
        have = {f.name for f in dataclasses.fields(Stop)}
        return set(self.fields) <= have


def _factor(name: str, factor: str, label: str, **fields: Any) -> Factor:
    """A factor setting ``fields`` to the same values on every road."""
    return Factor(name, factor, label, _fixed(**fields), tuple(fields))


SENSOR_FACTORS: tuple[Factor, ...] = (
    _factor("sensor", "sensor", "tone-wheel wheel-speed sensor", wheel_sensor="tone-wheel"),
    _factor(
        "estimation",
        "estimation",
        "vehicle speed estimated by the ECU (accelerometer)",
        vehicle_speed="estimated",
    ),
    _factor("valves", "valves", "valve hydraulics", hydraulics="valves"),
)
"""The sensing and hydraulics factors of the nodes."""


def _mismatch(name: str, label: str, **factors: float) -> Factor:
    return _factor(name, "mismatch", label, ecu_mismatch=EcuMismatch(**factors))


MISMATCH_CASES: tuple[Factor, ...] = (
    _factor("tyre", "mismatch", "plant on Burckhardt's tyre, ECU on eq. (6)", tyre="burckhardt"),
    Factor("mu0", "mismatch", "ECU's μ0 of the other surface (ice on dry, dry on ice)",
           lambda road: {"ecu_mismatch": EcuMismatch(mu0=other_surface_mu0(road))},
           ("ecu_mismatch",)),
    _mismatch("kb-25", "ECU's kb −25 %", gain_factor=0.75),
    _mismatch("kb+25", "ECU's kb +25 %", gain_factor=1.25),
    _mismatch("r-3", "ECU's r −3 %", radius_factor=0.97),
    _mismatch("r+3", "ECU's r +3 %", radius_factor=1.03),
    _mismatch("m-10", "ECU's m −10 %", mass_factor=0.9),
    _mismatch("m+10", "ECU's m +10 %", mass_factor=1.1),
)  # fmt: skip
"""The model-mismatch cases (see the module docstring for the choice)."""

IN_ALL: tuple[str, ...] = ("sensor", "estimation", "valves", "tyre")
"""The factors *all* combines (those available)."""


@dataclass(frozen=True)
class Configuration:
    """A set of factors run together: ``ideal`` (none), one factor, or ``all``."""

    name: str
    label: str
    parts: tuple[Factor, ...]

    def settings(self, road: str) -> dict[str, Any]:
        """The Stop field values of the configuration on ``road``."""
        out: dict[str, Any] = {}
        for part in self.parts:
            out.update(part.settings(road))
        return out

    @property
    def factor(self) -> str:
        """``ideal``, ``all`` or the factor of its one part."""
        if self.name in ("ideal", "all"):
            return self.name
        return self.parts[0].factor


def all_factors() -> tuple[Factor, ...]:
    """Every factor and mismatch case, available or not."""
    return SENSOR_FACTORS + MISMATCH_CASES


def configurations(names: Sequence[str] | None = None) -> list[Configuration]:
    """The ideal configuration, each available factor alone, and all together.

    ``names``: keep only these factors (names of :func:`all_factors`); None: every one.
    *all* combines the available factors of :data:`IN_ALL` among those kept (with one, it is
    that factor's configuration again and shares its runs); it is left out without any.
    """
    factors = [f for f in all_factors() if f.available and (names is None or f.name in names)]
    out = [Configuration("ideal", "ideal (the paper's car behind the bus)", ())]
    out += [Configuration(f.name, f.label, (f,)) for f in factors]
    combined = tuple(f for f in factors if f.name in IN_ALL)
    if combined:
        label = " + ".join(f.name for f in combined)
        out.append(Configuration("all", f"all available together: {label}", combined))
    return out


def unavailable() -> list[Factor]:
    """The factors a stop cannot set (yet)."""
    return [f for f in all_factors() if not f.available]


@dataclass(frozen=True)
class CarConfig:
    """What the section runs: controllers (variants), roads, factors (None: all) and the
    replicas of every cell (:class:`Replica`)."""

    variants: tuple[str, ...] = tuple(v for v, _ in CONTROLLERS)
    roads: tuple[str, ...] = ROADS_COMPARED
    factors: tuple[str, ...] | None = None
    replicas: int = REPLICAS

    def as_record(self) -> CarSectionConfig:
        """The section's ``config`` in results.json."""
        return CarSectionConfig(
            variants=list(self.variants),
            roads=list(self.roads),
            factors=None if self.factors is None else list(self.factors),
            replicas=self.replicas,
        )


QUICK = CarConfig(
    variants=("default-fbl", "default-fblpid", "rule"),
    roads=("dry",),
    factors=("tyre",),
    replicas=QUICK_REPLICAS,
)
"""The section under ``--quick``: three controllers on dry, ideal and the tyre mismatch."""


def config_replicas(value: Any) -> int:
    """``real_car.replicas``: an integer in [1, :data:`MAX_REPLICAS`], never a float truncated,
    a boolean or a string (else :class:`ConfigError`)."""
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_REPLICAS:
        raise ConfigError(
            f"real_car.replicas: expected an integer from 1 to {MAX_REPLICAS}, got {value!r}"
        )
    return value


def car_config(table: Mapping[str, Any] | None, quick: bool) -> CarConfig:
    """The section's configuration: the ``real_car`` table of a study config file
    (``variants``, ``roads``, ``factors``: lists of names; ``replicas``: an integer) over the
    default (or --quick) one."""
    base = QUICK if quick else CarConfig()
    if table is None:
        return base
    if not isinstance(table, Mapping):
        raise ConfigError("real_car: expected a table")
    unknown = set(table) - {"variants", "roads", "factors", "replicas"}
    if unknown:
        raise ConfigError(f"real_car: unknown key(s): {', '.join(sorted(unknown))}")
    if "replicas" in table:
        base = dataclasses.replace(base, replicas=config_replicas(table["replicas"]))
    known = {
        "variants": [v for v, _ in CONTROLLERS],
        "roads": list(ROADS),
        "factors": [f.name for f in all_factors()],
    }
    chosen: dict[str, Any] = {
        key: tuple(
            config_names({f"real_car.{key}": table[key]}, f"real_car.{key}", dict.fromkeys(names))
        )
        for key, names in known.items()
        if key in table
    }
    return dataclasses.replace(base, **chosen)


@dataclass(frozen=True)
class Cell:
    """One (configuration, controller, road) of the matrix and the spec that runs it."""

    configuration: Configuration
    variant: str
    road: str
    spec: RunSpec


def base_spec(variant: str, road: str) -> RunSpec:
    """The ideal run of ``variant`` on ``road`` (:data:`TIMING`, τ = :data:`TAU_S`, the road
    changing where the reproduction's does)."""
    stop = Stop(**VARIANTS[variant], road=road, tau_s=TAU_S, change_m=ICE_CHANGE_M)
    return RunSpec(GROUP, variant, stop, TIMINGS[TIMING])


def build_cells(config: CarConfig) -> list[Cell]:
    """Every cell of the section, configuration by configuration, road by road."""
    cells = []
    for conf in configurations(config.factors):
        for road in config.roads:
            for variant in config.variants:
                base = base_spec(variant, road)
                stop = calibrated(dataclasses.replace(base.stop, **conf.settings(road)))
                cells.append(Cell(conf, variant, road, dataclasses.replace(base, stop=stop)))
    return cells


CALIBRATED = ("pi", "rule")
"""The baselines that take their calibration for the hydraulics they drive."""


def calibrated(stop: Stop) -> Stop:
    """``stop`` with a baseline ECU's calibration for its hydraulics, as a real ABS is
    calibrated for its hydraulic unit (:mod:`ecu.control.calibration`): ``valves`` for the
    valve modulator, ``fast`` for the lag of τ = :data:`TAU_S`; other controllers unchanged."""
    if stop.controller not in CALIBRATED:
        return stop
    entry = "valves" if stop.hydraulics == "valves" else "fast"
    return dataclasses.replace(stop, options={**stop.options, "calibration": entry})


def unique_specs(cells: Sequence[Cell]) -> list[RunSpec]:
    """The cells' specs without repeats (a factor that leaves a run unchanged shares it)."""
    return list({c.spec.key: c.spec for c in cells}.values())


@dataclass(frozen=True, slots=True)
class Replica(StopReplica):
    """Replica ``index`` of ``count`` of a cell's run ``spec``: the same stop, started at
    another instant of the bus schedule and with another noise (module docstring).

    It stands for its spec where the study's runner reads one (``key``, ``stop``, ``timing``).
    ``index`` and ``count`` are checked and read by :class:`tools.common.replica.StopReplica`.
    """

    spec: RunSpec

    @property
    def key(self) -> str:
        """The spec's key and the replica's (unique over a section's runs)."""
        return self.replica_key(self.spec.key)

    @property
    def stop(self) -> Stop:
        """The spec's stop."""
        return self.spec.stop

    @property
    def timing(self) -> TimingSpec:
        """The spec's timing."""
        return self.spec.timing

    @property
    def shift(self) -> StartShift:
        """The plant's start: ``index``/``count`` of the WHEEL_SPEED period after the pedal,
        the accelerometer's seed ``index`` further (replica 0: unshifted)."""
        return self.start_shift(round(self.spec.timing.period_s * 1e9))


def replicas(specs: Sequence[RunSpec], count: int) -> list[Replica]:
    """``count`` replicas of each spec, spec by spec."""
    return [Replica(spec, index=k, count=count) for spec in specs for k in range(count)]


def execute(replica: Replica, seed: int, out: Path) -> dict[str, Any]:
    """Run ``replica`` on the simulated bus; its measured figures, keyed as the fields of
    :class:`tools.study.car_records.CarReplica` and its spec's ``key``.

    The estimation error is the one :func:`tools.common.runs.run_can` reports (the ECU's
    logged reference speed against the plant's true speed), None when the ECU measures it.

    The distance limit is the closed form on the road the plant drives
    (:func:`plant.limits.road_min_stopping_distance_m`, each surface at its peak μ: Burckhardt's
    speed term only lowers μ, so it stays a lower bound). ``out`` is unused (no logs).
    """
    del out
    spec = replica.spec
    car = spec.stop.car()
    shift = replica.shift
    states, cmd_t, cmd_nm, frames = run_can(spec, car, replica.bus_seed(seed), None, shift)
    estimate = frames.get("speed_estimate")  # only when the ECU estimates the speed
    trace = trace_of(car, states, cmd_t, cmd_nm)
    row = metrics.run_metrics(trace, slip_reference(trace.t_s))
    limit = road_min_stopping_distance_m(
        spec.stop.road_model(), VehicleParams(), spec.stop.speed_m_s, STOP_SPEED_M_S
    )
    distance = row.stopping_distance_m
    t_stop = row.stopping_time_s
    steady = row.chattering_steady.torque
    return {
        "key": spec.key,
        "index": replica.index,
        "start_offset_ns": shift.schedule_offset_ns,
        "noise_seed_offset": shift.noise_seed_offset,
        "stopped": bool(states[-1].v_m_s <= STOP_SPEED_M_S + 1e-9) and math.isfinite(distance),
        "stopping_distance_m": distance,
        "limit_distance_m": limit,
        "limit_ratio": distance / limit,
        "stopping_time_s": t_stop,
        "lock_time_s": row.lock_fraction * t_stop,
        "chattering_rms_nm": steady.rms_hf_hann_nm,
        "chattering_fraction": report_chattering.torque_fraction(steady),
        "chattering_tv_per_s": steady.tv_per_s,
        "estimation_rms_m_s": None if estimate is None else float(estimate["rms_m_s"]),
        "estimation_worst_m_s": None if estimate is None else float(estimate["worst_m_s"]),
    }
