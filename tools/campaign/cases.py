"""The cases of the timing-jitter suite: braking scenarios × perturbations, and running one.

A :class:`Case` is a braking :class:`tools.common.stop.Stop` (road, speed, controller; its
``scenario`` in the JSON output, :func:`scenario_dict`) under one :class:`Perturbation` of the
frames the ECU receives (``WHEEL_SPEED`` and ``BRAKE_DEMAND``): sample period, fixed latency,
uniform jitter, independent loss, Gilbert–Elliott burst loss, duplicates, background bus
load, and at most one content fault (a frozen counter, corrupted
CRCs, a sensor that stops, replayed frames) in a window of the stop. Cases come from a grid
(:func:`grid`) or a seeded random sample (:func:`sample`); a case's own ``seed`` fixes every
random draw of its run, so a case gives the same result wherever it runs.

:func:`run_sim` runs a case in simulated time with :class:`ecu.node.EcuNode` on
:mod:`vbus.sim`; the plant sits behind :class:`tools.campaign.inject.FaultInjector`, which
injects the content fault and records what a test bench sees.
"""

from __future__ import annotations

import itertools
import random
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from dbc.codec import Codec
from dbc.secoc import SecOcContext
from ecu.config import EcuConfig
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.node import PlantNode, TraceSample, TraceSink
from tools.campaign.inject import FAULT_KINDS, ContentFault, FaultInjector, FaultKind
from tools.campaign.records import WallStats
from tools.campaign.trace import BoundedTrace
from tools.common.presets import MAX_RUN_S
from tools.common.records import ABSENT, Absent
from tools.common.replica import NO_SHIFT, StartShift
from tools.common.runs import (
    BACKGROUND_IDS,
    run_stop,
    stop_ecu_config,
    stop_nodes,
    stop_simulation,
)
from tools.common.stop import Stop
from vbus.presets import profile_from_dict
from vbus.secoc_store import run_key
from vbus.timing import TimingProfile

MS = 1_000_000
INPUTS = ("WHEEL_SPEED", "BRAKE_DEMAND")
"""The messages a perturbation applies to: what the ECU receives."""
DEFAULT_FAULTS: tuple[FaultKind, ...] = ("frozen-counter", "crc", "sensor-stop")
"""The content faults of a campaign unless told otherwise (grid and sample)."""


def case_dict(key: str, seed: int, stop: Stop, **what: Any) -> dict[str, Any]:
    """A case's description in the JSON output: its key, seed and stop (``scenario``, then
    ``what`` is done to it: a perturbation, an attack), and whether SecOC was on."""
    return {"key": key, "seed": seed, "scenario": scenario_dict(stop), **what, "secoc": stop.secoc}


def scenario_dict(stop: Stop) -> dict[str, Any]:
    """A case's stop as the suite's JSON ``scenario``: road, start speed, controller, actuator,
    friction knowledge and hydraulics (the settings a campaign varies)."""
    return {
        "road": stop.road,
        "speed_kmh": stop.speed_kmh,
        "controller": stop.controller,
        "actuator": stop.actuator,
        "friction": stop.friction,
        "hydraulics": stop.hydraulics_authority,
        # The real-car options only where set (the suite's JSON stays what it was without);
        # "hydraulics" is already the authority, so the model is "hydraulics_model".
        **(
            {
                "wheel_sensor": stop.wheel_sensor,
                "vehicle_speed": stop.vehicle_speed,
                "hydraulics_model": stop.hydraulics,
            }
            if stop.real_car
            else {}
        ),
    }


