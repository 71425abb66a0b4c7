"""Local worker processes that no worker's death can hang (:class:`WorkerPool`).

Each worker has a pipe of its own and runs one job at a time: the parent sends it a job when
it is idle, and waits on every busy worker's pipe and on every worker's sentinel (its end of
a pipe that the kernel closes when the process ends) at once. No lock, semaphore or queue is
shared between the parent and its workers, so a worker killed at any moment (SIGKILL, the
OOM killer, mid-job, idle, between fork and setup, half way through sending a result) holds
nothing the parent or another worker waits for: its sentinel says it is gone, its job runs
again on a new worker, and the workers are ended by SIGKILL, which nothing blocks.
(``multiprocessing.Pool`` shares a task queue whose lock an idle worker holds while it waits
for a task: a worker killed then takes the lock with it, no worker gets a task again, and
``Pool.terminate``, which takes that lock to drain the queue, waits for ever.)

A worker leaves to the parent the stop signals the parent handles (or ignores) when the
worker starts (:func:`_default_signals_in_worker`): a parent that handles them decides alone
when a campaign stops, so a signal to the whole process group (Ctrl-C, a closed terminal's
SIGHUP, Ctrl-\\) ends a campaign as one to the parent does. A stop signal the parent leaves at
its default action keeps it in the workers too: the closed terminal that kills the parent
kills its workers, rather than leave them running orphaned. SIGTERM always kills a worker. A
worker whose parent died otherwise sees its pipe end once its current job is done, and ends.
"""

from __future__ import annotations

import collections
import multiprocessing
import multiprocessing.connection
import pickle
import signal
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.reduction import ForkingPickler
from typing import Any, Generic, TypeVar

from vbus.cli_common import STOP_SIGNALS

Item = TypeVar("Item")
Result = TypeVar("Result")

MAX_RERUNS = 2
"""A job whose worker died (killed: the OOM killer, a stray ``kill``) runs again on a new
worker, this many times at most (a job of a campaign is a pure function of itself: the result
does not change); at the next death it is given up (:attr:`WorkerPool.lost`), not retried in
a loop."""


class WorkerError(RuntimeError):
    """The traceback, in its worker, of the exception a job raised (the ``__cause__`` of the
    exception :meth:`WorkerPool.results` raises again in the parent)."""


def _init_worker(ignored: Sequence[int]) -> None:
    """What a worker does first: :func:`_default_signals_in_worker` (a separate name, so that
    a test can put something before it)."""
    _default_signals_in_worker(ignored)


def _parents_stop_signals() -> tuple[int, ...]:
    """The stop signals (:data:`vbus.cli_common.STOP_SIGNALS` but SIGTERM) that the parent
    handles or ignores, now: a Python handler (:func:`vbus.cli_common.run_cli`'s, or
    Python's own SIGINT one, which raises ``KeyboardInterrupt`` and so leaves the pool and
    ends its workers) or ``SIG_IGN``. A worker ignores these (:func:`_default_signals_in_worker`)
    and keeps the default action of the others: a signal that would kill the parent kills
    its workers too, rather than leave them running orphaned."""
    return tuple(
        signum
        for signum in STOP_SIGNALS
        if signum != signal.SIGTERM
        and (callable(signal.getsignal(signum)) or signal.getsignal(signum) == signal.SIG_IGN)
    )


def _default_signals_in_worker(ignored: Sequence[int]) -> None:
    """A forked worker would inherit the parent's handlers (:func:`vbus.cli_common.run_cli`'s
    only set a stop flag), so SIGTERM gets its default action back: a worker dies of it, as of
    a ``timeout``'s SIGTERM to the whole group. Of the other stop signals
    (:data:`vbus.cli_common.STOP_SIGNALS`: SIGINT, SIGHUP, SIGQUIT), which reach the whole
    process group (Ctrl-C, a closed terminal, Ctrl-\\), those the parent handled or ignored
    when the worker started (``ignored``: :func:`_parents_stop_signals`) are ignored, the
    parent alone handling them and ending the workers in order; the others keep their default
    action, which ends the worker as it ends the parent."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    for signum in STOP_SIGNALS:
        if signum != signal.SIGTERM:
            signal.signal(signum, signal.SIG_IGN if signum in ignored else signal.SIG_DFL)
    # Blocked since the fork (WorkerPool._start): one that came in between is now discarded
    # if ignored, or ends the worker if its action is the default.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


def _context() -> Any:
    """The workers' start method: fork; spawn on macOS, where fork is unsafe."""
    return multiprocessing.get_context("spawn" if sys.platform == "darwin" else "fork")


