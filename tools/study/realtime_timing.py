"""Timing and control traces from the logs of a real-bus run (``brake-study --realtime``).

Pure functions over logged frames: reading a log into :class:`Record` s, selecting by message,
the ``WHEEL_SPEED`` period and jitter, one-way delays by matching a frame's bytes on both sides,
response latencies, splitting the log into stops, and a :class:`tools.common.metrics.Trace` of a
stop from its ``PLANT_STATE`` frames. :mod:`tools.study.realtime` runs the processes and the report.
"""

from __future__ import annotations

import bisect
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from dbc.codec import Codec
from dbc.errors import FrameError
from dbc.frame import Frame
from plant.vehicle import STOP_SPEED_M_S, QuarterCar, State
from tools.common import metrics
from tools.study.records import MeasuredTiming, PeriodJitter, Quantiles
from vbus.log import read_messages

_S = 1_000_000_000
LATE_GAP_FACTOR = 1.5
"""A ``WHEEL_SPEED`` gap at the ECU above this many periods is a late sample."""
PHASE_BINS = 100
"""Bins per period of the send phases in which :func:`usual_phase` finds the on-time cluster."""
EARLY_TOLERANCE_FRACTION = 0.05
"""A send up to this fraction of a period before a grid point is on time for it (stamping
noise); the plant's absolute schedule never sends early."""
MATCH_TOLERANCE_NS = 1_000_000
"""Send and receive stamps come from two processes' clocks mapped to CLOCK_REALTIME: a receive
may appear up to this much before its send and still match."""
MAX_DELAY_NS = 2 * _S
"""A receive more than this after the latest same-bytes send is not that frame."""
STOP_GAP_NS = 250_000_000
"""``PLANT_STATE`` frames further apart than this (or Distance falling) start a new stop."""


class RealtimeError(ValueError):
    """A --realtime configuration that cannot work, or a run that produced no data."""


# ----------------------------------------------------------------------------- reading logs
@dataclass(frozen=True, slots=True)
class Record:
    """One logged frame: time [ns, CLOCK_REALTIME], message name, direction, bytes."""

    t_ns: int
    name: str
    is_rx: bool
    data: bytes


def read_records(path: str | os.PathLike[str], codec: Codec) -> list[Record]:
    """The frames of a log written by ``--log`` (a format of :data:`vbus.log.LOG_SUFFIXES`),
    in file order.

    Frames of ids the DBC does not know are skipped.

    Raises
    ------
    vbus.errors.VbusError
        A file that is not such a log (:func:`vbus.log.read_messages`).
    """
    out = []
    for msg in read_messages(path):
        name = codec.message_name(msg.arbitration_id)
        if name is None or msg.is_error_frame or msg.is_remote_frame:
            continue
        out.append(Record(round(msg.timestamp * 1e9), name, bool(msg.is_rx), bytes(msg.data)))
    return out


def select(records: Iterable[Record], name: str, *, is_rx: bool | None = None) -> list[Record]:
    """Records of message ``name`` (and of one direction when ``is_rx`` is given)."""
    return [r for r in records if r.name == name and (is_rx is None or r.is_rx == is_rx)]


def decode(codec: Codec, record: Record) -> dict[str, float | int | str]:
    """The signals of a record (empty for a frame that fails the codec's checks)."""
    try:
        return codec.decode(Frame(codec.frame_id(record.name), record.data)).signals
    except FrameError:
        return {}


# ----------------------------------------------------------------------------- timing
def percentiles(values_ns: Sequence[int] | Sequence[float]) -> Quantiles:
    """``n``, ``p50_s`` and ``p99_s`` of a sample of times in ns (None when it is empty)."""
    if len(values_ns) == 0:
        return Quantiles(n=0, p50_s=None, p99_s=None)
    arr = np.asarray(values_ns, dtype=np.float64) / 1e9
    return Quantiles(n=int(arr.size), p50_s=float(np.percentile(arr, 50)),
                     p99_s=float(np.percentile(arr, 99)))  # fmt: skip


def period_jitter(times_ns: Sequence[int], period_ns: int) -> PeriodJitter:
    """Gaps of a periodic stream: median gap, |gap − period| p50/p99, late gaps (> 1.5 T).

    Parameters
    ----------
    times_ns
        Frame times in order [ns].
    period_ns
        The nominal period T [ns].
    """
    gaps = np.diff(np.asarray(times_ns, dtype=np.int64)).astype(np.int64)
    dev = np.abs(gaps - period_ns)
    return PeriodJitter(
        period_s=float(np.median(gaps.astype(np.float64))) / 1e9 if gaps.size else None,
        jitter=percentiles(dev.tolist()),
        late=int(np.sum(gaps.astype(np.float64) > LATE_GAP_FACTOR * period_ns)),
        gaps=int(gaps.size),
    )


