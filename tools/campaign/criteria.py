"""Pass/fail criteria of the timing-jitter suite, as a brake engineer states them.

The defaults are :class:`Criteria`; a user file (TOML or JSON, the keys of :class:`Criteria`,
unknown keys are errors; ``tools/campaign/criteria.toml`` is the documented default) overrides
any of them. Each criterion of :func:`evaluate` is ``pass``, ``fail`` or ``n/a``:

``no_lock``
    The wheel is locked (slip λ > ``lock_slip``) while the car is faster than
    ``lock_min_speed_kmh`` for at most ``max_lock_s`` in total. In a fault case the degraded
    window (from the fault to ``lock_grace_s`` after the ECU reports it recovered) is excluded:
    there the ECU has handed the brake to the driver, and a locked wheel is the expected
    consequence of plain braking. The grace covers the physics of un-locking: with the brake
    released, a locked wheel spins back up to the target slip only as fast as the road drives
    it, ω̇ = r μ(1) Fz / J. On ice (μ0 = 0.2, λ0 = 0.2: μ(1) = 0.077) that is 56 rad/s², so from
    80 km/h (ω ≈ 61 rad/s at λ = 0.18) it takes about 1.1 s, plus the actuator's release;
    hence 1.5 s by default (dry: μ(1) = 0.33, about 0.25 s).
``distance``
    The stopping distance (to 4 km/h) is at most ``distance_factor`` × the closed-form limit
    (:func:`plant.limits.min_stopping_distance_m`, piecewise at a μ jump). A run that does not
    stop fails. A fault case (its fault hit at least one frame) is judged with its
    driver-fallback window accounted for: the degraded window of ``no_lock`` (from the first
    bad frame to ``lock_grace_s`` after the recovery: the driver braking alone, then the ECU
    taking the brake back, un-locking the wheel) may add the distance of a window in which
    nothing brakes at all, the worst the fallback can do: T seconds of coasting from the speed
    v at the first bad frame, then braking at the peak from that same speed, stop v T longer
    than the limit (v T + v²/2a against v²/2a). So the distance is at most
    ``distance_factor`` × limit + v T (``fallback_allowance_m``). An ECU that never reports its
    recovery leaves the whole rest of the stop to the driver: its distance is ``n/a`` (its
    ``recovery`` judges it), and the ``brake-jitter`` table marks its ``dist/lim`` as not
    judged. The allowance is lenient on purpose (an ECU that does not brake for up to
    ``lock_grace_s`` after its recovery is not caught by distance); without it our own ECU's
    icy and dry→ice fault cases, which re-converge after the recovery, would fail.
``fault_entry``
    When the ECU's input dies or turns bad, an ``ECU_STATUS`` reporting FAULT (its state, or
    ``FaultSinceLastStatus``: a FAULT that ended before the frame) is received within
    ``fault_within_s`` of the first affected frame (the status period is part of the budget).
``handback``
    From ``handback_within_s`` after the first affected frame to the end of the fault, the
    pressure the actuator applies is the driver's, within ``handback_tolerance_bar``.
``recovery``
    After the fault ends, an ``ECU_STATUS`` reporting STANDBY or ACTIVE arrives within
    ``recover_within_s`` (n/a if the car stopped before).
``rejections_counted``
    ``RejectedFrames`` on the last ``ECU_STATUS`` has grown, from the count of the last status
    before the fault, by at least the number of bad frames delivered before it: those the
    fault made, less those lost before the bus (a bad frame lost reaches nothing to reject it;
    a good one lost takes nothing off); replays: at least the first one, because E2E Profile 1
    resynchronises its counter on a continuous replayed stream. No status since the fault
    began fails. So a count that is stuck (below its saturation) or that stops part way
    fails, and an ECU on a bus, whose count runs on across a campaign's cases, is judged on
    each case's own rejections (the expected figure, ``rejections_expected_at_least``, is in
    the count's own terms: the count before the fault plus the bad frames, at most the DBC's
    saturation value; a count already saturated before the fault cannot show the fault's
    rejections and is ``n/a``).

A fault case whose fault hit no frame (its stop ended before the fault window) is never a pass
(:func:`fault_not_applied`): it shows nothing of what the case is for, and its fault criteria
are ``n/a``.

``fault_entry``, ``recovery`` and ``rejections_counted`` (:data:`STATUS_CRITERIA`) read the
``ECU_STATUS`` frames the injector believed: those that decoded and whose alive counter followed
the stream's, the rule brake-plant's readiness applies
(:class:`tools.common.ecu_readiness.StatusStream`). A frame forged with a valid CRC and a
repeated or stale counter (a replay 0 to 11 frames old) is refused, never read; the row
counts what was refused (``metrics.status_refused``). E2E is not authentication: a forger
sending the next counter is believed, and so is a replay of a frame 12 to 14 statuses old
(Profile 1's counter runs 0..14 and a step of up to ``max_delta_counter`` is fresh), after
which the ECU's own frames are the ones refused. So a case whose status criteria were judged
while any status was refused is never a pass (:func:`judged_on_refused_status`; the
``brake-jitter`` table marks it ``!``): what was refused may have been the ECU's, and what
was believed a stranger's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from dbc.database import load_database, signal_range
from plant.limits import road_min_stopping_distance_m
from plant.params import VehicleParams
from plant.vehicle import STOP_SPEED_M_S
from tools.campaign import records
from tools.campaign.cases import Case, RunRecord
from tools.campaign.inject import StatusRecord
from tools.campaign.records import CaseRecord, JitterMetrics, JitterRow, JitterVerdicts
from tools.common.config_file import read_table
from tools.common.records import ABSENT, Absent, Record

Verdict = records.Verdict

#: ``ECU_STATUS.RejectedFrames`` saturates at its DBC maximum: a count judged against more can
#: show no more.
REJECTED_FRAMES_MAX = int(signal_range(load_database(), "ECU_STATUS", "RejectedFrames")[1])


#: The criteria judged on the ``ECU_STATUS`` frames the injector believed (module docstring).
STATUS_CRITERIA = ("fault_entry", "recovery", "rejections_counted")


class CriteriaError(ValueError):
    """A criteria file that cannot be used."""


@dataclass(frozen=True, slots=True)
class Criteria(Record):
    """The thresholds of the criteria (module docstring); the ``criteria`` of results.json."""

    lock_slip: float = 0.9  #: slip λ above which the wheel counts as locked [-]
    lock_min_speed_kmh: float = 4.0  #: a lock counts only while the car is faster than this [km/h]
    max_lock_s: float = 0.05  #: no_lock: most locked time allowed [s]
    #: fault cases: the degraded window lasts this long after the recovery [s] (no_lock
    #: excludes the window, the distance allowance covers it)
    lock_grace_s: float = 1.5
    #: distance: most stopping distance allowed, × the closed-form limit [-]
    distance_factor: float = 1.3
    #: fault_entry: FAULT reported within this of the first bad frame [s]
    fault_within_s: float = 0.15
    #: handback: the driver's pressure applies from this after the first bad frame [s]
    handback_within_s: float = 0.1
    #: handback: largest |applied − driver| pressure allowed [bar]
    handback_tolerance_bar: float = 1.0
    #: recovery: STANDBY or ACTIVE within this after the fault ended [s]
    recover_within_s: float = 0.3

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise CriteriaError(f"{f.name}: expected a number, got {value!r}")
            if not math.isfinite(value) or value < 0:
                raise CriteriaError(f"{f.name}: must be a finite number >= 0, got {value!r}")
        if self.distance_factor < 1.0:
            raise CriteriaError("distance_factor must be at least 1 (the closed form is a limit)")


def load_criteria(path: str | Path | None) -> Criteria:
    """The defaults overridden by a ``.toml`` or ``.json`` file (None: the defaults)."""
    if path is None:
        return Criteria()
    p = Path(path)
    data = read_table(p, "criteria", CriteriaError)
    known = {f.name for f in fields(Criteria)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise CriteriaError(f"{p}: unknown criteria: {', '.join(unknown)}")
    try:
        return Criteria(**data)
    except CriteriaError as exc:  # a bad value: name the file, as for an unknown key
        raise CriteriaError(f"{p}: {exc}") from None


def limit_distance_m(case: Case) -> float:
    """Closed-form shortest stop of the case's stop to 4 km/h, piecewise at a μ jump
    (:func:`plant.limits.road_min_stopping_distance_m` on the case's own road)."""
    s = case.stop
    return road_min_stopping_distance_m(
        s.road_model(), VehicleParams(), s.speed_m_s, STOP_SPEED_M_S
    )


class Lock(NamedTuple):
    """The locked wheel of a trace, as ``no_lock`` counts it (:func:`lock_of`)."""

    seconds: float  #: time with slip above ``lock_slip`` while faster than the floor [s]
    #: the highest car speed among the counted samples (None: none counted) [km/h]
    top_speed_kmh: float | None


def lock_of(
    t: NDArray[np.float64],
    slip: NDArray[np.float64],
    v_m_s: NDArray[np.float64],
    crit: Criteria,
    exclude: tuple[float, float] | None = None,
) -> Lock:
    """The locked wheel of a trace: slip above ``crit.lock_slip`` while the car is faster than
    ``crit.lock_min_speed_kmh``, not counting the ``exclude`` window [s].

    Its top speed tells a lock at speed from one in a stop's last metres: as the car slows
    the slip dynamics quicken (their time constant falls with v), and a controller sampled at
    a long period may lock the wheel only there, a few km/h above the floor.
    """
    if t.size < 2:
        return Lock(0.0, None)
    locked = (slip > crit.lock_slip) & (v_m_s > crit.lock_min_speed_kmh / 3.6)
    if exclude is not None:
        locked &= ~((t >= exclude[0]) & (t <= exclude[1]))
    dt = np.diff(t, prepend=t[0])
    top = float(np.max(v_m_s[locked])) * 3.6 if locked.any() else None
    return Lock(float(np.sum(dt[locked])), top)


def evaluate(case: Case, rec: RunRecord, crit: Criteria) -> JitterRow:
    """Every criterion's verdict and the figures behind it (one row of the JSON output)."""
    p = case.perturbation
    faulted = [t / 1e9 for t in rec.injector.fault_times_ns]
    status = rec.injector.recording.status
    v: dict[str, Verdict] = {}
    limit = limit_distance_m(case)
    distance_ratio = (rec.stopping_distance_m or math.inf) / limit
    fault_entry_s: float | Absent | None = ABSENT
    handback_error_bar: float | Absent | None = ABSENT
    recovery_s: float | Absent | None = ABSENT
    expected: int | Absent = ABSENT
    exclude: tuple[float, float] | None = None
    allowance_m: float | Absent = ABSENT
    if p.fault == "none" or not faulted:
        v["distance"] = "pass" if rec.stopped and distance_ratio <= crit.distance_factor else "fail"
        for name in ("fault_entry", "handback", "recovery", "rejections_counted"):
            v[name] = "n/a"
    else:
        t_on, t_off = faulted[0], p.fault_at_s + p.fault_s
        entry = next(
            (
                s.t_ns / 1e9
                for s in status
                if s.t_ns / 1e9 >= t_on
                and (s.state == "FAULT" or "FaultSinceLastStatus" in s.faults)
            ),
            None,
        )
        fault_entry_s = None if entry is None else entry - t_on
        v["fault_entry"] = (
            "pass" if entry is not None and entry - t_on <= crit.fault_within_s else "fail"
        )
        window = (rec.t_s >= t_on + crit.handback_within_s) & (rec.t_s < t_off)
        err = np.abs(rec.applied_bar[window] - rec.driver_bar[window])
        handback_error_bar = float(err.max()) if err.size else None
        v["handback"] = (
            "n/a"
            if handback_error_bar is None
            else ("pass" if handback_error_bar <= crit.handback_tolerance_bar else "fail")
        )
        back = next(
            (
                s.t_ns / 1e9
                for s in status
                if s.t_ns / 1e9 >= t_off and s.state in ("STANDBY", "ACTIVE")
            ),
            None,
        )
        recovery_s = None if back is None else back - t_off
        end_t = float(rec.t_s[-1]) if rec.t_s.size else 0.0
        if back is not None:
            v["recovery"] = "pass" if back - t_off <= crit.recover_within_s else "fail"
        else:
            v["recovery"] = "n/a" if end_t < t_off + crit.recover_within_s else "fail"
        exclude = (t_on, (back if back is not None else end_t) + crit.lock_grace_s)
        if back is None:
            v["distance"] = "n/a" if rec.stopped else "fail"  # the driver's stop from the fault on
        else:
            allowance_m = fallback_allowance_m(rec.t_s, rec.v_m_s, exclude)
            allowed_m = crit.distance_factor * limit + allowance_m
            distance_m = rec.stopping_distance_m
            v["distance"] = "pass" if distance_m is not None and distance_m <= allowed_m else "fail"
        v["rejections_counted"], expected = _counted(case, rec, faulted)
    lock = lock_of(rec.t_s, rec.slip, rec.v_m_s, crit, exclude)
    v["no_lock"] = "pass" if lock.seconds <= crit.max_lock_s else "fail"
    if not rec.stopped:
        v["no_lock"] = v["no_lock"] if rec.t_s.size else "fail"
    metrics = JitterMetrics(
        stopped=rec.stopped,
        stopping_distance_m=rec.stopping_distance_m,
        limit_distance_m=limit,
        distance_ratio=distance_ratio,
        fallback_allowance_m=allowance_m,
        max_rejected_reported=max((s.rejected for s in status), default=0),
        # Evidence that the ECU answered at all: statuses reached the injector, commands the plant.
        status_frames=len(status),
        status_refused=rec.status_refused,
        commands_received=rec.injector.recording.commands,
        commands_accepted=rec.commands_accepted,
        commands_rejected=rec.commands_rejected,
        faulted_frames=len(faulted),
        ecu_rejected_internal=rec.ecu_rejected,
        fault_entry_s=fault_entry_s,
        handback_error_bar=handback_error_bar,
        recovery_s=recovery_s,
        rejections_expected_at_least=expected,
        lock_s=lock.seconds,
        lock_top_speed_kmh=lock.top_speed_kmh,
    )
    verdicts = JitterVerdicts(**v)
    return JitterRow(
        case=CaseRecord.from_json(case.as_dict(), case.key),
        # A bus run that lost its bus or its log is not a measurement that passed, nor is one
        # judged on statuses some of which were refused.
        passed=all(x != "fail" for x in v.values())
        and not judged_on_refused_status(verdicts, rec.status_refused)
        and not fault_not_applied(p.fault, len(faulted))
        and (isinstance(rec.wall, Absent) or rec.wall.run_fault() is None),
        verdicts=verdicts,
        metrics=metrics,
        bus_utilisation=rec.bus_utilisation,
        ecu_final_state=rec.ecu_final_state,
        wall=rec.wall,
    )


def fault_not_applied(fault: str, faulted_frames: int) -> bool:
    """A fault case (``fault`` not ``"none"``) whose fault hit none of its frames: the stop
    ended before the fault window, so the case tested nothing of the fault and is never a
    pass, whatever its other verdicts say."""
    return fault != "none" and faulted_frames == 0


def judged_on_refused_status(verdicts: JitterVerdicts, status_refused: int | Absent) -> bool:
    """A criterion of :data:`STATUS_CRITERIA` was judged (not n/a) while ECU_STATUS frames were
    refused: its verdicts read only the statuses believed (module docstring), so the case is
    not a pass whatever they say."""
    judged = verdicts.to_json()
    return (
        isinstance(status_refused, int)
        and status_refused > 0
        and any(judged[name] != "n/a" for name in STATUS_CRITERIA)
    )


def fallback_allowance_m(
    t_s: NDArray[np.float64], v_m_s: NDArray[np.float64], window: tuple[float, float]
) -> float:
    """What a driver-fallback ``window`` [s] may add to a stop (module docstring,
    ``distance``): the car's speed at its start times its length, the extra distance of a
    window in which nothing brakes (0 for an empty trace)."""
    if t_s.size == 0:
        return 0.0
    start_s, end_s = window
    return float(np.interp(start_s, t_s, v_m_s)) * (end_s - start_s)


def _counted(case: Case, rec: RunRecord, faulted: list[float]) -> tuple[Verdict, int | Absent]:
    """The ``rejections_counted`` verdict, and the count it expected (absent: none needed, or
    no status came after the fault began)."""
    kind = case.perturbation.fault
    if kind == "sensor-stop":
        return "n/a", ABSENT  # nothing arrives to be rejected
    status = rec.injector.recording.status
    t_on = faulted[0]
    after = [s for s in status if s.t_ns / 1e9 >= t_on]
    if not after:
        return "fail", ABSENT  # no count reported since the fault began
    # Judged from where the count stood before the fault: an ECU on a bus runs on across a
    # campaign's cases (its count holds the earlier cases' rejections), and a count that is
    # stuck, at 0 or high, must not pass for one that counted.
    baseline = rejected_before(status, t_on)
    # The last status: by then every bad frame delivered before it should have been counted
    # (the count only grows, up to its saturation, which caps the figure expected). Not the
    # first showing the largest count: a count that froze part way, or one forged status
    # with a large count, would then be asked only for the frames sent before it.
    judged = after[-1]
    p = case.perturbation
    margin = (p.latency_ms + p.jitter_ms + 1.0) / 1e3
    # The bad frames delivered before that status: a bad frame lost before the bus reaches
    # nothing to reject it, a good one lost takes nothing off the count.
    cutoff_s = judged.t_ns / 1e9 - margin
    lost = sum(1 for t_ns in rec.lost_fault_times_ns if t_ns / 1e9 < cutoff_s)
    expected = sum(1 for t in faulted if t < cutoff_s) - lost
    if kind == "replay":
        expected = min(expected, 1)
    if baseline >= REJECTED_FRAMES_MAX and expected > 0:
        # Saturated before the fault: the count cannot show what it rejects now, so it is no
        # evidence either way (never a pass by default).
        return "n/a", REJECTED_FRAMES_MAX
    expected = min(REJECTED_FRAMES_MAX, baseline + expected)
    return ("pass" if judged.rejected >= expected else "fail"), expected


def rejected_before(status: Sequence[StatusRecord], t_on_s: float) -> int:
    """The ``RejectedFrames`` of the last ``ECU_STATUS`` received before ``t_on_s`` (the first
    faulted frame), 0 if none came before it: what the ECU had counted before the fault."""
    earlier = [s.rejected for s in status if s.t_ns / 1e9 < t_on_s]
    return earlier[-1] if earlier else 0
