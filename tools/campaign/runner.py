"""Running many cases: in this process, on local worker processes, or on a Dask cluster.

A case carries its own seed and a run depends on nothing else, so the three ways give the same
rows in the same (case) order. Dask (``distributed``, the ``cluster`` extra) is imported only
when an address is given.

Local workers (:class:`tools.campaign.local_pool.WorkerPool`) leave the stop signals to the
parent: a stop signal sent to the whole process group (Ctrl-C, a closed terminal's SIGHUP,
Ctrl-\\) ends a campaign exactly as one sent to the parent alone. A stop request ends a
campaign run here or on Dask alike, with the rows of the finished cases. A local worker that
dies at any moment (killed: the OOM killer, a stray ``kill``) costs no case and cannot hang the
campaign: its case runs again on a new worker (:data:`tools.campaign.local_pool.MAX_RERUNS`
times at most, then :class:`WorkerLostError`), the other workers run on.
A campaign's caller can save the finished rows as they come (``on_row``, :class:`SaveThrottle`),
so that a campaign killed outright (SIGKILL, the OOM killer, a power cut) leaves them.
"""

from __future__ import annotations

import os
import queue
import sys
from collections.abc import Callable, Sequence
from typing import Any, Protocol, cast

from tools.campaign.attacks import AttackCase, run_attack_case
from tools.campaign.cases import Case, case_log_path, run_sim
from tools.campaign.criteria import Criteria, evaluate
from tools.campaign.local_pool import MAX_RERUNS, WorkerPool
from tools.campaign.records import AttackRow, JitterRow, WallStats
from tools.campaign.save_throttle import OnRow, SaveThrottle
from tools.common.records import Absent
from vbus.wall import BUS_GONE

Row = JitterRow | AttackRow
AnyCase = Case | AttackCase
"""A jitter-suite case or an attack case: both carry a ``key`` and their own seed."""
Progress = Callable[[int, int], None]

STOP_POLL_S = 0.2
"""How often a campaign looks for a stop request while its workers (local or Dask) compute."""


class Stop(Protocol):
    """What a campaign reads of :class:`vbus.cli_common.StopRequest`."""

    @property
    def requested(self) -> bool: ...


def run_case(case: AnyCase, criteria: Criteria, log_path: str | None = None) -> Row:
    """Run one case in simulated time and evaluate it (a picklable top-level function);
    ``log_path``: also write its frames there (format by suffix). An attack case is run and
    judged by :mod:`tools.campaign.attacks`."""
    if isinstance(case, AttackCase):
        return run_attack_case(case, criteria, log_path)
    return evaluate(case, run_sim(case, log_path), criteria)


def _log_of(log: str | None, index: int, case: AnyCase) -> str | None:
    return None if log is None else case_log_path(log, index, case)


def _run_job(job: tuple[AnyCase, Criteria, str | None]) -> Row:
    """A job of :func:`run_local`'s workers: :func:`run_case` (looked up as it runs)."""
    return run_case(*job)


def run_local(
    cases: Sequence[AnyCase],
    criteria: Criteria,
    workers: int = 1,
    progress: Progress | None = None,
    log: str | None = None,
    stop: Stop | None = None,
    on_row: OnRow | None = None,
) -> list[Row]:
    """Rows of ``cases`` (in case order), over ``workers`` processes (1: in this process).

    ``log``: a log path template; case ``i`` writes :func:`tools.campaign.cases.case_log_path`.
    ``stop``: once it is requested no case starts (in this process) or the workers are
    terminated (pool, within :data:`STOP_POLL_S`); the rows of the finished cases are returned.
    ``on_row``: given the finished rows as they come, throttled (:class:`SaveThrottle`), and
    all of them before this returns or raises :class:`WorkerLostError`.
    """
    rows: list[Row | None] = [None] * len(cases)
    saver = SaveThrottle(on_row, rows)
    if workers <= 1 or len(cases) <= 1:
        for i, case in enumerate(cases):
            if stop is not None and stop.requested:
                break
            rows[i] = run_case(case, criteria, _log_of(log, i, case))
            saver.finished()
            if progress is not None:
                progress(i + 1, len(cases))
        saver.flush()
        return [r for r in rows if r is not None]
    jobs = [(case, criteria, _log_of(log, i, case)) for i, case in enumerate(cases)]
    with WorkerPool(_run_job, min(workers, len(cases))) as pool:  # leaving it ends the workers
        for i, row in pool.results(
            jobs,
            stopped=lambda: stop is not None and stop.requested,
            waited=saver.idle,
            poll_s=STOP_POLL_S,
        ):
            rows[i] = row
            saver.finished()
            if progress is not None:
                progress(sum(r is not None for r in rows), len(rows))
    finished = [r for r in rows if r is not None]
    saver.flush()
    if pool.lost:
        lost = "; ".join(f"case {cases[i].key} ({how})" for i, how in sorted(pool.lost.items()))
        raise WorkerLostError(
            f"{len(pool.lost)} case(s) lost, each worker running them died "
            f"{MAX_RERUNS + 1} times: {lost}: {len(finished)} of {len(cases)} cases "
            "finished",
            finished,
        )
    return finished


