"""The study's runs: every spec through its run function, in a pool of workers or in turn,
with progress, a stop request and the runs a dying worker loses (:func:`run_all`), and what
ends them before the last (:class:`StudyCutShortError`: the finished runs and the others)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol, TypeVar

from tools.common.presets import TimingSpec
from tools.common.progress import Progress
from tools.common.stop import Stop
from tools.common.worker_pool import WorkerPool
from tools.study.rows import execute
from vbus.cli_common import StopRequest
from vbus.errors import one_line

Result = TypeVar("Result")


class _Spec(Protocol):
    """What the runner reads of a run: a :class:`tools.common.stop.RunSpec` or what stands
    for one (:class:`tools.study.car.Replica`)."""

    @property
    def key(self) -> str: ...

    @property
    def stop(self) -> Stop: ...

    @property
    def timing(self) -> TimingSpec: ...


Spec = TypeVar("Spec", bound=_Spec)


def run_all(
    specs: Sequence[Spec],
    seed: int,
    out: Path,
    workers: int,
    *,
    run: Callable[[Spec, int, Path], Result] = execute,  # type: ignore[assignment]
    what: str = "runs",
    stop: StopRequest | None = None,
) -> list[Result]:
    """Run every spec through ``run`` (in a pool when ``workers`` > 1), in spec order, with a
    progress bar counting ``what``. Once ``stop`` is requested no run starts and the pool's
    workers are ended (within its poll, 0.2 s): :class:`StudyStoppedError`."""
    jobs = [(run, spec, seed, str(out)) for spec in specs]
    rows: list[Result | None] = [None for _ in jobs]
    progress = Progress(what, "brake-study: ")
    progress(0, len(jobs))

    def stopped() -> bool:
        return stop is not None and stop.requested

    try:
        if workers <= 1:
            for i, job in enumerate(jobs):
                if stopped():
                    raise StudyStoppedError(stop, f"{i} of {len(jobs)} {what}")
                rows[i] = _job(job)
                progress(i + 1, len(jobs))
            return [r for r in rows if r is not None]
        # Longest runs (icy, simulated bus) first keep both cores busy to the end.
        order = sorted(range(len(jobs)), key=lambda i: -_cost(specs[i]))
        with WorkerPool[_Job[Result], Result](_job, workers) as pool:  # leaving it ends them
            for done, (k, row) in enumerate(
                pool.results([jobs[i] for i in order], stopped=stopped), start=1
            ):
                rows[order[k]] = row
                progress(done, len(jobs))
        if stopped():
            finished = sum(r is not None for r in rows)
            raise StudyStoppedError(stop, f"{finished} of {len(jobs)} {what}")
        if pool.lost:
            lost = "; ".join(
                f"{specs[order[k]].key} ({how})" for k, how in sorted(pool.lost.items())
            )
            raise RunsLostError(f"{len(pool.lost)} of {len(jobs)} {what} lost: {lost}")
        return [r for r in rows if r is not None]
    except StudyCutShortError as exc:
        exc.finished = [r for r in rows if r is not None]
        exc.not_run = [spec.key for spec, r in zip(specs, rows, strict=True) if r is None]
        raise


class StudyCutShortError(Exception):
    """What ended :func:`run_all` before its last run. ``finished``: the results of the runs
    that finished, in spec order; ``not_run``: the keys of the others (both set by
    :func:`run_all` as it raises). ``written``: what :func:`study` wrote of them (the partial
    results.json and report.md), for the line that reports it."""

    finished: Sequence[Any] = ()
    not_run: Sequence[str] = ()
    written: str = ""


class RunsLostError(StudyCutShortError, RuntimeError):
    """Runs whose worker died more than :data:`tools.common.worker_pool.MAX_RERUNS` times."""


class StudyStoppedError(StudyCutShortError):
    """A stop signal (:class:`vbus.cli_common.StopRequest`) ended the study before its last
    run; the message says which and how far it got. :func:`study` writes the finished runs as
    a partial results.json (:func:`write_partial`)."""

    def __init__(self, stop: StopRequest | None, progress: str) -> None:
        name = stop.signal_name if stop is not None else None
        #: the signal's name, 'request' for a stop asked for by code (results' stopped_by)
        self.stop_name = name or "request"
        #: The study's exit code: 128 + the signal (``vbus.cli_common.interrupted_exit_code``),
        #: 1 for a stop asked for by code.
        self.exit_code = (None if stop is None else stop.interrupted_exit_code) or 1
        super().__init__(f"stopped by {name or 'request'} after {progress}")


def _cost(spec: _Spec) -> float:
    road = 4.0 if spec.stop.road == "icy" else 1.5 if spec.stop.road == "dry-ice" else 1.0
    bus = 3.0 + 0.01 / max(spec.timing.period_s, 1e-3) if spec.timing.on_bus else 1.0
    return road * bus


_Job = tuple[Callable[[Any, int, Path], Result], Any, int, str]
"""A run for a worker: what runs it, its spec, the seed and the output folder."""


def _job(job: _Job[Result]) -> Result:
    """Run one job; an exception in it becomes a :class:`RunError` that names the run (one
    message, so that it crosses a worker's pickling whole)."""
    run, spec, seed, out = job
    try:
        return run(spec, seed, Path(out))
    except Exception as exc:
        raise RunError(f"run {spec.key}: {one_line(exc)}") from exc


class RunError(StudyCutShortError, RuntimeError):
    """A run of the study raised; the message is ``run <key>: <its one line>``."""