@dataclass(frozen=True, slots=True)
class Perturbation:
    """Timing and content perturbation of the ECU's input frames.

    Parameters
    ----------
    period_ms
        ``WHEEL_SPEED`` period (the ECU is configured for it too).
    latency_ms, jitter_ms
        Fixed delay and uniform release jitter bound.
    loss
        Independent loss probability per frame.
    burst_enter, burst_frames
        Gilbert–Elliott bursts: probability per frame of entering one, mean length in frames
        (every frame of a burst lost); ``burst_enter`` 0 disables them.
    duplicate
        Probability a frame is sent twice.
    bus_load
        Background load as a fraction of the bit rate (ids above and below ours).
    fault, fault_at_s, fault_s, fault_rate
        Content fault of ``WHEEL_SPEED`` in ``[fault_at_s, fault_at_s + fault_s)``, hitting
        each frame there with probability ``fault_rate``.
    """

    period_ms: float = 10.0
    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0
    burst_enter: float = 0.0
    burst_frames: float = 4.0
    duplicate: float = 0.0
    bus_load: float = 0.0
    fault: FaultKind = "none"
    fault_at_s: float = 0.5
    fault_s: float = 0.2
    fault_rate: float = 1.0

    def __post_init__(self) -> None:
        if not 0.5 <= self.period_ms <= 100.0:
            raise ValueError(f"period_ms must be in [0.5, 100], got {self.period_ms}")
        if self.fault not in FAULT_KINDS:
            raise ValueError(f"unknown fault {self.fault!r}; known: {', '.join(FAULT_KINDS)}")
        if min(self.latency_ms, self.jitter_ms, self.fault_at_s, self.fault_s) < 0:
            raise ValueError("latency, jitter and fault times must not be negative")
        if self.burst_frames < 1.0:
            raise ValueError("burst_frames must be at least 1")

    @property
    def period_ns(self) -> int:
        """``WHEEL_SPEED`` period [ns]."""
        return round(self.period_ms * MS)

    def content_fault(self) -> ContentFault:
        """The content fault as :class:`tools.campaign.inject.ContentFault`."""
        start = round(self.fault_at_s * 1e9)
        return ContentFault(
            self.fault, "WHEEL_SPEED", start, start + round(self.fault_s * 1e9), self.fault_rate
        )

    def message_profile(self) -> dict[str, Any]:
        """The impairment of an input message, in :func:`vbus.presets.profile_from_dict` form."""
        out: dict[str, Any] = {
            "latency_ns": round(self.latency_ms * MS),
            "drop": self.loss,
            "duplicate": self.duplicate,
        }
        if self.jitter_ms > 0:
            out["jitter"] = {"kind": "uniform", "bound_ns": round(self.jitter_ms * MS)}
        if self.burst_enter > 0:
            out["burst"] = {"p_enter": self.burst_enter, "p_exit": 1.0 / self.burst_frames}
        return out

    def timing_profile(self, seed: int) -> TimingProfile:
        """The simulated bus's profile: impairments on the inputs, the period, the load."""
        messages = {name: self.message_profile() for name in INPUTS}
        messages["WHEEL_SPEED"]["period_ns"] = self.period_ns
        data: dict[str, Any] = {"seed": seed, "ecu": {"mode": "event"}, "messages": messages}
        if self.bus_load > 0:
            data["bus"] = {"background_load": self.bus_load, "background_ids": BACKGROUND_IDS}
        return profile_from_dict(data, name="jitter-case")


@dataclass(frozen=True, slots=True)
class Case:
    """One run of the suite: a stop under a perturbation; ``key`` is unique in a campaign and
    file-name safe, ``seed`` fixes every random draw of the run. With ``stop.secoc`` the key is
    derived from the seed (:func:`vbus.secoc_store.run_key`), freshness state in memory."""

    key: str
    stop: Stop
    perturbation: Perturbation
    seed: int

    def as_dict(self) -> dict[str, Any]:
        """The case's description in the JSON output."""
        return case_dict(self.key, self.seed, self.stop, perturbation=asdict(self.perturbation))


def with_secoc(cases: Sequence[Case]) -> list[Case]:
    """The same cases with SecOC on, named ``<key>_secoc``."""
    return [replace(c, key=f"{c.key}_secoc", stop=replace(c.stop, secoc=True)) for c in cases]


_DEFAULT = Perturbation()


