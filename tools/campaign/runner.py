"""Running many cases: in this process, on local worker processes, or on a Dask cluster.

A case carries its own seed and a run depends on nothing else, so the three ways give the same
rows in the same (case) order. Dask (``distributed``, the ``cluster`` extra) is imported only
when an address is given.

Local workers drop the command line's signal handling as they start (:func:`worker_pool`; a
forked worker holds the parent's handlers only until its pool initializer has run): the parent
alone decides when a campaign stops, and ``Pool.terminate`` can always end a worker. So a stop
signal sent to the whole process group (Ctrl-C, a closed terminal's SIGHUP, Ctrl-\\) ends a
campaign exactly as one sent to the parent alone. A stop request ends a campaign run here or
on Dask alike, with the rows of the finished cases. A local worker that dies costs no case
(:data:`MAX_POOL_RESTARTS`): its case and the others not finished run again on a new pool.
A campaign's caller can save the finished rows as they come (``on_row``, :class:`SaveThrottle`),
so that a campaign killed outright (SIGKILL, the OOM killer, a power cut) leaves them. An
exception in a case (here, on the workers, on Dask, or in :func:`tools.campaign.bus.run_bus`)
ends the campaign with :class:`CampaignError`, which carries the rows of the cases that
finished (given to ``on_row`` first) and names the case: the caller saves and reports them as
the campaign's end, not as a campaign still running.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.pool
import os
import queue
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from tools.campaign.attacks import AttackCase, run_attack_case
from tools.campaign.cases import Case, case_log_path, run_sim
from tools.campaign.criteria import Criteria, evaluate
from tools.campaign.records import AttackRow, JitterRow
from tools.campaign.save_throttle import OnRow, SaveThrottle
from vbus.cli_common import STOP_SIGNALS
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


def run_case(case: AnyCase, criteria: Criteria, log_path: str | None = None) -> Row:
    """Run one case in simulated time and evaluate it (a picklable top-level function);
    ``log_path``: also write its frames there (format by suffix). An attack case is run and
    judged by :mod:`tools.campaign.attacks`.

    Raises
    ------
    CaseError
        The case raised: the message names it (the exception crosses a worker's pickling
        with its message alone).
    """
    try:
        if isinstance(case, AttackCase):
            return run_attack_case(case, criteria, log_path)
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


def log_of(log: str | None, index: int, case: AnyCase) -> str | None:
    """Case ``index``'s log path of the template ``log`` (None: no log)."""
    return None if log is None else case_log_path(log, index, case)


#: In a pool worker: the shared array in which a worker writes its pid at the index of the job
#: it starts (:func:`worker_pool`), so that the parent knows which case a dead worker took.
_running: Any = None


def _indexed(item: tuple[int, AnyCase, Criteria, str | None]) -> tuple[int, Row]:
    i, case, criteria, log = item
    if _running is not None:
        _running[i] = os.getpid()
    return i, run_case(case, criteria, log_of(log, i, case))


def _init_worker(running: Any) -> None:
    """Pool initializer: :func:`_default_signals_in_worker`, and the array of who runs what."""
    global _running
    _default_signals_in_worker()
    _running = running


def _default_signals_in_worker() -> None:
    """Pool initializer: a forked worker would inherit the parent's handlers, and
    :func:`vbus.cli_common.run_cli`'s only sets a stop flag on the first SIGTERM, so the one
    SIGTERM of ``Pool.terminate`` left a worker blocked on the task queue's lock alive and the
    parent waiting for it forever. SIGTERM kills a worker again (``Pool.terminate`` relies on
    it). The other stop signals (:data:`vbus.cli_common.STOP_SIGNALS`: SIGINT, SIGHUP,
    SIGQUIT) are ignored: they reach the whole process group (Ctrl-C, a closed terminal,
    Ctrl-\\), the parent alone handles them and ends the pool in order. A worker they killed
    could hold a lock of the pool's queues, on which the parent's ``Pool.terminate`` then
    waits forever."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    for signum in STOP_SIGNALS:
        if signum != signal.SIGTERM:
            signal.signal(signum, signal.SIG_IGN)
    # Blocked since the fork (worker_pool): one that came in between is now discarded if
    # ignored, or ends the worker if it was Pool.terminate's SIGTERM.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def _context() -> Any:
    """The workers' start method: fork; spawn on macOS, where fork is unsafe."""
    return multiprocessing.get_context("spawn" if sys.platform == "darwin" else "fork")


