"""Running many cases: in this process, on local worker processes, or on a Dask cluster.

A case carries its own seed and a run depends on nothing else, so the three ways give the same
rows in the same (case) order. Dask (``distributed``, the ``cluster`` extra) is imported only
when an address is given.

Local workers (:class:`tools.common.worker_pool.WorkerPool`) leave the stop signals to the
parent: a stop signal sent to the whole process group (Ctrl-C, a closed terminal's SIGHUP,
Ctrl-\\) ends a campaign exactly as one sent to the parent alone. A stop request ends a
campaign run here or on Dask alike, with the rows of the finished cases. A local worker that
dies at any moment (killed: the OOM killer, a stray ``kill``) costs no case and cannot hang the
campaign: its case runs again on a new worker (:data:`tools.common.worker_pool.MAX_RERUNS`
times at most, then :class:`WorkerLostError`), the other workers run on.
A campaign's caller can save the finished rows as they come (``on_row``, :class:`SaveThrottle`),
so that a campaign killed outright (SIGKILL, the OOM killer, a power cut) leaves them. An
exception in a case (here, on the workers, on Dask, or in :func:`tools.campaign.bus.run_bus`)
ends the campaign with :class:`CampaignError`, which carries the rows of the cases that
finished (given to ``on_row`` first) and names the case: the caller saves and reports them as
the campaign's end, not as a campaign still running.
With ``replicas`` above 1 every replica of a case is a job of its own (here, on a worker, on
Dask: :mod:`tools.campaign.replicas`) and a case's row comes once all its replicas are in: the
rows stay in case order, and a case some of whose replicas did not run has none.
"""

from __future__ import annotations

import os
import queue
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from tools.campaign.attacks import AttackCase, run_attack_case
from tools.campaign.cases import Case, case_log_path, run_sim
from tools.campaign.criteria import Criteria, evaluate
from tools.campaign.records import AttackRow, JitterRow
from tools.campaign.replicas import CaseReplica, Gather, Unit, run_replica, units
from tools.campaign.save_throttle import OnRow, SaveThrottle
from tools.common.worker_pool import MAX_RERUNS, WorkerPool
from vbus.errors import one_line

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


@dataclass(frozen=True, kw_only=True)
class CampaignOptions:
    """What a campaign does beside running its cases, wherever they run (:func:`run_local`,
    :func:`run_dask`); the defaults: nothing.

    Parameters
    ----------
    progress
        Called with (finished cases, all cases) as each case's row comes.
    log
        A log path template; case ``i`` writes :func:`tools.campaign.cases.case_log_path`.
    stop
        Once it is requested no further case starts or is waited for; the rows of the
        finished cases are returned.
    on_row
        Given the finished rows as they come, throttled (:class:`SaveThrottle`), and all of
        them before the campaign returns or raises.
    replicas
        Runs of each case, each a job of its own (:mod:`tools.campaign.replicas`; 1: the
        case's own run); a case's row, and its progress, come once its last replica is in.
    """

    progress: Progress | None = None
    log: str | None = None
    stop: Stop | None = None
    on_row: OnRow | None = None
    replicas: int = 1

    @property
    def stopped(self) -> bool:
        """Whether a stop was requested."""
        return self.stop is not None and self.stop.requested


def run_case(case: Unit, criteria: Criteria, log_path: str | None = None) -> Row:
    """Run one case in simulated time and evaluate it (a picklable top-level function);
    ``log_path``: also write its frames there (format by suffix). An attack case is run and
    judged by :mod:`tools.campaign.attacks`, a replica of a case by
    :func:`tools.campaign.replicas.run_replica` (the replica's own row).

    Raises
    ------
    CaseError
        The case raised: the message names it (the exception crosses a worker's pickling
        with its message alone).
    """
    try:
        if isinstance(case, AttackCase):
            return run_attack_case(case, criteria, log_path)
        if isinstance(case, CaseReplica):
            return run_replica(case, criteria, log_path)
        return evaluate(case, run_sim(case, log_path), criteria)
    except Exception as exc:
        raise CaseError(f"case {case.key}: {one_line(exc)}") from exc