def _key(s: Stop, p: Perturbation, extra: str = "") -> str:
    """A file-name-safe case name: controller (``bus`` for an ECU not ours), road, speed, period
    and jitter, then each setting that differs from the default (actuator, friction, latency
    ``L`` ms, ``loss``, bursts ``B<enter>x<frames>``, ``dup``, bus ``load``, the fault and its
    window), so distinct settings get distinct names; ``extra`` is appended."""
    base = f"{s.key_part('controller', 'road', 'speed')}_T{p.period_ms:g}_J{p.jitter_ms:g}"
    if s.actuator != "fast":
        base += f"_{s.actuator}"
    if s.friction not in (None, "nominal"):
        base += f"_{s.friction}"
    if s.hydraulics_authority != "conventional":
        base += f"_{s.hydraulics_authority}"
    base += s.real_car_suffix
    if p.latency_ms != _DEFAULT.latency_ms:
        base += f"_L{p.latency_ms:g}"
    if p.loss != _DEFAULT.loss:
        base += f"_loss{p.loss:g}"
    if p.burst_enter != _DEFAULT.burst_enter:
        base += f"_B{p.burst_enter:g}x{p.burst_frames:g}"
    if p.duplicate != _DEFAULT.duplicate:
        base += f"_dup{p.duplicate:g}"
    if p.bus_load != _DEFAULT.bus_load:
        base += f"_load{p.bus_load:g}"
    if p.fault != "none":
        base += f"_{p.fault}"
        window = (p.fault_at_s, p.fault_s, p.fault_rate)
        if window != (_DEFAULT.fault_at_s, _DEFAULT.fault_s, _DEFAULT.fault_rate):
            base += f"@{p.fault_at_s:g}+{p.fault_s:g}x{p.fault_rate:g}"
    return base + extra


def grid(
    scenarios: Sequence[Stop],
    periods_ms: Sequence[float],
    jitters_ms: Sequence[float],
    base: Perturbation | None = None,
    faults: Sequence[FaultKind] = (),
    seed: int = 1,
) -> list[Case]:
    """Every scenario × period × jitter on ``base``; then each fault at the nominal timing.

    Case seeds are ``seed + index``: distinct per case, the same for the same arguments.
    """
    base = base or Perturbation()
    cases: list[Case] = []
    for s, t, j in itertools.product(scenarios, periods_ms, jitters_ms):
        p = replace(base, period_ms=float(t), jitter_ms=float(j))
        cases.append(Case(_key(s, p), s, p, seed + len(cases)))
    for s, kind in itertools.product(scenarios, faults):
        p = replace(base, fault=kind)
        cases.append(Case(_key(s, p), s, p, seed + len(cases)))
    return cases


@dataclass(frozen=True, slots=True)
class Envelope:
    """Bounds of a random sample (defaults: the envelope the suite is specified for)."""

    period_ms: tuple[float, float] = (1.0, 20.0)
    latency_ms: float = 5.0
    jitter_ms: float = 2.0
    loss: float = 0.05
    burst_enter: float = 0.01
    duplicate: float = 0.0
    bus_load: float = 0.5
    fault_share: float = 0.0
    faults: tuple[FaultKind, ...] = DEFAULT_FAULTS


MAX_SAMPLE_CASES = 10_000
"""The most cases :func:`sample` draws. The cases are all drawn before the first one runs, and
a stop signal is looked for only then: 10 000 take about 0.4 s and 5 MB to draw (30-40 µs and
0.5 kB a case), and some hours to run on one core (about a second a case), so a stop is honoured
promptly and the memory stays small; an unbounded ``n`` would draw for minutes, deaf to stop
signals, until the memory ran out. More cases: more campaigns, each of its own ``seed``."""


def sample(scenarios: Sequence[Stop], n: int, seed: int, env: Envelope | None = None) -> list[Case]:
    """``n`` cases drawn uniformly in the envelope, scenarios in turn; same seed, same cases.

    Names are grid names plus ``_r<index>``: rounded draws of two cases could coincide.

    Raises
    ------
    ValueError
        ``n`` above :data:`MAX_SAMPLE_CASES`, before any case is drawn.
    """
    if n > MAX_SAMPLE_CASES:
        raise ValueError(
            f"a sample of {n} cases is too many: at most {MAX_SAMPLE_CASES} (all are drawn "
            "before the first runs); for more, run more campaigns, each with its own --seed"
        )
    env = env or Envelope()
    rng = random.Random(f"jitter-sample:{seed}")
    cases: list[Case] = []
    for i in range(n):
        s = scenarios[i % len(scenarios)]
        fault: FaultKind = "none"
        if env.faults and rng.random() < env.fault_share:
            fault = rng.choice(env.faults)
        p = Perturbation(
            period_ms=round(rng.uniform(*env.period_ms), 1),
            latency_ms=round(rng.uniform(0, env.latency_ms), 2),
            jitter_ms=round(rng.uniform(0, env.jitter_ms), 2),
            loss=round(rng.uniform(0, env.loss), 4),
            burst_enter=round(rng.uniform(0, env.burst_enter), 4),
            duplicate=round(rng.uniform(0, env.duplicate), 4),
            bus_load=round(rng.uniform(0, env.bus_load), 2),
            fault=fault,
        )
        cases.append(Case(_key(s, p, f"_r{i}"), s, p, seed * 100_003 + i))
    return cases


