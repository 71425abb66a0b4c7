"""A campaign against an ECU on a real bus, on the wall clock (``brake-jitter --target bus``):
:func:`run_bus` runs the cases one after the other, :func:`report_bus_faults` reports the runs
that were not whole measurements.

The ECU on the bus runs on from case to case, so each case begins as ``brake-plant``'s stops
do (:class:`BusCase`, :mod:`tools.campaign.bus_case`): the car stands parked with the pedal
released on alive counters that run on across the campaign
(:class:`tools.common.parked.ParkedCar`) for ``--pause-s``, then until the ECU is ready
(:mod:`tools.common.ecu_readiness`) or ``--wait-ecu-s`` more have passed, and only then the
case's stop starts, its plant time 0 there. Between two cases, while one is recorded and saved
and the next one set up, the car stands parked on the wire too
(:mod:`tools.campaign.between_cases`). No case boundary shows the ECU a counter jump or a
silence, so no case begins in a FAULT the previous one left (the driver braking alone at its
start), and the campaign stores no receive-timeout fault in the ECU.
"""

from __future__ import annotations

import gc
import sys
from collections.abc import Callable, Sequence
from typing import Any, cast

from tools.campaign import trace
from tools.campaign.between_cases import HandOverClock, ParkedBetween, command_verifier
from tools.campaign.bus_case import BuiltCase, BusCase, OnRunningCounters
from tools.campaign.bus_watch import report_plant_watch, warn_cases
from tools.campaign.cases import Case
from tools.campaign.criteria import Criteria, evaluate
from tools.campaign.records import JitterRow, WallStats
from tools.campaign.runner import CampaignError, Progress, Row, log_of
from tools.common.records import Absent
from vbus.errors import one_line
from vbus.wall import BUS_GONE, STOPPED

__all__ = ["PAUSE_S", "WAIT_ECU_S", "BusCase", "OnRunningCounters", "report_bus_faults", "run_bus"]


#: Defaults of ``--pause-s`` and ``--wait-ecu-s`` (brake-plant's): the standstill before each
#: case, and how much longer it waits for a ready ECU.
PAUSE_S = 1.0
WAIT_ECU_S = 10.0