class CaseError(RuntimeError):
    """A case raised an exception; the message is ``case <key>: <its one line>``."""


class CampaignError(RuntimeError):
    """An exception ended a campaign before its last case; ``rows``: the rows of the cases that
    finished, in case order (already given to the campaign's ``on_row``)."""

    def __init__(self, message: str, rows: list[Row]) -> None:
        super().__init__(message)
        self.rows = rows


def _ended_by(exc: Exception, rows: Sequence[Row | None], saver: SaveThrottle) -> CampaignError:
    """The :class:`CampaignError` of a campaign that ``exc`` ended, its finished ``rows``
    saved first (a save failing is :meth:`tools.jitter.output.ResultsFile.save_running`'s
    warning, not a second error hiding the first)."""
    saver.flush()
    return CampaignError(_message(exc), [r for r in rows if r is not None])


def _message(exc: Exception) -> str:
    """``exc`` in one line: a :class:`CaseError`'s own message (one line already; from a worker
    its cause is the remote traceback, not a reason), else :func:`vbus.errors.one_line`."""
    return str(exc) if isinstance(exc, CaseError) else one_line(exc)


def log_of(log: str | None, index: int, case: Unit) -> str | None:
    """Case ``index``'s log path of the template ``log`` (None: no log); a replica's
    (:class:`tools.campaign.replicas.CaseReplica`) is named by its key."""
    return None if log is None else case_log_path(log, index, case)


def _run_job(job: tuple[Unit, Criteria, str | None]) -> Row:
    """A job of :func:`run_local`'s workers: :func:`run_case` (looked up as it runs)."""
    return run_case(*job)


def run_local(
    cases: Sequence[AnyCase],
    criteria: Criteria,
    workers: int = 1,
    options: CampaignOptions = CampaignOptions(),
) -> list[Row]:
    """Rows of ``cases`` (in case order), over ``workers`` processes (1: in this process).

    ``options`` (:class:`CampaignOptions`): once its stop is requested no case starts (in this
    process) or the workers are terminated (pool, within :data:`STOP_POLL_S`); its ``on_row``
    has every finished row before this returns or raises :class:`WorkerLostError` or
    :class:`CampaignError` (a case raised).
    """
    runs = units(cases, options.replicas)
    gather = Gather(options.replicas)
    rows: list[Row | None] = [None] * len(cases)
    saver = SaveThrottle(options.on_row, rows)
    try:
        if workers <= 1 or len(runs) <= 1:
            for i, unit in runs:
                if options.stopped:
                    break
                row = gather.add(i, unit, run_case(unit, criteria, log_of(options.log, i, unit)))
                if row is not None:
                    rows[i] = row
                    saver.finished()
                    if options.progress is not None:
                        options.progress(i + 1, len(cases))
            saver.flush()
            return [r for r in rows if r is not None]
        jobs = [(unit, criteria, log_of(options.log, i, unit)) for i, unit in runs]
        with WorkerPool(_run_job, min(workers, len(jobs))) as pool:  # leaving it ends the workers
            for j, result in pool.results(
                jobs,
                stopped=lambda: options.stopped,
                waited=saver.idle,
                poll_s=STOP_POLL_S,
            ):
                i, unit = runs[j]
                row = gather.add(i, unit, result)
                if row is None:
                    continue  # more replicas of the case to come
                rows[i] = row
                saver.finished()
                if options.progress is not None:
                    options.progress(sum(r is not None for r in rows), len(rows))
    except CampaignError:
        raise
    except Exception as exc:
        raise _ended_by(exc, rows, saver) from exc
    finished = [r for r in rows if r is not None]
    saver.flush()
    if pool.lost:
        lost = "; ".join(f"case {runs[j][1].key} ({how})" for j, how in sorted(pool.lost.items()))
        what = "case(s)" if options.replicas == 1 else "replica(s)"
        raise WorkerLostError(
            f"{len(pool.lost)} {what} lost, each worker running them died "
            f"{MAX_RERUNS + 1} times: {lost}: {len(finished)} of {len(cases)} cases "
            "finished",
            finished,
        )
    return finished