@dataclass
class RunRecord:
    """The raw facts of one run, for :func:`tools.campaign.criteria.evaluate`."""

    t_s: NDArray[np.float64]
    v_m_s: NDArray[np.float64]
    slip: NDArray[np.float64]
    applied_bar: NDArray[np.float64]
    driver_bar: NDArray[np.float64]
    stopped: bool
    stopping_distance_m: float | None
    injector: FaultInjector
    #: Input frames (``WHEEL_SPEED``, ``BRAKE_DEMAND``) lost before the bus, good or bad.
    dropped_inputs: int = 0
    #: Send times of the bad frames among them (lost, never delivered: nothing to reject).
    lost_fault_times_ns: list[int] = field(default_factory=list)
    ecu_rejected: int | None = None
    #: Simulated target: the bus's utilisation and our ECU's final state (the row's fields).
    bus_utilisation: float | Absent = ABSENT
    ecu_final_state: str | Absent = ABSENT
    #: Bus target: the wall-clock runner's tick statistics.
    wall: WallStats | Absent = ABSENT
    #: Bus target: the commands the plant took, and refused by reason.
    commands_accepted: int | Absent = ABSENT
    commands_rejected: dict[str, int] | Absent = ABSENT
    #: The ECU_STATUS frames received and not believed (a bad CRC, length or range, a stale
    #: alive counter, past the recording's bound:
    #: :attr:`tools.campaign.inject.Recording.status_refused`). Always on the
    #: bus target; on the simulated target only when there were any (the simulated bus does
    #: not impair ECU_STATUS: our ECU's stream is whole, and only a stranger's frames, or the
    #: ECU's own next frame after one, are refused).
    status_refused: int | Absent = ABSENT


def plant_config(case: Case, max_s: float | None = None) -> PlantConfig:
    """The plant of ``case``: its stop at its perturbation's ``WHEEL_SPEED`` period, the
    driver's panic stop with :class:`plant.driver.PanicStop`'s own ramp, ended after ``max_s``
    if the car still moves (None: :data:`tools.common.presets.MAX_RUN_S`, the simulated
    target's; a bus case's ``--max-s``)."""
    s = case.stop
    return PlantConfig(
        actuator=s.actuator_params(),
        road=s.road_model(),
        initial_speed_m_s=s.speed_m_s,
        driver=PanicStop(),
        hydraulics_authority=s.hydraulics_authority,
        **s.real_car_options(),
        wheel_speed_period_ns=case.perturbation.period_ns,
        max_duration_ns=round((MAX_RUN_S if max_s is None else max_s) * 1e9),
    )


def ecu_config(case: Case) -> EcuConfig:
    """Our ECU in ``case``: the stop's controller at the perturbation's period.

    Raises
    ------
    ValueError
        The case's controller is not ours (None: a bus-target case).
    """
    if case.stop.controller is None:
        raise ValueError(f"case {case.key}: no controller of ours to simulate (bus-target case)")
    return stop_ecu_config(case.stop, wheel_speed_period_ns=case.perturbation.period_ns)


