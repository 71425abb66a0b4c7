"""``benchmarks.json`` of ``brake-bench``: the typed rows ``BENCHMARKS.md`` is rendered from.

Every timed figure is a :class:`Spread` (median and spread over the repeats; a ratio pairs the
calls of one repeat). Rows a run did not select (``--only``) are absent. Records:
:mod:`tools.common.records`; the reference: ``docs/RESULTS.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from tools.common.records import ABSENT, Absent, JsonKey, JsonValue, Record


@dataclass(frozen=True, slots=True)
class Spread(Record):
    """Median and spread of repeated measurements (:func:`tools.bench.stats.summary`)."""

    median: float  #: median, in the unit of the field holding it
    min: float  #: smallest value
    max: float  #: largest value
    p25: float  #: 25th percentile (linear interpolation)
    p75: float  #: 75th percentile
    n: int  #: number of values (repeats)


@dataclass(frozen=True, slots=True, kw_only=True)
class Percentiles(Record):
    """Percentiles of pooled samples, µs (only ``n`` = 0 when there was none)."""

    p50: float | Absent = ABSENT  #: median [µs]
    p99: float | Absent = ABSENT  #: 99th percentile [µs]
    p99_9: Annotated[float | Absent, JsonKey("p99.9")] = ABSENT  #: 99.9th percentile [µs]
    max: float | Absent = ABSENT  #: largest sample [µs]
    n: int  #: samples


@dataclass(frozen=True, slots=True)
class Machine(Record):
    """Where the benchmarks ran: CPU, cores, platform and the versions a result depends on."""

    cpu: str  #: CPU model (/proc/cpuinfo) or the platform's processor
    cores: int | None  #: os.cpu_count()
    platform: str  #: platform.platform()
    #: the hot modules this process imported compiled (tools/native); [] all interpreted
    compiled: list[str]
    python: str  #: interpreter version
    numpy: str  #: numpy version
    cantools: str  #: cantools version ('unknown' if not installed)
    python_can: Annotated[str, JsonKey("python-can")]  #: python-can version
    package: Annotated[str, JsonKey("brake-ecu-emulator")]  #: this package's version


@dataclass(frozen=True, slots=True)
class SimulatedSeconds(Record):
    """Simulated duration of the stop in each loop [s]."""

    sim: float  #: nodes on the simulated bus [s]
    direct: float  #: the direct loop [s]
    naive: float | Absent = ABSENT  #: the naive two-thread python-can loop [s]


@dataclass(frozen=True, slots=True)
class LoopTimes(Record):
    """Wall time and speed of one loop over the repeats."""

    wall_s: Spread  #: wall time of one stop [s]
    speed_x_realtime: Spread  #: simulated s per wall s [×real time]


@dataclass(frozen=True, slots=True)
class CodecWork(Record):
    """A stop's codec calls replayed alone."""

    frames_sent: int  #: frames the stop encoded
    frames_decoded: int  #: frames a node decoded
    wall_s: Spread  #: wall time of the replay [s]


@dataclass(frozen=True, slots=True)
class BusWork(Record):
    """A stop's frames replayed through the simulated bus with do-nothing nodes."""

    wall_s: Spread  #: wall time of the replay [s]


@dataclass(frozen=True, slots=True, kw_only=True)
class StopBench(Record):
    """Rows 1-2: one simulated stop, its loops timed alternately (tools.bench.sim.bench_stops)."""

    case: str  #: <road>-<period>ms
    road: str  #: road of the stop
    period_s: float  #: WHEEL_SPEED period [s]
    simulated_s: SimulatedSeconds  #: simulated duration per loop
    sim: LoopTimes  #: ECU and plant nodes on vbus.sim (DBC, E2E, supervision)
    direct: LoopTimes  #: the direct loop (no frames): the baseline
    naive: LoopTimes | Absent = ABSENT  #: naive two threads on python-can's virtual bus
    cost_vs_direct: Spread  #: CAN-layer cost: sim wall ÷ direct wall (goal ≤ 2) [-]
    codec: CodecWork  #: the stop's codec calls alone
    codec_vs_direct: Spread  #: codec replay wall ÷ direct wall [-]
    bus: BusWork  #: the stop's frames through the bus alone
    bus_vs_direct: Spread  #: bus replay wall ÷ direct wall [-]
    #: the rest, the nodes' frame handling: (sim − codec − bus − direct) ÷ direct [-]
    nodes_vs_direct: Spread
    naive_vs_sim: Spread | Absent = ABSENT  #: naive wall ÷ sim wall [-]