class WorkerLostError(CampaignError):
    """Cases whose workers died more than :data:`tools.common.worker_pool.MAX_RERUNS` times
    were given up; ``rows``: the rows of the cases that finished, in case order."""


def run_dask(
    cases: Sequence[AnyCase],
    criteria: Criteria,
    address: Any,
    options: CampaignOptions = CampaignOptions(),
) -> list[Row]:
    """Rows of ``cases`` (in case order) computed on a Dask cluster: a scheduler address or a
    ``Client``.

    ``options`` (:class:`CampaignOptions`): the workers write the logs, on their own hosts, at
    the template made absolute here (a worker's own directory is not the one the user checked);
    each replica is a task of its own; once the stop is requested (looked for every
    :data:`STOP_POLL_S` while waiting) no further result is waited for and the unfinished cases
    are cancelled. A lost worker costs only the cases it was running: Dask runs them again
    elsewhere (a case is a pure function of itself, so the rows do not change), and a result is
    released from the cluster as soon as it is taken. The cases left unfinished by an error are
    cancelled too.

    Raises
    ------
    RuntimeError
        ``distributed`` is not installed.
    CampaignError
        A case raised (on its worker), or the cluster failed while the cases ran.
    """
    try:
        from distributed import Client
    except ImportError:
        raise RuntimeError(
            "--dask needs Dask distributed: pip install 'brake-ecu-emulator[cluster]'"
        ) from None
    log = None if options.log is None else os.path.abspath(options.log)
    own = not isinstance(address, Client)
    client = Client(address) if own else address  # type: ignore[no-untyped-call]
    try:
        runs = units(cases, options.replicas)
        futures = [
            client.submit(
                run_case,
                unit,
                criteria,
                log_of(log, i, unit),
                key=f"jitter-{i}-{unit.key}",
                pure=False,
            )
            for i, unit in runs
        ]
        index = {f.key: j for j, f in enumerate(futures)}
        # Each future puts itself here when it finishes (from a client thread): a get with a
        # timeout, because a signal handler only sets the stop flag, and a plain wait for the
        # next result would keep the stopped parent waiting for a worker.
        finished: queue.SimpleQueue[Any] = queue.SimpleQueue()
        for f in futures:
            f.add_done_callback(finished.put)
        rows: list[Row | None] = [None] * len(cases)
        saver = SaveThrottle(options.on_row, rows)
        gather = Gather(options.replicas)
        taken: set[str] = set()  # the keys of the futures whose result is in
        done = 0
        try:
            while len(taken) < len(futures) and not options.stopped:
                try:
                    future = finished.get(timeout=STOP_POLL_S)
                except queue.Empty:
                    saver.idle()
                    continue
                i, unit = runs[index[future.key]]
                row = gather.add(i, unit, future.result())
                # Released once taken: a result the cluster still held would be recomputed,
                # for nothing, if the worker holding it were lost before the campaign ends.
                future.release()
                taken.add(future.key)
                if row is None:
                    continue  # more replicas of the case to come
                rows[i] = row
                done += 1
                saver.finished()
                if options.progress is not None:
                    options.progress(done, len(cases))
        except Exception as exc:
            raise CampaignError(_message(exc), [r for r in rows if r is not None]) from exc
        finally:
            unfinished = [f for f in futures if f.key not in taken]
            if unfinished:
                client.cancel(unfinished)
            saver.flush()
        return [r for r in rows if r is not None]
    finally:
        if own:
            client.close()