def make_plant(
    case: Case,
    codec: Codec,
    sink: BoundedTrace,
    secoc: SecOcContext | None = None,
    max_s: float | None = None,
    also: TraceSink | None = None,
) -> PlantNode:
    """The plant of ``case`` with the trace going to ``sink`` (and to ``also`` after it: the
    bus target's :class:`tools.common.plant_watch.ControlTimes`) and SecOC with ``secoc``, its
    stop ended after ``max_s`` (:func:`plant_config`)."""
    trace: TraceSink = sink.append
    if also is not None:
        keep, then = sink.append, also

        def trace(sample: TraceSample) -> None:
            keep(sample)
            then(sample)

    return PlantNode(plant_config(case, max_s), codec=codec, trace=trace, secoc=secoc)


def record(plant: PlantNode, injector: FaultInjector, samples: BoundedTrace) -> RunRecord:
    """Turn a finished run's trace into a :class:`RunRecord`."""
    arr = samples.columns()
    driver = plant.config.driver
    drv = np.array([driver.pressure_at(float(t)) for t in arr[:, 0]], dtype=np.float64)
    refused = injector.recording.status_refused
    return RunRecord(
        arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], drv,
        stopped=plant.stopping_distance_m is not None,
        stopping_distance_m=plant.stopping_distance_m,
        injector=injector,
        status_refused=refused if refused else ABSENT,
    )  # fmt: skip


class Keyed(Protocol):
    """A case of any kind: what names its log file."""

    @property
    def key(self) -> str: ...


KeyedCases = TypeVar("KeyedCases", bound=Sequence[Keyed])


def unique_keys(cases: KeyedCases) -> KeyedCases:
    """``cases``, if no two share a key (a case's key is unique in a campaign).

    Raises
    ------
    ValueError
        Two cases of one key: a value given twice (``--periods 10,10``), or values the key
        cannot tell apart (it shows numbers to 6 significant digits). They would be one setting
        judged and counted twice.
    """
    counts: dict[str, int] = {}
    for case in cases:
        counts[case.key] = counts.get(case.key, 0) + 1
    shared = next(((key, n) for key, n in counts.items() if n > 1), None)
    if shared is not None:
        raise ValueError(
            f"{shared[1]} cases named {shared[0]}: a value given twice, or values its name "
            "cannot tell apart (6 significant digits); give each setting once"
        )
    return cases


def case_log_path(template: str, index: int, case: Keyed) -> str:
    """The log file of case ``index``: ``DIR/NAME.SUF`` gives ``DIR/NAME-<index>-<key>.SUF``
    (the user's suffix, hence format, kept; ``<index>`` 4 digits in campaign order)."""
    path = Path(template)
    return str(path.with_name(f"{path.stem}-{index:04d}-{case.key}{path.suffix}"))


def run_sim(case: Case, log_path: str | None = None, shift: StartShift = NO_SHIFT) -> RunRecord:
    """Run ``case`` with our ECU node in simulated time (deterministic for the case's seed).

    ``log_path``: write every frame there (:func:`vbus.log.write_log`, format by suffix).
    ``shift``: the plant's start shifted (:class:`tools.common.replica.StartShift`: a replica,
    :mod:`tools.campaign.replicas`); the pedal, the fault window and the ECU stay as they are.

    Raises
    ------
    ValueError
        The case's controller is not ours (None: a bus-target case).
    """
    ecu_cfg = ecu_config(case)
    codec = Codec()
    samples = BoundedTrace(limit=None)  # the simulated stop's length bounds it
    key = run_key(case.seed) if case.stop.secoc else None
    plant_cfg = shift.apply(plant_config(case))
    plant, ecu = stop_nodes(plant_cfg, ecu_cfg, codec, secoc_key=key, trace=samples.append)
    injector = FaultInjector(
        plant,
        codec,
        case.perturbation.content_fault(),
        seed=case.seed,
        max_delta_counter=plant.config.max_delta_counter,
    )
    sim = stop_simulation(case.perturbation.timing_profile(case.seed), codec, injector, ecu)
    result = run_stop(sim, plant, log_path=log_path)
    rec = record(plant, injector, samples)
    rec.dropped_inputs = sum(result.counters[n].dropped for n in INPUTS if n in result.counters)
    rec.lost_fault_times_ns = injector.lost_fault_times_ns(
        (f.time_ns, f.frame) for f in result.lost
    )
    rec.ecu_rejected = ecu.rejected_total
    rec.bus_utilisation = result.utilisation
    rec.ecu_final_state = ecu.state.value
    return rec
