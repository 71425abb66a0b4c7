"""The section 'A real car' of ``brake-study``'s ``results.json``: its typed records.

:class:`CarSection` is the ``real_car`` object (:func:`tools.study.car_verdict.section_doc`
builds it; :mod:`tools.study.report_car` and :mod:`tools.study.figures_car` read it): what ran,
the configurations of real-car factors, one :class:`CarRow` per controller, road and
configuration (its figures the medians over the cell's replicas, each replica a
:class:`CarReplica`), and the :class:`CarVerdict` of FBL+PID against each other controller
(the rule: :mod:`tools.study.car`). Records: :mod:`tools.common.records`; the reference:
``docs/RESULTS.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from tools.common.records import Record

ChatteringWord = Literal["less", "more", "similar", "both ≈ 0"]
"""FBL+PID's steady-window torque chattering against FBL's, by the claim section's rule
(:func:`tools.study.report_chattering.compare`)."""

Outcome = Literal["advantage", "disadvantage", "even", "within the spread"]
"""A gain over the replicas: at or above the margin in every replica, at or below minus the
margin in every replica, within ± the margin in every replica, or none of these
(:func:`tools.study.car_verdict.outcome`)."""

Survival = Literal["yes", "in part", "no", "within the spread", "nothing to survive", "not tested"]
"""Whether FBL+PID's advantage in the ideal car survives a real car
(:func:`tools.study.car_verdict.compare`)."""


@dataclass(frozen=True, slots=True)
class CarSectionConfig(Record):
    """What the section ran (:class:`tools.study.car.CarConfig`)."""

    variants: list[str]  #: the controllers compared (variants of tools.study.car.CONTROLLERS)
    roads: list[str]  #: the roads (of tools.study.car.ROADS_COMPARED)
    factors: list[str] | None  #: the real-car factors kept (null: every available one)
    replicas: int  #: the runs of every cell (tools.study.car.Replica)


@dataclass(frozen=True, slots=True)
class CarConfiguration(Record):
    """A set of real-car factors run together (:class:`tools.study.car.Configuration`)."""

    name: str  #: ideal, the name of its one factor or mismatch case, or all
    factor: str  #: ideal, sensor, estimation, valves, mismatch or all
    label: str  #: the report's words
    parts: list[str]  #: the factors it combines (none: the ideal car)


@dataclass(frozen=True, slots=True)
class CarUnavailable(Record):
    """A real-car factor no stop can set in this build (it runs nowhere)."""

    name: str  #: the factor's name
    label: str  #: the report's words
    fields: list[str]  #: the tools.common.stop.Stop fields it needs and the stop lacks


@dataclass(frozen=True, slots=True)
class CarReplica(Record):
    """One replica of a cell: the run started at another instant of the bus schedule, with
    another noise (tools.study.car.Replica)."""

    index: int  #: k of 0 … replicas − 1 (0: the unshifted run)
    #: the plant's frames start this long after the pedal: k ÷ replicas of the WHEEL_SPEED
    #: period [ns]
    start_offset_ns: int
    noise_seed_offset: int  #: added to the accelerometer's and the bus's seeds: k
    stopped: bool  #: reached 4 km/h within the time limit
    stopping_distance_m: float  #: from 80 km/h to 4 km/h [m]
    limit_ratio: float  #: stopping_distance_m ÷ the row's limit_distance_m [-]
    lock_time_s: float  #: time with λ > 0.9 [s]


@dataclass(frozen=True, slots=True)
class CarRow(Record):
    """One row of the section: a controller on a road under one configuration, its figures
    the medians over the cell's replicas (with one replica: that run's)."""

    configuration: str  #: ideal, a factor or mismatch case, or all
    factor: str  #: ideal, sensor, estimation, valves, mismatch or all
    variant: str  #: the variant (of tools.study.car.CONTROLLERS)
    controller: str  #: its controller (make_controller name)
    road: str  #: the road (of tools.study.car.ROADS_COMPARED)
    key: str  #: the run's RunSpec key (rows of equal runs share it, and the runs)
    stopped: bool  #: every replica reached 4 km/h within the time limit
    stopping_distance_m: float  #: from 80 km/h to 4 km/h, median over the replicas [m]
    stopping_distance_min_m: float  #: the shortest replica's [m]
    stopping_distance_max_m: float  #: the longest replica's [m]
    limit_distance_m: float  #: the closed-form limit on the plant's road [m]
    limit_ratio: float  #: the replicas' stopping distance ÷ limit_distance_m, median [-]
    stopping_time_s: float  #: stopping time [s]
    lock_time_s: float  #: time with λ > 0.9: lock fraction × stopping time [s]
    chattering_rms_nm: float  #: steady-window torque RMS above 10 Hz, Hann [Nm]
    #: chattering_rms_nm ÷ the window's mean torque (chatters at ≥ 1 %) [-]
    chattering_fraction: float
    chattering_tv_per_s: float  #: steady-window torque total variation per second [Nm/s]
    #: RMS of the ECU's vehicle-speed estimate's error; null when the ECU is given the speed
    #: [m/s]
    estimation_rms_m_s: float | None
    estimation_worst_m_s: float | None  #: its largest absolute error; null likewise [m/s]
    replicas: list[CarReplica]  #: every replica, in index order


@dataclass(frozen=True, slots=True)
class CarVerdict(Record):
    """FBL+PID (``a``) against another controller (``b``) over the rows
    (:func:`tools.study.car_verdict.compare`; the rule: :mod:`tools.study.car`)."""

    a: str  #: the variant judged (default-fblpid)
    b: str  #: the variant it is compared with
    #: {configuration: {road: gain}}, the median over the replica pairs (the same index for
    #: a and b) of gain = 1 − limit_ratio(a) ÷ limit_ratio(b) [-]
    gains: dict[str, dict[str, float]]
    #: {configuration: {road: [lowest, highest]}} gain over the replica pairs [-]
    gain_ranges: dict[str, dict[str, list[float]]]
    #: {configuration: {road: outcome}} of the gains over the replica pairs
    outcomes: dict[str, dict[str, Outcome]]
    #: the roads where a has the advantage in the ideal car (in every replica)
    ideal_roads: list[str]
    #: the roads where the ideal car's gain is within the spread
    ideal_unsettled: list[str]
    #: of ideal_roads, those where all the factors together keep it (empty without an all)
    survives_on: list[str]
    #: of them, those where all the factors together end it (even or a disadvantage in every
    #: replica; likewise)
    lost_on: list[str]
    #: of them, those where the gain with all the factors together is within the spread
    unsettled_on: list[str]
    #: the other roads, where all the factors together make a worse than b
    worse_on: list[str]
    #: does the advantage survive a real car (not tested: no configuration all)
    survives: Survival
    #: the factor whose configuration lowers the median gain most (null: no factor alone ran,
    #: or none lowers it: each leaves the gain or raises it)
    decisive: str | None
    #: per replica index, the factor whose configuration lowers that replica's gain most (null
    #: where none does; decisive is settled when every one is decisive)
    decisive_per_replica: list[str | None]
    #: {factor: mean loss of median gain against the ideal car} over ideal_roads (all roads
    #: when there are none) [-]
    erosion: dict[str, float]
    #: {factor: [lowest, highest]} of that loss over the replicas (each replica's gains) [-]
    erosion_ranges: dict[str, list[float]]
    #: {factor: roads where it alone ends an advantage of the ideal car (even or a disadvantage
    #: in every replica)}
    flips: dict[str, list[str]]


@dataclass(frozen=True, slots=True)
class CarSection(Record):
    """The section 'A real car': every controller on every road under each real-car
    configuration, and the verdict (:mod:`tools.study.car`)."""

    config: CarSectionConfig  #: what ran
    timing: str  #: the bus of every run (tools.study.car.TIMING)
    tau_s: float  #: the lag actuator's time constant τ of every run [s]
    margin: float  #: |gain| below which two controllers count as even [-]
    replicas: int  #: the runs of every cell (tools.study.car.Replica)
    configurations: list[CarConfiguration]  #: in the report's order, ideal first
    unavailable: list[CarUnavailable]  #: the factors this build cannot run
    rows: list[CarRow]  #: one per configuration, road and controller
    verdict: list[CarVerdict]  #: FBL+PID against FBL, then against the rule-based ECU (those run)
    #: {configuration: {road: word}}: FBL+PID's chattering against FBL's
    chattering: dict[str, dict[str, ChatteringWord]]