@dataclass(frozen=True, slots=True)
class CodecBench(Record):
    """Row 3: WHEEL_SPEED encode + decode round trip, three ways (tools.bench.codec.bench_codec)."""

    codec: Spread  #: dbc.Codec, strict, with E2E [µs per frame]
    cantools: Spread  #: cantools alone, strict, no E2E [µs per frame]
    struct: Spread  #: struct.pack/unpack of the layout: the lower bound [µs per frame]
    codec_vs_struct: Spread  #: per-repeat ratio Codec ÷ struct [-]
    codec_vs_cantools: Spread  #: per-repeat ratio Codec ÷ cantools [-]
    unit: str  #: the unit of the times


@dataclass(frozen=True, slots=True)
class WallBench(Record):
    """Rows 4-5 on one bus (:func:`tools.bench.wall.measure`): reaction and period jitter."""

    interface: str  #: python-can interface
    channel: str | None  #: python-can channel
    reaction_period_ms: float  #: period of the stimulus WHEEL_SPEED [ms]
    send_period_ms: float  #: period the senders were asked for [ms]
    placement: str  #: CPU placement of stimulus and device under test
    rt_priority: int | None  #: SCHED_FIFO priority of the _rt variants (null: none)
    rt_unavailable: str | None  #: why the SCHED_FIFO variants were not measured
    #: WHEEL_SPEED in → BRAKE_PRESSURE_CMD out, by role (ecu, echo, ecu_rt, echo_rt) [µs]
    reaction_us: dict[str, Percentiles]
    #: the per-repeat medians of reaction_us, by role [µs]
    reaction_p50_us_per_repeat: dict[str, Spread]
    #: |gap − period| of the sent frames, by role (plant, periodic, ..._rt) [µs]
    gap_error_us: dict[str, Percentiles]
    mean_period_ms_per_repeat: dict[str, Spread]  #: the per-repeat mean period, by role [ms]


@dataclass(frozen=True, slots=True)
class Unavailable(Record):
    """A row that could not run here."""

    unavailable: str  #: why (no network namespace, no vcan VM, ...)


@dataclass(frozen=True, slots=True)
class StudyBench(Record):
    """Row 6: wall time of brake-study with 1 and 2 workers."""

    mode: str  #: default (make study) or --quick
    workers_1_s: Spread  #: wall time with 1 worker [s]
    workers_2_s: Spread  #: wall time with 2 workers [s]
    speedup_2_vs_1: float  #: 1-worker ÷ 2-worker wall time [-]
    figures: str  #: how the figures were treated


@dataclass(frozen=True, slots=True)
class TopFunction(Record):
    """One of a package's costliest functions."""

    function: str  #: qualified name
    self_ms: float  #: self time [ms]


@dataclass(frozen=True, slots=True)
class PackageTime(Record):
    """Self time of one package."""

    self_ms: float  #: self time [ms]
    share_pct: float  #: share of the total self time [%]
    top: list[TopFunction] | Absent = ABSENT  #: our packages: the top 3 functions by self time


@dataclass(frozen=True, slots=True)
class ProfileSide(Record):
    """Self time of one loop by package."""

    total_self_ms: float  #: total self time [ms]
    packages: dict[str, PackageTime]  #: by top-level package of the source file