def usual_phase(times_ns: Sequence[int], period_ns: int) -> int:
    """The sender's usual send phase: where on the grid t0 + k T its on-time sends fall [ns].

    Returns t0 (any grid point) as an absolute time. The phases (t − t_first) mod T are binned
    in :data:`PHASE_BINS` bins on the circle; t0 is the median of the phases within one and a
    half bins of the fullest bin's centre (ties: the first bin from the first send's phase).
    A sender on an absolute schedule sends most frames within microseconds of its deadlines:
    this is that cluster, whatever a few very late sends (a stall) put before or after it,
    and whether or not the first send of the window was itself late.
    """
    t_first = times_ns[0]
    width = max(1, period_ns // PHASE_BINS)
    bins = -(-period_ns // width)
    phases = [(t - t_first) % period_ns for t in times_ns]
    counts = [0] * bins
    for ph in phases:
        counts[ph // width] += 1
    centre = counts.index(max(counts)) * width + width // 2
    half = period_ns // 2
    near = sorted(d for d in (((ph - centre + half) % period_ns) - half for ph in phases)
                  if abs(d) <= width + width // 2)  # fmt: skip
    return t_first + (centre + near[len(near) // 2]) % period_ns


def send_slots(times_ns: Sequence[int], period_ns: int) -> tuple[int, list[int]]:
    """The grid origin t0 (:func:`usual_phase`) and the slot k of each send on t0 + k T.

    The plant never sends early and, after a late tick, sends one frame in place of all the
    slots that fell due meanwhile and returns to its schedule (:mod:`plant.node`): each send
    belongs to the latest grid point at or before it, allowing
    :data:`EARLY_TOLERANCE_FRACTION` of T for stamping noise. At most one send has a slot: when
    two fall in one, the earlier one was late for the slot before if it lies before its grid
    point and that slot is free (a send nearly a period late), else the later one is early for
    the next.
    """
    t0 = usual_phase(times_ns, period_ns)
    tol = round(EARLY_TOLERANCE_FRACTION * period_ns)
    slots = [(t - t0 + tol) // period_ns for t in times_ns]
    for i in range(1, len(slots)):
        if slots[i] > slots[i - 1]:
            continue
        k = slots[i - 1]
        before = times_ns[i - 1] < t0 + k * period_ns
        if slots[i] == k and before and (i == 1 or slots[i - 2] < k - 1):
            slots[i - 1] = k - 1
        else:
            slots[i] = k + 1
    return t0, slots


def send_lateness(times_ns: Sequence[int], period_ns: int) -> tuple[list[int], int]:
    """Lateness of each send against the sender's grid, and the slots it skipped.

    Lateness = send − its slot's grid point (:func:`send_slots`), 0 for a send up to the
    early tolerance before it; so 0 ≤ lateness < T (+ tolerance). A *skipped* slot is one
    between the first and the last send's without a send of its own: a late tick (a host
    stall) sent one frame for it and the slots after it. It is not a frame lost on the bus:
    the frame that covers it carries the next alive counter and a sample taken when sent;
    the receiver sees a gap of more than T (period jitter), not a missing frame.

    Returns the latenesses [ns] in send order and the number of skipped slots.
    """
    if not times_ns:
        return [], 0
    t0, slots = send_slots(times_ns, period_ns)
    late = [max(0, t - t0 - k * period_ns) for t, k in zip(times_ns, slots, strict=True)]
    return late, slots[-1] - slots[0] + 1 - len(slots)


def match_delays(sent: Sequence[Record], received: Sequence[Record]) -> tuple[list[int], list[int]]:
    """One-way delays of the frames of ``sent`` found in ``received``, by their bytes.

    Each receive is matched to the latest send of the same bytes not later than it (by
    :data:`MATCH_TOLERANCE_NS`) and at most :data:`MAX_DELAY_NS` before it; a send is matched
    once. Returns the delays [ns] in send order and the indices of ``sent`` never received.
    """
    by_data: dict[bytes, list[int]] = {}
    for i, rec in enumerate(sent):
        by_data.setdefault(rec.data, []).append(i)
    times = {data: [sent[i].t_ns for i in idx] for data, idx in by_data.items()}
    delay: dict[int, int] = {}
    for rec in received:
        idx = by_data.get(rec.data)
        if idx is None:
            continue
        k = bisect.bisect_right(times[rec.data], rec.t_ns + MATCH_TOLERANCE_NS) - 1
        if k < 0 or idx[k] in delay or rec.t_ns - times[rec.data][k] > MAX_DELAY_NS:
            continue
        delay[idx[k]] = rec.t_ns - times[rec.data][k]
    return [delay[i] for i in sorted(delay)], [i for i in range(len(sent)) if i not in delay]


def response_latencies(
    inputs_ns: Sequence[int], outputs_ns: Sequence[int]
) -> tuple[list[int], int]:
    """For each input, the time to the first output before the next input.

    Returns the latencies [ns] and the number of inputs no output followed before the next
    input (or at all).
    """
    outs = sorted(outputs_ns)
    latencies: list[int] = []
    unanswered = 0
    for i, t_in in enumerate(inputs_ns):
        k = bisect.bisect_left(outs, t_in)
        limit = inputs_ns[i + 1] if i + 1 < len(inputs_ns) else None
        if k < len(outs) and (limit is None or outs[k] < limit):
            latencies.append(outs[k] - t_in)
        else:
            unanswered += 1
    return latencies, unanswered


def sent_by(received: Iterable[Record], sent: Iterable[Record]) -> list[Record]:
    """The records of ``received`` whose bytes (alive counter and CRC included) one of
    ``sent``, the sending process's own log, has: the others came from another sender."""
    data = {r.data for r in sent}
    return [r for r in received if r.data in data]


def within(records: Sequence[Record], t0: int, t1: int) -> list[Record]:
    return [r for r in records if t0 <= r.t_ns <= t1]


class WindowTiming(NamedTuple):
    """The timing of one stop (:func:`timing_of_window`)."""

    timing: MeasuredTiming  #: every figure, as a real-bus row of results.json holds it
    #: the samples behind its percentiles [ns], which a case pools over its stops
    #: (:func:`tools.study.realtime_twin.pool_timing`): ``ws_lateness``, ``ws_delay``,
    #: ``ecu_latency``, ``cmd_delay`` and ``loop``
    samples_ns: dict[str, list[int]]


def timing_of_window(
    plant: Sequence[Record], ecu: Sequence[Record], t0_ns: int, t1_ns: int, period_ns: int
) -> WindowTiming:
    """Every timing figure of the module docstring over the plant-time window [t0, t1].

    Parameters
    ----------
    plant, ecu
        The two processes' log records.
    t0_ns, t1_ns
        The window (a stop), on the plant's send stamps.
    period_ns
        Nominal ``WHEEL_SPEED`` period T.
    """
    ws_tx_all = select(plant, "WHEEL_SPEED", is_rx=False)
    ws_rx_all = sent_by(select(ecu, "WHEEL_SPEED", is_rx=True), ws_tx_all)
    # The stop's first WHEEL_SPEED leaves in the same tick as, and just before, its first
    # PLANT_STATE (ids in arbitration order): include it, and only it (at a stop's start the
    # pause before it may send its own last frame at the same instant).
    lead = within(ws_tx_all, t0_ns - MATCH_TOLERANCE_NS, t0_ns)
    ws_tx = lead[-1:] + [r for r in ws_tx_all if t0_ns < r.t_ns <= t1_ns]
    ws_delays, ws_lost = match_delays(ws_tx, ws_rx_all)
    # The ECU's receives of this window's samples: those within the window shifted by delays.
    ws_rx = within(ws_rx_all, t0_ns - MATCH_TOLERANCE_NS, t1_ns + (max(ws_delays, default=0)))
    cmd_tx_all = select(ecu, "BRAKE_PRESSURE_CMD", is_rx=False)
    cmd_rx_all = sent_by(select(plant, "BRAKE_PRESSURE_CMD", is_rx=True), cmd_tx_all)
    ecu_lat, unanswered = response_latencies([r.t_ns for r in ws_rx], [r.t_ns for r in cmd_tx_all])
    # The window's commands: those sent up to the answer to its last received sample.
    cmd_end = (ws_rx[-1].t_ns if ws_rx else t1_ns) + max(ecu_lat, default=0)
    cmd_tx = within(cmd_tx_all, t0_ns, cmd_end)
    cmd_delays, cmd_lost = match_delays(cmd_tx, cmd_rx_all)
    loop, _ = response_latencies([r.t_ns for r in ws_tx], [r.t_ns for r in cmd_rx_all])
    lateness, skipped = send_lateness([r.t_ns for r in ws_tx], period_ns)
    timing = MeasuredTiming(
        period_ns=period_ns,
        ws_sent=period_jitter([r.t_ns for r in ws_tx], period_ns),
        ws_received=period_jitter([r.t_ns for r in ws_rx], period_ns),
        ws_lateness=percentiles(lateness),
        ws_skipped=skipped,
        ws_delay=percentiles(ws_delays),
        ecu_latency=percentiles(ecu_lat),
        cmd_delay=percentiles(cmd_delays),
        loop_latency=percentiles(loop),
        late_commands=sum(1 for x in loop if x > period_ns),
        ws_sent_n=len(ws_tx),
        ws_lost=len(ws_lost),
        cmd_sent_n=len(cmd_tx),
        cmd_lost=len(cmd_lost),
        unanswered_samples=unanswered,
    )
    samples = {"ws_lateness": lateness, "ws_delay": ws_delays, "ecu_latency": ecu_lat,
               "cmd_delay": cmd_delays, "loop": loop}  # fmt: skip
    return WindowTiming(timing, samples)


def own_messages(codec: Codec, node: str) -> frozenset[str]:
    """The messages the DBC has ``node`` (``PLANT``, ``ECU``) send: on the bus, a frame of one
    of them that ``node``'s log received came from another sender."""
    return frozenset(m.name for m in codec.database.messages if node in (m.senders or ()))


def foreign_frames(records: Iterable[Record], own: frozenset[str]) -> dict[str, int]:
    """Received frames of the messages ``own`` (:func:`own_messages`) in a node's log, counted
    by message name (the node never receives its own: another sender's, which no trace or
    timing uses)."""
    counts: dict[str, int] = {}
    for r in records:
        if r.is_rx and r.name in own:
            counts[r.name] = counts.get(r.name, 0) + 1
    return dict(sorted(counts.items()))


def stop_windows(records: Sequence[Record], codec: Codec) -> list[list[Record]]:
    """The plant's own (transmitted) ``PLANT_STATE`` records split into stops (a gap above
    :data:`STOP_GAP_NS`, or the Distance signal falling, starts the next stop); received ones,
    another sender's, are never part of a stop (:func:`foreign_frames`)."""
    stops: list[list[Record]] = []
    last_t: int | None = None
    last_d = -1.0
    for rec in select(records, "PLANT_STATE", is_rx=False):
        d = float(decode(codec, rec).get("Distance", math.nan))
        if last_t is None or rec.t_ns - last_t > STOP_GAP_NS or d < last_d:
            stops.append([])
        stops[-1].append(rec)
        last_t, last_d = rec.t_ns, d
    return stops


# ----------------------------------------------------------------------------- control metrics
@dataclass(frozen=True, slots=True)
class StopEnd:
    """Where a stop ended by the plant's own account (None: it did not reach 4 km/h)."""

    distance_m: float | None
    time_s: float | None


def trace_from_log(
    states: Sequence[Record],
    commands: Sequence[Record],
    end: StopEnd,
    car: QuarterCar,
    codec: Codec,
) -> tuple[metrics.Trace, list[State]]:
    """A :class:`tools.common.metrics.Trace` of one stop from its ``PLANT_STATE`` frames.

    Time 0 is the stop's first ``PLANT_STATE`` (published at the start of braking); ω is
    (1 − λ) v / r, eq. (4) solved for ω. The commands are the ``BRAKE_PRESSURE_CMD`` frames in
    the stop, as torque kb·Pb clipped to the actuator's maximum, held from their time on (0
    before the first). With ``end`` known, a last sample sits at the plant's exact stop time and
    distance at 4 km/h.
    """
    if len(states) < 2:
        raise RealtimeError("a stop with fewer than two PLANT_STATE frames")
    r = car.vehicle.wheel_radius_m
    t0 = states[0].t_ns
    rows = []
    for rec in states:
        s = decode(codec, rec)
        if not s:
            continue
        v, slip = float(s["TrueVehicleSpeed"]), float(s["TrueSlip"])
        rows.append(((rec.t_ns - t0) / 1e9, v, (1.0 - slip) * v / r, float(s["BrakeTorque"]),
                     float(s["Distance"]), slip))  # fmt: skip
    if end.distance_m is not None and end.time_s is not None:
        last = rows[-1]
        if end.time_s <= last[0]:
            rows.pop()
            last = rows[-1]
        rows.append((end.time_s, STOP_SPEED_M_S, (1.0 - last[5]) * STOP_SPEED_M_S / r, last[3],
                     end.distance_m, last[5]))  # fmt: skip
    arr = np.asarray(rows, dtype=np.float64)
    kb, t_max = car.actuator.gain_nm_per_bar, car.actuator.max_torque_nm
    t_end_ns = t0 + round(arr[-1, 0] * 1e9)
    cmd_t, cmd_nm = [0.0], [0.0]
    for rec in commands:
        if t0 <= rec.t_ns <= t_end_ns:
            p = decode(codec, rec).get("PressureCmd")
            if p is not None:
                cmd_t.append((rec.t_ns - t0) / 1e9)
                cmd_nm.append(min(float(p) * kb, t_max))
    trace = metrics.Trace(
        t_s=arr[:, 0], v_m_s=arr[:, 1], omega_rad_s=arr[:, 2], torque_nm=arr[:, 3],
        distance_m=arr[:, 4], slip=arr[:, 5],
        command_t_s=np.asarray(cmd_t), command_nm=np.asarray(cmd_nm),
    )  # fmt: skip
    states_out = [State(float(a), float(b), float(c), float(d), float(e))
                  for a, b, c, d, e, _ in rows]  # fmt: skip
    return trace, states_out