def _serve(
    conn: multiprocessing.connection.Connection,
    inherited: Sequence[Any],
    ignored: Sequence[int],
) -> None:
    """A worker's life: run the jobs ``(function, item)`` that come on ``conn``, one at a
    time, and send back ``(True, result)`` or ``(False, exception, traceback text)``.
    ``inherited``: the parent's ends of the workers' pipes, copies of which a forked worker
    holds (closed, so that a worker sees the end of the parent, the only other holder).
    ``ignored``: the stop signals the worker ignores (:func:`_default_signals_in_worker`)."""
    for parent_end in inherited:
        parent_end.close()
    _init_worker(ignored)
    while True:
        try:
            function, item = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        try:
            reply: tuple[Any, ...] = (True, function(item))
        except Exception as exc:
            reply = (False, exc, traceback.format_exc())
        try:
            conn.send_bytes(_readable(reply))  # pickled whole before a byte is written
        except (EOFError, OSError):
            return


def _readable(reply: tuple[Any, ...]) -> bytes:
    """``reply`` pickled, once it is known to unpickle too (the parent reads it so): an object
    can pickle and yet not unpickle, as an exception whose ``__init__`` needs more arguments
    than its ``args`` hold, which the parent's ``recv`` would meet as a bare ``TypeError``
    with no word of the job. What does not go both ways is replaced by a ``RuntimeError``
    saying what it was, with the job's traceback if it raised, else the pickling one."""
    try:
        data = bytes(ForkingPickler.dumps(reply))
        pickle.loads(data)
    except Exception as exc:
        if reply[0]:
            error: Exception = RuntimeError(f"a job's result did not pickle and unpickle: {exc!r}")
            text = traceback.format_exc()
        else:
            job_exc = reply[1]
            error = RuntimeError(
                f"{type(job_exc).__name__}: {job_exc} (it did not pickle and unpickle: {exc!r})"
            )
            text = reply[2]
        data = bytes(ForkingPickler.dumps((False, error, text)))
    return data


@dataclass
class _Worker:
    process: Any  # multiprocessing's Process of _context()
    conn: multiprocessing.connection.Connection  # the parent's end of its pipe
    job: int | None = None  # the index of the item it runs; None: idle


class _Deaths:
    """The workers that died during one :meth:`WorkerPool.results`, and what that costs."""

    def __init__(self, items: int) -> None:
        self._items = items
        self._of_item: dict[int, int] = {}  # item index -> workers that died running it
        self._total = 0

    def count(
        self, job: int | None, how: str, pending: collections.deque[int], lost: dict[int, str]
    ) -> None:
        """A worker died (``how``) running item ``job`` (None: idle): the item runs again
        (first in ``pending``) or, its worker having died more than :data:`MAX_RERUNS`
        times, is given up (into ``lost``); so are all pending items once workers have died
        more often than all items could cost, dying idle again and again."""
        self._total += 1
        if job is not None:
            self._of_item[job] = self._of_item.get(job, 0) + 1
            if self._of_item[job] > MAX_RERUNS:
                lost[job] = how
            else:
                pending.appendleft(job)
        if self._total > (MAX_RERUNS + 1) * self._items:
            lost.update(dict.fromkeys(pending, "workers kept dying"))
            pending.clear()


def _exit_text(exitcode: int | None) -> str:
    """How a process ended, from its ``exitcode`` (negative: the signal that killed it)."""
    if exitcode is not None and exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exited with {exitcode}"


