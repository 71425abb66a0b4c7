"""brake-study's worker pool: a worker that dies costs no run and hangs nothing.

``run_all`` runs the study's runs on :class:`tools.common.worker_pool.WorkerPool`. On
``multiprocessing.Pool`` a killed worker's result never came: ``imap_unordered`` waited for it
for ever, and the study with it.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from tools.common.worker_pool import MAX_RERUNS
from tools.study import matrix
from tools.study.runner import RunError, RunsLostError, run_all


def _specs() -> list[matrix.RunSpec]:
    return matrix.build_matrix(matrix.QUICK_CONFIG)[:3]


def _killed_once(spec: matrix.RunSpec, seed: int, out: Path) -> tuple[str, int]:
    """A run whose first attempt for the second spec SIGKILLs its worker (a marker file in
    ``out`` remembers the attempt across processes)."""
    marker = out / f"tried-{spec.key}"
    if spec.key == _specs()[1].key and not marker.exists():
        marker.write_text("")
        os.kill(os.getpid(), signal.SIGKILL)
    return spec.key, seed


def _always_killed(spec: matrix.RunSpec, seed: int, out: Path) -> tuple[str, int]:
    if spec.key == _specs()[1].key:
        with (out / "attempts").open("a") as attempts:
            attempts.write("x")
        os.kill(os.getpid(), signal.SIGKILL)
    return spec.key, seed


def test_a_killed_worker_costs_no_run(tmp_path: Path) -> None:
    specs = _specs()
    rows = run_all(specs, 7, tmp_path, 2, run=_killed_once)
    assert rows == [(s.key, 7) for s in specs]  # every run, in spec order
    assert (tmp_path / f"tried-{specs[1].key}").exists()  # the worker did die once


def test_a_run_that_kills_every_worker_is_given_up_with_an_error(tmp_path: Path) -> None:
    specs = _specs()
    with pytest.raises(RunsLostError, match=rf"1 of 3 runs lost: {specs[1].key} \("):
        run_all(specs, 7, tmp_path, 2, run=_always_killed)
    assert (tmp_path / "attempts").read_text() == "x" * (MAX_RERUNS + 1)


def _raises(spec: matrix.RunSpec, seed: int, out: Path) -> tuple[str, int]:
    if spec.key == _specs()[2].key:
        raise ZeroDivisionError("division by zero")
    return spec.key, seed


@pytest.mark.parametrize("workers", [1, 2])
def test_a_run_that_raises_is_one_error_naming_the_run(tmp_path: Path, workers: int) -> None:
    """In this process and on the workers alike (a worker's exception crosses pickling as
    its message): what ran, and why, in one line for the CLI's ``error:``."""
    key = _specs()[2].key
    with pytest.raises(RunError, match=rf"^run {key}: division by zero$"):
        run_all(_specs(), 7, tmp_path, workers, run=_raises)