def run_bus(
    cases: Sequence[Case],
    criteria: Criteria,
    args: Any,
    stop: Any,
    progress: Progress | None = None,
    on_row: Callable[[list[Row]], object] | None = None,
) -> list[Row]:
    """Run ``cases`` one after the other against an ECU on a real bus, on the wall clock.

    Our plant (behind :class:`tools.campaign.inject.FaultInjector` with send-side impairments) is
    hosted by :class:`vbus.wall.WallRunner` on the bus of the shared flags ``args``; a stop
    request ends the campaign at once: the case it interrupts has no row (it was not run, not
    judged: an interrupted stop is no verdict on the ECU), and no case starts after it. A bus
    that is gone ends the campaign after the current case (the case's row says so:
    ``wall.stop_reason``). The ECU must be configured for each case's
    ``WHEEL_SPEED`` period; background load is not injected on a real bus. Each stop ends
    ``args.max_s`` after its start if the car still moves (its plant's limit too, not the
    simulated target's :data:`tools.common.presets.MAX_RUN_S`). ``args.log``
    (a path template) logs each case to :func:`tools.campaign.cases.case_log_path`.
    ``args.secoc_key``: SecOC with that key file, one freshness state for the whole campaign
    (the ECU's runs on across cases), persisted as ``brake-plant`` does. ``on_row`` is given
    the rows so far after each case (the caller saves them).

    Raises
    ------
    CampaignError
        A case raised: the rows of the cases before it (given to ``on_row`` already).
    """
    from dbc.codec import Codec
    from vbus.cli_common import log_channel_from_args, open_bus_from_args
    from vbus.clock import MonotonicClock
    from vbus.secoc_store import SecOcHost, secoc_from_args, warn_unauthenticated
    from vbus.wall import WallRunner

    rows: list[Row] = []
    codec = Codec()
    with secoc_from_args(
        args, codec, "brake-jitter", ["BRAKE_DEMAND"], ["BRAKE_PRESSURE_CMD"]
    ) as secoc:
        context = None if secoc is None else secoc[0]
        pause_s = getattr(args, "pause_s", PAUSE_S)
        wait_s = getattr(args, "wait_ecu_s", WAIT_ECU_S)
        counters: dict[str, int] = {}  # the plant's alive counters, running on across the cases
        bus = None
        between: ParkedBetween | None = None  # the parked car on the wire between two cases
        # The heap frozen for the campaign, as each runner freezes it for its run: the full
        # collection a runner makes as it starts then scans only what is new, not the whole
        # heap (tens of ms during which nothing is sent).
        freeze = gc.get_freeze_count() == 0
        if freeze:
            gc.collect()
            gc.freeze()
        try:
            bus = open_bus_from_args(args)
            if secoc is None:
                warn_unauthenticated("brake-jitter")
            persistence = None if secoc is None else secoc[1]
            wrap = None if persistence is None else lambda n: SecOcHost(n, persistence)
            for i, case in enumerate(cases):
                if stop.requested:
                    break
                try:
                    built = BuiltCase(case, counters, context, args.max_s, pause_s, wait_s)
                    hosted: Any = built.node if wrap is None else wrap(built.node)
                    # The runner's start ends the parked car's between the cases.
                    clock = HandOverClock(MonotonicClock(), between)
                    runner = WallRunner(
                        hosted, bus, clock, log_of(args.log, i, case),
                        stop_when=_finished(built.node),
                        # A backstop: the case ends itself max_s after its stop started.
                        max_duration_ns=round((pause_s + wait_s + args.max_s + 1.0) * 1e9),
                        log_channel=log_channel_from_args(args),
                    )  # fmt: skip
                    forget = stop.on_stop(runner.stop)
                    forgotten = getattr(bus, "echoes_forgotten", 0)  # (the filter's, running on)
                    try:
                        stats = runner.run()
                    finally:
                        forget()  # the case's runner, node and trace are not kept after it
                        clock.hand_over()  # (a runner that never started)
                    built.echoes_forgotten = getattr(bus, "echoes_forgotten", 0) - forgotten
                    between = None
                    if i + 1 < len(cases) and stats.stop_reason not in (STOPPED, BUS_GONE):
                        # The next case is set up (and this one recorded) with the car parked
                        # on the wire: the ECU sees no silence at the boundary.
                        # (SecOC on: the ECU's commands between the cases verified)
                        verify = command_verifier(codec, context, built.plant.config)
                        between = ParkedBetween(built.car, bus, wrap, verify=verify)
                        between.start()
                    if stats.stop_reason == STOPPED and stop.requested:
                        # Interrupted: not a measurement of the ECU, whatever it would say. The
                        # case was not run, as those after it (the caller says how many).
                        break
                    rows.append(evaluate(case, built.record(stats), criteria))
                except Exception as exc:  # the plant, the injector, the runner, the log
                    raise CampaignError(f"case {case.key}: {one_line(exc)}", rows) from exc
                del built, hosted, runner, forget, clock  # the case's objects, released here
                if on_row is not None:
                    on_row(rows)
                if progress is not None:
                    progress(i + 1, len(cases))
                if stats.stop_reason == BUS_GONE:
                    break  # every later case would wait BUS_GONE_NS on the same dead bus
                if freeze:
                    # The finished case's cyclic garbage collected, what lives on (the rows)
                    # frozen: each stop's full collections scan its own objects alone. The heap
                    # is mostly frozen, so this collection is short (the parked car waits).
                    gc.collect()
                    gc.freeze()
        finally:
            if between is not None:  # (a stop request, or a case that raised)
                between.end()
            if freeze:
                gc.unfreeze()
            if bus is not None:
                bus.shutdown()
    return rows