def worker_pool(workers: int, running: Any = None) -> multiprocessing.pool.Pool:
    """A pool of ``workers`` processes with the default SIGTERM and the other stop signals
    ignored (:func:`_default_signals_in_worker`).

    ``running``: a shared integer array (``RawArray("q", jobs)`` of :func:`_context`) in which
    each worker writes its pid at the index of every job of :func:`_indexed` it starts."""
    # A worker is forked with the parent's handlers and runs them until its initializer has
    # replaced them: a group signal in that window would run the parent's handler in the
    # worker (SIGINT: a KeyboardInterrupt traceback, or a dead worker). So the stop signals
    # are blocked while the pool is made: its workers start with them blocked (the initializer
    # unblocks them), and so do the pool's own threads, which fork every later worker; the
    # parent's main thread gets a signal that came meanwhile once they are unblocked again.
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        pool: multiprocessing.pool.Pool = _context().Pool(
            workers, initializer=_init_worker, initargs=(running,)
        )
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
    return pool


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
    all of them before this returns or raises :class:`WorkerLostError` or
    :class:`CampaignError` (a case raised).
    """
    rows: list[Row | None] = [None] * len(cases)
    saver = SaveThrottle(on_row, rows)
    try:
        if workers <= 1 or len(cases) <= 1:
            for i, case in enumerate(cases):
                if stop is not None and stop.requested:
                    break
                rows[i] = run_case(case, criteria, log_of(log, i, case))
                saver.finished()
                if progress is not None:
                    progress(i + 1, len(cases))
            saver.flush()
            return [r for r in rows if r is not None]
        return _run_pools(cases, criteria, workers, progress, log, stop, rows, saver)
    except CampaignError:
        raise
    except Exception as exc:
        raise _ended_by(exc, rows, saver) from exc


def _run_pools(
    cases: Sequence[AnyCase],
    criteria: Criteria,
    workers: int,
    progress: Progress | None,
    log: str | None,
    stop: Stop | None,
    rows: list[Row | None],
    saver: SaveThrottle,
) -> list[Row]:
    """:func:`run_local` on ``workers`` processes, a new pool whenever a worker dies."""
    jobs = [(i, c, criteria, log) for i, c in enumerate(cases)]
    blamed: dict[int, int] = {}  # job index -> workers that died running it
    given_up: dict[int, str] = {}  # job index -> how its last worker died
    deaths = 0
    while not (stop is not None and stop.requested):
        pending = [job for job in jobs if rows[job[0]] is None and job[0] not in given_up]
        if not pending:
            break
        death = _pool_round(pending, workers, rows, progress, stop, saver)
        if death is None:
            break
        deaths += 1
        for i, how in death.items():
            blamed[i] = blamed.get(i, 0) + 1
            if blamed[i] > MAX_POOL_RESTARTS:
                given_up[i] = how
        if deaths > (MAX_POOL_RESTARTS + 1) * len(jobs):  # workers dying idle, again and again
            given_up.update({job[0]: "workers kept dying" for job in pending})
    finished = [r for r in rows if r is not None]
    saver.flush()
    if given_up:
        lost = "; ".join(f"case {cases[i].key} ({how})" for i, how in sorted(given_up.items()))
        raise WorkerLostError(
            f"{len(given_up)} case(s) lost, each worker running them died "
            f"{MAX_POOL_RESTARTS + 1} times: {lost}: {len(finished)} of {len(cases)} cases "
            "finished",
            finished,
        )
    return finished


#: A local worker that dies (killed: the OOM killer, a stray ``kill``) takes the case it was
#: running with it, and ``multiprocessing.Pool`` never says so: its result never comes (and a
#: worker killed while waiting for a job holds the job queue's lock for ever). The pool is
#: then ended and the cases not finished run again on a new one (a case is a pure function of
#: itself: the rows do not change). A case whose worker died this many times more is given up,
#: the others run on, and the campaign ends with :class:`WorkerLostError`, not a loop.
MAX_POOL_RESTARTS = 2


class WorkerLostError(CampaignError):
    """Cases whose workers died more than :data:`MAX_POOL_RESTARTS` times were given up;
    ``rows``: the rows of the cases that finished, in case order."""


def _pool_round(
    jobs: Sequence[tuple[int, AnyCase, Criteria, str | None]],
    workers: int,
    rows: list[Row | None],
    progress: Progress | None,
    stop: Stop | None,
    saver: SaveThrottle,
) -> dict[int, str] | None:
    """Run ``jobs`` on a new pool, filling ``rows`` (and telling ``saver``). None: every job
    done, or a stop. Else a
    worker died and the pool was ended: the jobs the dead workers were running (index -> how
    the worker died; empty if it died between jobs)."""
    running = _context().RawArray("q", len(rows))
    with worker_pool(min(workers, len(jobs)), running) as pool:  # leaving it ends the workers
        # The pool's workers are this process's only children; a replacement of a dead one
        # is watched from the next poll on.
        watched = set(multiprocessing.active_children())
        # chunksize 1: with more, imap_unordered returns a plain generator, without the
        # next(timeout) polled below (a case's work dwarfs the per-task overhead anyway).
        results = pool.imap_unordered(_indexed, jobs, chunksize=1)
        done = 0
        while done < len(jobs) and not (stop is not None and stop.requested):
            try:
                # A timeout, because a signal handler only sets the flag: a plain next() would
                # keep the stopped parent waiting for a worker's next result.
                i, row = results.next(timeout=STOP_POLL_S)
            except multiprocessing.TimeoutError:
                saver.idle()
                dead = {p.pid: _exit_text(p.exitcode) for p in watched if p.exitcode is not None}
                if dead:
                    return {
                        job[0]: f"pid {running[job[0]]} {dead[running[job[0]]]}"
                        for job in jobs
                        if rows[job[0]] is None and running[job[0]] in dead
                    }
                watched.update(multiprocessing.active_children())
                continue
            rows[i] = row
            done += 1
            saver.finished()
            if progress is not None:
                progress(sum(r is not None for r in rows), len(rows))
    return None


def _exit_text(exitcode: int | None) -> str:
    """How a process ended, from its ``exitcode`` (negative: the signal that killed it)."""
    if exitcode is not None and exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exited with {exitcode}"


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
    CampaignError
        A case raised (on its worker), or the cluster failed while the cases ran.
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
                log_of(log, i, case),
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
        except Exception as exc:
            raise CampaignError(_message(exc), [r for r in rows if r is not None]) from exc
        finally:
            unfinished = [f for f in futures if rows[index[f.key]] is None]
            if unfinished:
                client.cancel(unfinished)
            saver.flush()
        return [r for r in rows if r is not None]
    finally:
        if own:
            client.close()