@dataclass(frozen=True, slots=True)
class ProfileBench(Record):
    """Row 7: where one stop's time goes (:func:`tools.bench.profiling.bench_profile`)."""

    case: str  #: the stop profiled
    profiler: str  #: profiler and what it measured
    note: str  #: how to read the numbers
    sim: ProfileSide  #: the stop on the simulated bus
    direct: ProfileSide  #: the same stop in the direct loop
    sim_minus_direct_ms: dict[str, float]  #: sim − direct self time by package [ms]


@dataclass(frozen=True, slots=True)
class SecocFrameBench(Record):
    """SecOC's cost per BRAKE_PRESSURE_CMD frame [µs per frame]."""

    encode: Spread  #: encode [µs]
    encode_secure: Spread  #: encode + secure [µs]
    decode: Spread  #: decode [µs]
    verify_decode: Spread  #: verify + decode [µs]
    secure_us: Spread  #: secure alone: (encode + secure) − encode, per repeat [µs]
    verify_us: Spread  #: verify alone: (verify + decode) − decode, per repeat [µs]
    unit: str  #: the unit of the times


@dataclass(frozen=True, slots=True)
class SecocStopBench(Record):
    """SecOC's cost per simulated stop, paired with the same stop without it."""

    case: str  #: the stop
    plain_wall_s: Spread  #: wall time without SecOC [s]
    secoc_wall_s: Spread  #: wall time with SecOC [s]
    secoc_vs_plain: Spread  #: with ÷ without, per repeat [-]
    extra_ms: Spread  #: with − without, per repeat [ms]


@dataclass(frozen=True, slots=True)
class SecocBench(Record):
    """Row 8: SecOC per frame and per stop (:func:`tools.bench.secoc.bench_secoc`)."""

    frame: SecocFrameBench  #: per frame
    stop: SecocStopBench  #: per simulated stop


@dataclass(frozen=True, slots=True, kw_only=True)
class InstructionBench(Record):
    """Row 9: instructions per call of rows 1–2's workloads (tools.bench.instructions)."""

    case: str  #: the stop counted, <road>-<period>ms
    tool: str  #: valgrind's version and tool
    calls: int  #: counted calls per workload (after one warm-up call)
    sim: float  #: the stop on the simulated bus [instructions]
    direct: float  #: the same stop in the direct loop [instructions]
    codec: float  #: the stop's codec calls replayed alone [instructions]
    bus: float  #: the stop's frames replayed through the bus alone [instructions]
    sim_vs_direct: float  #: the CAN-layer cost in instructions: sim ÷ direct [-]
    codec_vs_direct: float  #: codec ÷ direct [-]
    bus_vs_direct: float  #: bus ÷ direct [-]
    nodes_vs_direct: float  #: the rest: (sim − codec − bus − direct) ÷ direct [-]


@dataclass(frozen=True, slots=True, kw_only=True)
class BenchResults(Record):
    """A ``brake-bench`` run: the machine, the settings and the rows it measured."""

    date: str  #: UTC date and time of the run (ISO 8601)
    machine: Machine  #: where it ran
    settings: dict[str, JsonValue]  #: the command line's settings (--out, --debug left out)
    stops: list[StopBench] | Absent = ABSENT  #: rows 1-2
    codec: CodecBench | Absent = ABSENT  #: row 3
    #: rows 4-5 on udp_multicast in a private network namespace
    udp_multicast: WallBench | Unavailable | Absent = ABSENT
    #: rows 4-5 on SocketCAN vcan0 in the User-Mode Linux VM
    vcan: WallBench | Unavailable | Absent = ABSENT
    study: StudyBench | Absent = ABSENT  #: row 6
    profile: ProfileBench | Absent = ABSENT  #: row 7
    secoc: SecocBench | Absent = ABSENT  #: row 8
    instructions: InstructionBench | Unavailable | Absent = ABSENT  #: row 9