class WorkerPool(Generic[Item, Result]):
    """Up to ``workers`` local processes running ``function`` on items, one at a time each
    (module docstring). A context manager: leaving it ends the workers (:meth:`close`).

    ``function`` and the items are pickled to the workers (a top-level function); the
    workers start when :meth:`results` needs them and are replaced when they die.
    """

    def __init__(self, function: Callable[[Item], Result], workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self._function, self._size = function, workers
        self._ctx = _context()
        self._workers: list[_Worker] = []
        self.lost: dict[int, str] = {}
        """Items given up (index -> how their last worker died): their worker died more
        than :data:`MAX_RERUNS` times, or workers kept dying idle."""

    def __enter__(self) -> WorkerPool[Item, Result]:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def results(
        self,
        items: Sequence[Item],
        stopped: Callable[[], bool] = lambda: False,
        waited: Callable[[], None] = lambda: None,
        poll_s: float = 0.2,
    ) -> Iterator[tuple[int, Result]]:
        """``(index, function(items[index]))`` as each finishes (in any order), until every
        item is done or given up (:attr:`lost`), or ``stopped()`` is true: it is asked before
        each result is taken and at least every ``poll_s`` while the workers compute (a
        ``poll_s`` without a result also calls ``waited()``). An exception a job raised is
        raised again here (its ``__cause__``: a :class:`WorkerError` with the worker's
        traceback). Leaving the pool ends the workers of the items not finished."""
        pending = collections.deque(range(len(items)))
        deaths = _Deaths(len(items))
        while not stopped():
            busy = sum(w.job is not None for w in self._workers)
            if not pending and not busy:
                return
            for _ in range(min(self._size, busy + len(pending)) - len(self._workers)):
                self._start()
            self._hand_out(items, pending)
            ready = set(
                multiprocessing.connection.wait(
                    [w.conn for w in self._workers if w.job is not None]
                    + [w.process.sentinel for w in self._workers],
                    timeout=poll_s,
                )
            )
            if not ready:
                waited()
            for worker in list(self._workers):
                if stopped():
                    return
                job = worker.job
                reply = self._reply(worker) if job is not None and worker.conn in ready else None
                if job is not None and reply is not None:
                    worker.job = None
                    if not reply[0]:
                        raise reply[1] from WorkerError(reply[2])
                    yield job, reply[1]
                elif worker.conn in ready or worker.process.sentinel in ready:
                    deaths.count(worker.job, self._bury(worker), pending, self.lost)

    def close(self) -> None:
        """End every worker (SIGKILL: a stop signal blocked or ignored cannot keep one alive,
        and a worker holds nothing a kill leaves half done) and wait for each to be gone."""
        for worker in self._workers:
            worker.process.kill()
        for worker in self._workers:
            worker.process.join()
            worker.process.close()
            worker.conn.close()
        self._workers.clear()

    def _hand_out(self, items: Sequence[Item], pending: collections.deque[int]) -> None:
        """Send each idle worker the next pending item."""
        for worker in self._workers:
            if worker.job is None and pending:
                try:
                    worker.conn.send((self._function, items[pending[0]]))
                except OSError:
                    continue  # it died idle: its sentinel is ready
                worker.job = pending.popleft()

    @staticmethod
    def _reply(worker: _Worker) -> Any:
        """A busy worker's reply, now that its pipe is readable; None: it died before its
        reply was whole (its pipe ended). A reply that does not unpickle (the worker checks
        that it does: :func:`_readable`; this is the last guard) is a :class:`WorkerError`
        naming the job, not whatever unpickling raised."""
        try:
            return worker.conn.recv()
        except (EOFError, OSError):
            return None
        except Exception as exc:
            raise WorkerError(
                f"the reply of job {worker.job} (pid {worker.process.pid}) could not be read: "
                f"{type(exc).__name__}: {exc}"
            ) from exc

    def _start(self) -> None:
        """Start one worker."""
        parent_end, child_end = self._ctx.Pipe()
        # A forked worker holds copies of the parent's ends of every pipe (its own included);
        # a spawned one holds none.
        fork = self._ctx.get_start_method() == "fork"
        inherited = [parent_end, *(w.conn for w in self._workers)] if fork else []
        process = self._ctx.Process(
            target=_serve, args=(child_end, inherited, _parents_stop_signals()), daemon=True
        )
        # A worker is forked with the parent's handlers and runs them until
        # _default_signals_in_worker has replaced them: a group signal in that window would
        # run the parent's handler in the worker (SIGINT: a KeyboardInterrupt traceback, or a
        # dead worker). So the stop signals are blocked while it forks (the worker unblocks
        # them); the parent gets one that came meanwhile once they are unblocked again.
        # It is one of the pool's workers before the mask is restored: a signal delivered
        # then (a KeyboardInterrupt) leaves it where close() kills it and closes its pipe.
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            try:
                process.start()
            except BaseException:
                parent_end.close()
                raise
            finally:
                child_end.close()  # the worker's alone: its death closes the pipe
            self._workers.append(_Worker(process, parent_end))
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)

    def _bury(self, worker: _Worker) -> str:
        """A worker that died (its sentinel is ready, or its pipe ended, which it closes only
        by dying): reaped and dropped; how it died."""
        worker.process.join(timeout=1.0)
        if worker.process.exitcode is None:  # its pipe ended first: it is on its way out
            worker.process.kill()
            worker.process.join()
        how = f"pid {worker.process.pid} {_exit_text(worker.process.exitcode)}"
        worker.process.close()  # its sentinel
        worker.conn.close()
        self._workers.remove(worker)
        return how