def report_bus_faults(
    rows: Sequence[Row], log_template: str | None, waited_for_ecu: bool = True
) -> str | None:
    """The runs of :func:`run_bus` that were not whole measurements, as brake-ecu and
    brake-plant report them: one ``error:`` line for a bus that is gone (it ended the campaign:
    returns :data:`vbus.wall.BUS_GONE`, the ``stopped_by`` of the results) and one for the
    cases whose ``--log`` failed (the runs went on; None returned); a warning each for the
    cases in which the ECU sent no command or the plant took none of its commands, those in
    which every status received failed its checks and, if the cases waited for a ready ECU
    (``waited_for_ecu``: a pause or a wait was given), those whose stop started with none
    ready."""
    walls = [
        (r.case.key, r.wall)
        for r in rows
        if isinstance(r, JitterRow) and not isinstance(r.wall, Absent)
    ]
    unlogged = [(key, wall) for key, wall in walls if wall.log_error is not None]
    if unlogged:
        key, first = unlogged[0]
        lost_records = sum(wall.log_unwritten for _, wall in unlogged)
        print(
            f"brake-jitter: error: --log {log_template}: {len(unlogged)} case(s) not logged whole "
            f"({lost_records} records not written), the first {key}: {first.log_error}",
            file=sys.stderr,
        )
    _report_refused_commands(rows)
    if waited_for_ecu:
        _report_unready(rows)
    _report_refused_status(rows)
    report_plant_watch(rows)
    warn_cases(
        rows,
        lambda r: not isinstance(r.wall, Absent) and r.wall.trace_samples_beyond_limit != 0,
        _trace_cut,
    )
    gone = next((wall for _, wall in walls if wall.stop_reason == BUS_GONE), None)
    if gone is None:
        return None
    print(f"brake-jitter: error: {BUS_GONE}: {gone.stop_detail}", file=sys.stderr)
    return BUS_GONE


def _trace_cut(row: JitterRow) -> str:
    wall = cast(WallStats, row.wall)
    return (
        f"case(s) in which the plant's trace outgrew its bound, the first {row.case.key}: "
        f"{wall.trace_samples_beyond_limit} samples past the {trace.TRACE_SAMPLES_MAX} kept: not "
        "judged on the whole trace"
    )


def _report_refused_commands(rows: Sequence[Row]) -> None:
    """One warning for the bus cases whose ECU sent no command at all, one for those whose
    ECU sent commands of which the plant took none: their verdicts judge the driver braking
    alone, not that ECU's control (an ECU ready but silent; a DBC or SecOC key that does not
    fit, a counter that never runs)."""
    warn_cases(
        rows,
        lambda r: r.metrics.commands_received == 0,
        lambda r: (
            f"case(s) in which the ECU sent no BRAKE_PRESSURE_CMD, the first {r.case.key}: "
            "their verdicts judge the driver braking alone"
        ),
    )

    def refused(r: JitterRow) -> str:
        m = r.metrics
        reasons = {k: n for k, n in sorted(cast(dict[str, int], m.commands_rejected).items()) if n}
        return (
            f"case(s) in which the plant took none of the ECU's commands, the first "
            f"{r.case.key}: {m.commands_received} received, rejected {reasons}; do the ECU's "
            "frames fit the DBC (and the SecOC key)?"
        )

    warn_cases(
        rows,
        lambda r: r.metrics.commands_received > 0 and r.metrics.commands_accepted == 0,
        refused,
    )


def _report_refused_status(rows: Sequence[Row]) -> None:
    """One warning for the bus cases in which ECU_STATUS frames came and every one failed its
    checks: their criteria read no status at all (a DBC that does not fit, another data id)."""
    warn_cases(
        rows,
        lambda r: (
            r.metrics.status_frames == 0
            and isinstance(r.metrics.status_refused, int)
            and r.metrics.status_refused > 0
        ),
        lambda r: (
            f"case(s) in which every ECU_STATUS received failed its checks, the first "
            f"{r.case.key}: {r.metrics.status_refused} refused; do the ECU's frames fit the DBC?"
        ),
    )


def _report_unready(rows: Sequence[Row]) -> None:
    """One warning for the bus cases whose stop started because the wait for a ready ECU ran
    out (as brake-plant warns of its first stop): that ECU did not say it was ready."""
    warn_cases(
        rows,
        lambda r: not isinstance(r.wall, Absent) and r.wall.ecu_ready_at_start is False,
        lambda r: (
            "case(s) started with no ECU ready when the wait for it ran out, the first "
            f"{r.case.key}"
        ),
    )


def _finished(node: BusCase) -> Callable[[], bool]:
    """``node.parked_again`` as a predicate bound to this node (not the loop variable)."""
    return lambda: node.parked_again