class WorkerLostError(RuntimeError):
    """Cases whose workers died more than :data:`tools.campaign.local_pool.MAX_RERUNS` times
    were given up; ``rows``: the rows of the cases that finished, in case order."""

    def __init__(self, message: str, rows: list[Row]) -> None:
        super().__init__(message)
        self.rows = rows


def run_dask(
    cases: Sequence[AnyCase],
    criteria: Criteria,
    address: Any,
    progress: Progress | None = None,
    log: str | None = None,
    stop: Stop | None = None,
    on_row: OnRow | None = None,
) -> list[Row]:
    """Rows of ``cases`` (in case order) computed on a Dask cluster: a scheduler address or a
    ``Client``.

    ``log`` as for :func:`run_local`; the workers write the files, on their own hosts, at
    the path made absolute here (a worker's own directory is not the one the user checked).
    A lost worker costs only the cases it was running: Dask runs them again elsewhere (a case
    is a pure function of itself, so the rows do not change), and a result is released from
    the cluster as soon as it is taken.
    ``stop``: once it is requested (looked for every :data:`STOP_POLL_S` while waiting) no
    further result is waited for and the unfinished cases are cancelled; the rows of the
    finished cases are returned. The cases left unfinished by an error are cancelled too.
    ``on_row`` as for :func:`run_local`.

    Raises
    ------
    RuntimeError
        ``distributed`` is not installed.
    """
    try:
        from distributed import Client
    except ImportError:
        raise RuntimeError(
            "--dask needs Dask distributed: pip install 'brake-ecu-emulator[cluster]'"
        ) from None
    if log is not None:
        log = os.path.abspath(log)
    own = not isinstance(address, Client)
    client = Client(address) if own else address  # type: ignore[no-untyped-call]
    try:
        futures = [
            client.submit(
                run_case,
                case,
                criteria,
                _log_of(log, i, case),
                key=f"jitter-{i}-{case.key}",
                pure=False,
            )
            for i, case in enumerate(cases)
        ]
        index = {f.key: i for i, f in enumerate(futures)}
        # Each future puts itself here when it finishes (from a client thread): a get with a
        # timeout, because a signal handler only sets the stop flag, and a plain wait for the
        # next result would keep the stopped parent waiting for a worker.
        finished: queue.SimpleQueue[Any] = queue.SimpleQueue()
        for f in futures:
            f.add_done_callback(finished.put)
        rows: list[Row | None] = [None] * len(cases)
        saver = SaveThrottle(on_row, rows)
        done = 0
        try:
            while done < len(futures) and not (stop is not None and stop.requested):
                try:
                    future = finished.get(timeout=STOP_POLL_S)
                except queue.Empty:
                    saver.idle()
                    continue
                rows[index[future.key]] = future.result()
                # Released once taken: a result the cluster still held would be recomputed,
                # for nothing, if the worker holding it were lost before the campaign ends.
                future.release()
                done += 1
                saver.finished()
                if progress is not None:
                    progress(done, len(cases))
        finally:
            unfinished = [f for f in futures if rows[index[f.key]] is None]
            if unfinished:
                client.cancel(unfinished)
            saver.flush()
        return [r for r in rows if r is not None]
    finally:
        if own:
            client.close()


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
    request ends the campaign after the current case, and so does a bus that is gone (the
    case's row says so: ``wall.stop_reason``). The ECU must be configured for each case's
    ``WHEEL_SPEED`` period; background load is not injected on a real bus. ``args.log``
    (a path template) logs each case to :func:`tools.campaign.cases.case_log_path`.
    ``args.secoc_key``: SecOC with that key file, one freshness state for the whole campaign
    (the ECU's runs on across cases), persisted as ``brake-plant`` does. ``on_row`` is given
    the rows so far after each case (the caller saves them).
    """
    from dbc.codec import Codec
    from plant.node import TraceSample
    from tools.campaign.cases import INPUTS, make_plant, record
    from tools.campaign.inject import FaultInjector, SendImpairment
    from vbus.cli_common import log_channel_from_args, open_bus_from_args
    from vbus.clock import MonotonicClock
    from vbus.secoc_store import SecOcHost, secoc_from_args, warn_unauthenticated
    from vbus.wall import WallRunner

    rows: list[Row] = []
    secoc = secoc_from_args(args, Codec(), "brake-jitter", ["BRAKE_DEMAND"], ["BRAKE_PRESSURE_CMD"])
    bus = open_bus_from_args(args)
    if secoc is None:
        warn_unauthenticated("brake-jitter")
    try:
        for i, case in enumerate(cases):
            if stop.requested:
                break
            codec = Codec()
            samples: list[TraceSample] = []
            plant = make_plant(case, codec, samples, None if secoc is None else secoc[0])
            profile = case.perturbation.timing_profile(case.seed)
            impair = SendImpairment({n: profile.message(n) for n in INPUTS}, codec, case.seed)
            injector = FaultInjector(
                plant, codec, case.perturbation.content_fault(), impair, case.seed
            )
            log_path = _log_of(args.log, i, case)
            hosted: Any = injector if secoc is None else SecOcHost(injector, secoc[1])
            runner = WallRunner(
                hosted, bus, MonotonicClock(), log_path,
                stop_when=_finished(injector),
                max_duration_ns=round(args.max_s * 1e9),
                log_channel=log_channel_from_args(args),
            )  # fmt: skip
            stop.on_stop(runner.stop)
            stats = runner.run()
            rec = record(plant, injector, samples)
            rec.dropped_inputs = impair.dropped
            rec.commands_accepted = plant.commands_accepted
            rec.commands_rejected = dict(plant.rejected)
            rec.wall = WallStats(
                ticks=stats.ticks,
                late_ticks=stats.late_ticks,
                lateness_p50_ns=stats.lateness_percentile_ns(50),
                lateness_p99_ns=stats.lateness_percentile_ns(99),
                stop_reason=stats.stop_reason,
                stop_detail=stats.stop_detail,
                log_error=stats.log_error or None,
                log_unwritten=stats.log_unwritten,
            )
            rows.append(evaluate(case, rec, criteria))
            if on_row is not None:
                on_row(rows)
            if progress is not None:
                progress(i + 1, len(cases))
            if stats.stop_reason == BUS_GONE:
                break  # every later case would wait BUS_GONE_NS on the same dead bus
    finally:
        bus.shutdown()
        if secoc is not None:
            secoc[1].close()
    return rows


def report_bus_faults(rows: Sequence[Row], log_template: str | None) -> str | None:
    """The runs of :func:`run_bus` that were not whole measurements, as brake-ecu and
    brake-plant report them: one ``error:`` line for a bus that is gone (it ended the campaign:
    returns :data:`vbus.wall.BUS_GONE`, the ``stopped_by`` of the results) and one for the
    cases whose ``--log`` failed (the runs went on; None returned); a warning for the cases in
    which the plant took none of the ECU's commands."""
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
    gone = next((wall for _, wall in walls if wall.stop_reason == BUS_GONE), None)
    if gone is None:
        return None
    print(f"brake-jitter: error: {BUS_GONE}: {gone.stop_detail}", file=sys.stderr)
    return BUS_GONE


def _report_refused_commands(rows: Sequence[Row]) -> None:
    """One warning for the bus cases whose ECU sent commands of which the plant took none:
    their verdicts judge the driver braking alone, not that ECU's control (a DBC or SecOC
    key that does not fit, a counter that never runs)."""
    refused = [
        r
        for r in rows
        if isinstance(r, JitterRow)
        and r.metrics.commands_received > 0
        and r.metrics.commands_accepted == 0
    ]
    if not refused:
        return
    first = refused[0].metrics
    reasons = {k: n for k, n in sorted(cast(dict[str, int], first.commands_rejected).items()) if n}
    print(
        f"brake-jitter: warning: {len(refused)} case(s) in which the plant took none of the "
        f"ECU's commands, the first {refused[0].case.key}: {first.commands_received} received, "
        f"rejected {reasons}; do the ECU's frames fit the DBC (and the SecOC key)?",
        file=sys.stderr,
    )


def _finished(injector: Any) -> Callable[[], bool]:
    """``injector.finished`` as a predicate bound to this injector (not the loop variable)."""
    return lambda: bool(injector.finished)
