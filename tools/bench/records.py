"""``benchmarks.json`` of ``brake-bench``: the typed rows ``BENCHMARKS.md`` is rendered from.

Every timed figure is a :class:`Spread` (median and spread over the repeats; a ratio pairs the
calls of one repeat). Rows a run did not select (``--only``) are absent. Records:
:mod:`tools.common.records`; the reference: ``docs/RESULTS.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

from tools.common.records import ABSENT, Absent, JsonValue, Record, described


@dataclass(frozen=True, slots=True)
class Spread(Record):
    """Median and spread of repeated measurements (:func:`tools.bench.stats.summary`)."""

    median: float = described("median, in the unit of the field holding it")
    min: float = described("smallest value")
    max: float = described("largest value")
    p25: float = described("25th percentile (linear interpolation)")
    p75: float = described("75th percentile")
    n: int = described("number of values (repeats)")


@dataclass(frozen=True, slots=True, kw_only=True)
class Percentiles(Record):
    """Percentiles of pooled samples, µs (only ``n`` = 0 when there was none)."""

    p50: float | Absent = described("median [µs]", default=ABSENT)
    p99: float | Absent = described("99th percentile [µs]", default=ABSENT)
    p99_9: float | Absent = described("99.9th percentile [µs]", default=ABSENT, key="p99.9")
    max: float | Absent = described("largest sample [µs]", default=ABSENT)
    n: int = described("samples")


@dataclass(frozen=True, slots=True)
class Machine(Record):
    """Where the benchmarks ran: CPU, cores, platform and the versions a result depends on."""

    cpu: str = described("CPU model (/proc/cpuinfo) or the platform's processor")
    cores: int | None = described("os.cpu_count()")
    platform: str = described("platform.platform()")
    compiled: list[str] = described(
        "the hot modules this process imported compiled (tools/native); [] all interpreted"
    )
    python: str = described("interpreter version")
    numpy: str = described("numpy version")
    cantools: str = described("cantools version ('unknown' if not installed)")
    python_can: str = described("python-can version", key="python-can")
    package: str = described("this package's version", key="brake-ecu-emulator")


@dataclass(frozen=True, slots=True)
class SimulatedSeconds(Record):
    """Simulated duration of the stop in each loop [s]."""

    sim: float = described("nodes on the simulated bus [s]")
    direct: float = described("the direct loop [s]")
    naive: float | Absent = described("the naive two-thread python-can loop [s]", default=ABSENT)


@dataclass(frozen=True, slots=True)
class LoopTimes(Record):
    """Wall time and speed of one loop over the repeats."""

    wall_s: Spread = described("wall time of one stop [s]")
    speed_x_realtime: Spread = described("simulated s per wall s [×real time]")


@dataclass(frozen=True, slots=True)
class CodecWork(Record):
    """A stop's codec calls replayed alone."""

    frames_sent: int = described("frames the stop encoded")
    frames_decoded: int = described("frames a node decoded")
    wall_s: Spread = described("wall time of the replay [s]")


@dataclass(frozen=True, slots=True)
class BusWork(Record):
    """A stop's frames replayed through the simulated bus with do-nothing nodes."""

    wall_s: Spread = described("wall time of the replay [s]")


@dataclass(frozen=True, slots=True, kw_only=True)
class StopBench(Record):
    """Rows 1-2: one simulated stop, its loops timed alternately (tools.bench.sim.bench_stops)."""

    case: str = described("<road>-<period>ms")
    road: str = described("road of the stop")
    period_s: float = described("WHEEL_SPEED period [s]")
    simulated_s: SimulatedSeconds = described("simulated duration per loop")
    sim: LoopTimes = described("ECU and plant nodes on vbus.sim (DBC, E2E, supervision)")
    direct: LoopTimes = described("the direct loop (no frames): the baseline")
    naive: LoopTimes | Absent = described(
        "naive two threads on python-can's virtual bus", default=ABSENT
    )
    cost_vs_direct: Spread = described("CAN-layer cost: sim wall ÷ direct wall (goal ≤ 2) [-]")
    codec: CodecWork = described("the stop's codec calls alone")
    codec_vs_direct: Spread = described("codec replay wall ÷ direct wall [-]")
    bus: BusWork = described("the stop's frames through the bus alone")
    bus_vs_direct: Spread = described("bus replay wall ÷ direct wall [-]")
    nodes_vs_direct: Spread = described(
        "the rest, the nodes' frame handling: (sim − codec − bus − direct) ÷ direct [-]"
    )
    naive_vs_sim: Spread | Absent = described("naive wall ÷ sim wall [-]", default=ABSENT)


@dataclass(frozen=True, slots=True)
class CodecBench(Record):
    """Row 3: WHEEL_SPEED encode + decode round trip, three ways (tools.bench.codec.bench_codec)."""

    codec: Spread = described("dbc.Codec, strict, with E2E [µs per frame]")
    cantools: Spread = described("cantools alone, strict, no E2E [µs per frame]")
    struct: Spread = described("struct.pack/unpack of the layout: the lower bound [µs per frame]")
    codec_vs_struct: Spread = described("per-repeat ratio Codec ÷ struct [-]")
    codec_vs_cantools: Spread = described("per-repeat ratio Codec ÷ cantools [-]")
    unit: str = described("the unit of the times")


