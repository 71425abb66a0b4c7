"""What stop is run: the one case type of every tool, and the study's run of it.

:class:`Stop` describes one panic stop physically and as the ECU is configured for it: road,
start speed, actuator, controller and its options, the plant's hydraulics, SecOC. The study
(:class:`RunSpec`: a stop under a :class:`tools.common.presets.TimingSpec`, in a group and a
variant), the real-bus study (a :class:`Stop` run by two processes), the jitter suite
(:class:`tools.campaign.cases.Case`: a stop under a perturbation, with a seed) and the
benchmarks (:class:`tools.bench.sim.StopCase`: a stop at a control period) compose it with
what is their own; :mod:`tools.common.runs` builds the nodes and the bus of a stop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ecu.config import StepDt
from ecu.control import Controller, make_controller
from plant.actuator import ActuatorParams
from plant.hydraulics import AUTHORITIES, Authority
from plant.instruments import Hydraulics, VehicleSpeedSource, WheelSensor, option_problem
from plant.limits import min_stopping_distance_m
from plant.params import VehicleParams
from plant.road import Road
from plant.vehicle import STOP_SPEED_M_S, QuarterCar
from tools.common.presets import (
    ACTUATOR_TAU,
    DEFAULT_KAPPA,
    DEFAULT_LAMBDA0,
    NO_MISMATCH,
    PLANT_STEP_S,
    ROADS,
    TYRES,
    V0_KMH,
    EcuMismatch,
    TimingSpec,
    Tyre,
    make_road_of,
)

BUS_PREFIX = "bus"
"""A key's controller part for an ECU that is not ours (:attr:`Stop.controller` None)."""
SLIP_CONTROLLERS = ("fbl", "fblpid")
"""The controllers that take the slip dynamics' κ and a friction knowledge."""
FRICTIONS = ("nominal", "estimated")
"""A slip controller's friction knowledge (:mod:`ecu.estimation`)."""
STEP_DTS: tuple[StepDt, ...] = ("receive", "counter")
"""The ECU's sources of the event step's dt (:class:`ecu.config.EcuConfig`)."""
_SET_BY_STOP = frozenset({"mu0", "lambda0", "kappa_per_s", "friction"})
"""Controller options a stop sets from its own fields (never in :attr:`Stop.options`)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Stop:
    """One panic stop: the car, its road and brake, and the ECU's controller for it.

    Every field has the default of the stops the tools ran before it existed, so that a stop
    nobody sets a field of is the same stop. **A new stop setting** (a sensor, an estimator,
    a valve model, a model mismatch) goes here as a field whose default reproduces today's
    stops, validated in ``__post_init__``; the physics it changes is built from it in the
    methods below (:meth:`road_model`, :meth:`actuator_params`, :meth:`car`,
    :meth:`controller_options`) or in :func:`tools.common.runs.panic_stop_config` /
    :func:`tools.common.runs.stop_ecu_config` (the plant and ECU configurations). A feature
    names it in its keys and rows only where a run can differ in it (each keeps its own
    names, so that existing keys and results stay what they are).

    Parameters
    ----------
    road
        A road of :data:`tools.common.presets.ROADS`.
    speed_kmh
        Start speed [km/h]; the stop ends at 4 km/h.
    controller
        The ECU's controller (:func:`ecu.control.make_controller`); None: the ECU is not ours
        (the jitter suite's bus target), so nothing is claimed about it.
    tau_s
        The actuator's time constant [s] (:data:`tools.common.presets.ACTUATOR_TAU`: ``fast``
        0.03 s, the default: a production hydraulic unit; ``table2`` 0.3 s as printed); finite
        and at least the plant's integration step :data:`tools.common.presets.PLANT_STEP_S`
        (RK4 on the lag is unstable for a step above 2.8 τ).
    friction
        A slip controller's friction knowledge: ``nominal`` (the start road's μ0, the paper's
        assumption) or ``estimated`` (from the measured deceleration); None with no controller.
    lambda0, kappa
        The ECU's slip optimum λ0 (also the plant's tyre, every surface; in (0, 1), as
        ``brake-ecu --lambda0``) and the slip dynamics' κ [1/s] (slip controllers only; finite,
        >= 0, as ``--kappa``).
    options
        Further options of the controller (``slip_model``, ``structure``, ``anti_windup``);
        not μ0, λ0, κ or friction, which are the fields above.
    change_m
        Where a changing road (``dry-ice``, ``ice-dry``) changes, travelled distance [m];
        None: halfway through the closed-form stopping distance on the start surface.
    hydraulics_authority
        The plant's :data:`plant.hydraulics.Authority`.
    secoc
        SecOC on BRAKE_PRESSURE_CMD and BRAKE_DEMAND (in simulated time with a key per run,
        :func:`vbus.secoc_store.run_key`): the physics is the same as without.
    wheel_sensor, vehicle_speed, hydraulics
        The real-car options of the nodes (:mod:`plant.instruments`): the plant's wheel-speed
        sensor (``ideal``, ``tone-wheel``), whether plant and ECU measure or estimate the
        vehicle speed (``measured``, ``estimated``; both nodes alike) and the plant's
        hydraulics (``lag``, ``valves``). Node options: they need the nodes on a bus.
    step_dt
        Where the ECU's event-triggered step takes its dt (:class:`ecu.config.EcuConfig`):
        ``receive`` (receive times) or ``counter`` (alive-counter delta × period); on the bus
        only, the direct loop's step is fixed.
    tyre
        The plant's tyre model (:data:`tools.common.presets.TYRES`); the ECU's stays eq. (6).
    ecu_mismatch
        How the ECU's model differs from the plant's
        (:class:`tools.common.presets.EcuMismatch`; by default it does not).
    """

    road: str = "dry"
    speed_kmh: float = V0_KMH
    controller: str | None = "fblpid"
    tau_s: float = ACTUATOR_TAU["fast"]
    friction: str | None = "nominal"
    lambda0: float = DEFAULT_LAMBDA0
    kappa: float = DEFAULT_KAPPA
    options: Mapping[str, Any] = field(default_factory=dict, hash=False)
    change_m: float | None = None
    hydraulics_authority: Authority = "conventional"
    secoc: bool = False
    wheel_sensor: WheelSensor = "ideal"
    vehicle_speed: VehicleSpeedSource = "measured"
    hydraulics: Hydraulics = "lag"
    step_dt: StepDt = "receive"
    tyre: Tyre = "paper"
    ecu_mismatch: EcuMismatch = NO_MISMATCH

    def __post_init__(self) -> None:
        if self.road not in ROADS:
            raise ValueError(f"unknown road {self.road!r}; known: {', '.join(ROADS)}")
        if not 4.0 < self.speed_kmh <= 250.0:
            raise ValueError(f"speed_kmh must be in (4, 250], got {self.speed_kmh}")
        if not PLANT_STEP_S <= self.tau_s < math.inf:
            raise ValueError(
                f"tau_s must be a finite number >= the plant's step {PLANT_STEP_S:g} s, "
                f"got {self.tau_s}"
            )
        if not 0.0 < self.lambda0 < 1.0:
            raise ValueError(f"lambda0 must be in (0, 1), got {self.lambda0}")
        if not 0.0 <= self.kappa < math.inf:
            raise ValueError(f"kappa must be a finite number >= 0, got {self.kappa}")
        if self.controller is None:
            if self.friction is not None:
                raise ValueError("friction is the ECU's: None when the controller is not ours")
        elif self.friction not in FRICTIONS:
            raise ValueError(f"friction must be nominal or estimated, got {self.friction!r}")
        if self.hydraulics_authority not in AUTHORITIES:
            raise ValueError(
                f"unknown hydraulics {self.hydraulics_authority!r}; known: {', '.join(AUTHORITIES)}"
            )
        if self.change_m is not None and not self.change_m >= 0.0:
            raise ValueError(f"change_m must not be negative, got {self.change_m}")
        problem = option_problem(
            self.wheel_sensor, self.vehicle_speed, self.hydraulics, self.hydraulics_authority
        )
        if problem is not None:
            raise ValueError(problem)
        if self.step_dt not in STEP_DTS:
            raise ValueError(f"step_dt must be receive or counter, got {self.step_dt!r}")
        clash = _SET_BY_STOP.intersection(self.options)
        if clash:
            raise ValueError(f"options {', '.join(sorted(clash))}: set by the stop's own fields")
        if self.tyre not in TYRES:
            raise ValueError(f"unknown tyre {self.tyre!r}; known: {', '.join(TYRES)}")
        if not isinstance(self.ecu_mismatch, EcuMismatch):
            raise ValueError("ecu_mismatch must be an EcuMismatch")

    @property
    def mu0(self) -> float:
        """μ0 at the start of the stop (also the ECU's nominal μ0)."""
        return ROADS[self.road][0]

    @property
    def speed_m_s(self) -> float:
        """Start speed [m/s]."""
        return self.speed_kmh / 3.6

    @property
    def actuator(self) -> str:
        """The actuator preset's name (``fast``, ``table2``), else ``tau<τ>``."""
        names = [name for name, tau in ACTUATOR_TAU.items() if tau == self.tau_s]
        return names[0] if names else f"tau{self.tau_s:g}"

    @property
    def change_at_m(self) -> float | None:
        """Where the road changes [m] (:attr:`change_m` or its default), None on a uniform road."""
        if ROADS[self.road][1] is None:
            return None
        if self.change_m is not None:
            return self.change_m
        return 0.5 * min_stopping_distance_m(
            self.mu0, VehicleParams(), self.speed_m_s, STOP_SPEED_M_S
        )

    def key_part(self, *names: str) -> str:
        """The stop's part of a feature's key (file-name safe): the settings ``names`` in that
        order, joined by ``_``: ``controller`` (:data:`BUS_PREFIX` when not ours), ``road``,
        ``tau`` (``tau<τ>``), ``speed`` (``<v>kmh``)."""
        parts = {
            "controller": BUS_PREFIX if self.controller is None else self.controller,
            "road": self.road,
            "tau": f"tau{self.tau_s:g}",
            "speed": f"{self.speed_kmh:g}kmh",
        }
        return "_".join(parts[name] for name in names)

    @property
    def real_car(self) -> bool:
        """True if any real-car option differs from the paper's idealisation."""
        return bool(self.real_car_suffix)

    @property
    def real_car_suffix(self) -> str:
        """The non-default real-car options as a key suffix (``_ws-…``, ``_v-…``, ``_hyd-…``;
        '' at the defaults, so every existing key stays what it is)."""
        extra = ""
        if self.wheel_sensor != "ideal":
            extra += f"_ws-{self.wheel_sensor}"
        if self.vehicle_speed != "measured":
            extra += f"_v-{self.vehicle_speed}"
        if self.hydraulics != "lag":
            extra += f"_hyd-{self.hydraulics}"
        return extra

    @property
    def mismatch_suffix(self) -> str:
        """The non-default tyre and ECU mismatch as a key suffix ('' at the defaults)."""
        extra = "" if self.tyre == "paper" else f"_tyre-{self.tyre}"
        return extra + self.ecu_mismatch.key

    def real_car_options(self) -> dict[str, Any]:
        """The real-car fields of :class:`plant.config.PlantConfig` (the ECU's,
        ``vehicle_speed``, is set by :func:`tools.common.runs.stop_ecu_config`)."""
        return {
            "wheel_sensor": self.wheel_sensor,
            "vehicle_speed": self.vehicle_speed,
            "hydraulics": self.hydraulics,
        }

    def road_model(self) -> Road:
        """The plant's road."""
        change = self.change_at_m
        return make_road_of(
            self.road, self.lambda0, 0.0 if change is None else change, tyre=self.tyre
        )

    def actuator_params(self) -> ActuatorParams:
        """The plant's actuator."""
        return ActuatorParams(time_constant_s=self.tau_s)

    def car(self) -> QuarterCar:
        """Quarter car of Table 2 with the stop's actuator and road."""
        return QuarterCar(VehicleParams(), self.actuator_params(), self.road_model())

    def ecu_model_options(self) -> dict[str, float]:
        """The ECU model's parameters that :attr:`ecu_mismatch` sets apart from the plant's
        (:meth:`car`'s vehicle and actuator): each factor other than 1 times the plant's
        value, keyed as the :class:`ecu.model.NominalModel` field it sets (none without a
        mismatch)."""
        vehicle, actuator, mismatch = VehicleParams(), self.actuator_params(), self.ecu_mismatch
        out: dict[str, float] = {}
        for option, factor, plant_value in (
            ("gain_nm_per_bar", mismatch.gain_factor, actuator.gain_nm_per_bar),
            ("wheel_radius_m", mismatch.radius_factor, vehicle.wheel_radius_m),
            ("mass_kg", mismatch.mass_factor, vehicle.mass_kg),
        ):
            if factor != 1.0:
                out[option] = factor * plant_value
        return out

    def controller_options(self) -> dict[str, Any]:
        """Options of :func:`ecu.control.make_controller`: the ECU's nominal μ0 (start of the
        road, or the mismatch's) and λ0, a slip controller's κ and friction, the mismatch's
        model parameters (:meth:`ecu_model_options`), then :attr:`options`."""
        mu0 = self.mu0 if self.ecu_mismatch.mu0 is None else self.ecu_mismatch.mu0
        opts: dict[str, Any] = {"mu0": mu0, "lambda0": self.lambda0}
        if self.controller in SLIP_CONTROLLERS:
            opts["kappa_per_s"] = self.kappa
            opts["friction"] = self.friction
        opts.update(self.ecu_model_options())
        opts.update(self.options)
        return opts

    def make_controller(self) -> Controller[Any]:
        """The ECU's controller of the stop, as :class:`ecu.node.EcuNode` makes it.

        Raises
        ------
        ValueError
            The ECU is not ours (``controller`` None).
        """
        if self.controller is None:
            raise ValueError("no controller of ours in this stop (the ECU is not ours)")
        return make_controller(self.controller, **self.controller_options())

    def tuned_options(self) -> dict[str, Any]:
        """The controller options that differ from the defaults: :attr:`options`, then the
        friction knowledge unless nominal and the ECU's ``step_dt`` unless ``receive`` (the
        study's ``options`` of a row)."""
        out = dict(self.options)
        if self.friction not in (None, "nominal"):
            out["friction"] = self.friction
        if self.step_dt != "receive":
            out["step_dt"] = self.step_dt
        return out


@dataclass(frozen=True, slots=True)
class RunSpec:
    """One run of the study: a stop under a timing, in a group and a controller variant
    (:data:`tools.common.presets.VARIANTS`); ``log``: its frames go to a log file."""

    group: str
    variant: str
    stop: Stop
    timing: TimingSpec
    log: bool = False

    def __post_init__(self) -> None:
        if self.stop.real_car and not self.timing.on_bus:
            raise ValueError(
                f"{self.stop.real_car_suffix.strip('_')}: the wheel sensor, speed estimation and "
                f"valve hydraulics are node options; timing {self.timing.name} runs no nodes"
            )

    @property
    def key(self) -> str:
        """A unique, file-name-safe name."""
        stop = self.stop
        extra = ""
        if stop.lambda0 != DEFAULT_LAMBDA0:
            extra += f"_l0-{stop.lambda0:g}"
        if stop.kappa != DEFAULT_KAPPA:
            extra += f"_k-{stop.kappa:g}"
        extra += stop.mismatch_suffix + stop.real_car_suffix
        return f"{self.variant}_{stop.key_part('road', 'tau')}_{self.timing.name}{extra}"