@dataclass(frozen=True, slots=True)
class WallBench(Record):
    """Rows 4-5 on one bus (:func:`tools.bench.wall.measure`): reaction and period jitter."""

    interface: str = described("python-can interface")
    channel: str | None = described("python-can channel")
    reaction_period_ms: float = described("period of the stimulus WHEEL_SPEED [ms]")
    send_period_ms: float = described("period the senders were asked for [ms]")
    placement: str = described("CPU placement of stimulus and device under test")
    rt_priority: int | None = described("SCHED_FIFO priority of the _rt variants (null: none)")
    rt_unavailable: str | None = described("why the SCHED_FIFO variants were not measured")
    reaction_us: dict[str, Percentiles] = described(
        "WHEEL_SPEED in → BRAKE_PRESSURE_CMD out, by role (ecu, echo, ecu_rt, echo_rt) [µs]"
    )
    reaction_p50_us_per_repeat: dict[str, Spread] = described(
        "the per-repeat medians of reaction_us, by role [µs]"
    )
    gap_error_us: dict[str, Percentiles] = described(
        "|gap − period| of the sent frames, by role (plant, periodic, ..._rt) [µs]"
    )
    mean_period_ms_per_repeat: dict[str, Spread] = described(
        "the per-repeat mean period, by role [ms]"
    )


@dataclass(frozen=True, slots=True)
class Unavailable(Record):
    """A row that could not run here."""

    unavailable: str = described("why (no network namespace, no vcan VM, ...)")


@dataclass(frozen=True, slots=True)
class StudyBench(Record):
    """Row 6: wall time of brake-study with 1 and 2 workers."""

    mode: str = described("default (make study) or --quick")
    workers_1_s: Spread = described("wall time with 1 worker [s]")
    workers_2_s: Spread = described("wall time with 2 workers [s]")
    speedup_2_vs_1: float = described("1-worker ÷ 2-worker wall time [-]")
    figures: str = described("how the figures were treated")


@dataclass(frozen=True, slots=True)
class TopFunction(Record):
    """One of a package's costliest functions."""

    function: str = described("qualified name")
    self_ms: float = described("self time [ms]")


@dataclass(frozen=True, slots=True)
class PackageTime(Record):
    """Self time of one package."""

    self_ms: float = described("self time [ms]")
    share_pct: float = described("share of the total self time [%]")
    top: list[TopFunction] | Absent = described(
        "our packages: the top 3 functions by self time", default=ABSENT
    )


@dataclass(frozen=True, slots=True)
class ProfileSide(Record):
    """Self time of one loop by package."""

    total_self_ms: float = described("total self time [ms]")
    packages: dict[str, PackageTime] = described("by top-level package of the source file")


@dataclass(frozen=True, slots=True)
class ProfileBench(Record):
    """Row 7: where one stop's time goes (:func:`tools.bench.profiling.bench_profile`)."""

    case: str = described("the stop profiled")
    profiler: str = described("profiler and what it measured")
    note: str = described("how to read the numbers")
    sim: ProfileSide = described("the stop on the simulated bus")
    direct: ProfileSide = described("the same stop in the direct loop")
    sim_minus_direct_ms: dict[str, float] = described("sim − direct self time by package [ms]")


@dataclass(frozen=True, slots=True)
class SecocFrameBench(Record):
    """SecOC's cost per BRAKE_PRESSURE_CMD frame [µs per frame]."""

    encode: Spread = described("encode [µs]")
    encode_secure: Spread = described("encode + secure [µs]")
    decode: Spread = described("decode [µs]")
    verify_decode: Spread = described("verify + decode [µs]")
    secure_us: Spread = described("secure alone: (encode + secure) − encode, per repeat [µs]")
    verify_us: Spread = described("verify alone: (verify + decode) − decode, per repeat [µs]")
    unit: str = described("the unit of the times")


@dataclass(frozen=True, slots=True)
class SecocStopBench(Record):
    """SecOC's cost per simulated stop, paired with the same stop without it."""

    case: str = described("the stop")
    plain_wall_s: Spread = described("wall time without SecOC [s]")
    secoc_wall_s: Spread = described("wall time with SecOC [s]")
    secoc_vs_plain: Spread = described("with ÷ without, per repeat [-]")
    extra_ms: Spread = described("with − without, per repeat [ms]")


@dataclass(frozen=True, slots=True)
class SecocBench(Record):
    """Row 8: SecOC per frame and per stop (:func:`tools.bench.secoc.bench_secoc`)."""

    frame: SecocFrameBench = described("per frame")
    stop: SecocStopBench = described("per simulated stop")


@dataclass(frozen=True, slots=True, kw_only=True)
class BenchResults(Record):
    """A ``brake-bench`` run: the machine, the settings and the rows it measured."""

    date: str = described("UTC date and time of the run (ISO 8601)")
    machine: Machine = described("where it ran")
    settings: dict[str, JsonValue] = described(
        "the command line's settings (--out, --debug left out)"
    )
    stops: list[StopBench] | Absent = described("rows 1-2", default=ABSENT)
    codec: CodecBench | Absent = described("row 3", default=ABSENT)
    udp_multicast: WallBench | Unavailable | Absent = described(
        "rows 4-5 on udp_multicast in a private network namespace", default=ABSENT
    )
    vcan: WallBench | Unavailable | Absent = described(
        "rows 4-5 on SocketCAN vcan0 in the User-Mode Linux VM", default=ABSENT
    )
    study: StudyBench | Absent = described("row 6", default=ABSENT)
    profile: ProfileBench | Absent = described("row 7", default=ABSENT)
    secoc: SecocBench | Absent = described("row 8", default=ABSENT)
