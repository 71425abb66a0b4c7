"""The local worker pool itself: results by index, a job's exception, a reply that does not
pickle, a worker that dies (the campaign-level kills are in tests/tools/jitter)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tools.common.worker_pool import MAX_RERUNS, WorkerError, WorkerPool


def _square(x: int) -> int:
    return x * x


def _fails(x: int) -> int:
    if x == 2:
        raise ValueError(f"bad item {x}")
    return x


def _lock(_x: int) -> threading.Lock:
    return threading.Lock()  # does not pickle


class _NeedsTwoArgumentsError(Exception):
    """Pickles (its ``args``: one message) but does not unpickle: its constructor wants two,
    whether the unpickler calls the class (pickle's default) or ``__new__`` alone (tblib's
    exception pickling does, which importing Dask distributed installs for every exception
    class defined by then: the suite imports it in the Dask test)."""

    def __new__(cls, what: str, why: str) -> _NeedsTwoArgumentsError:
        return super().__new__(cls, f"{what}: {why}")

    def __init__(self, what: str, why: str) -> None:
        super().__init__(f"{what}: {why}")


def _raises_needing_two_arguments(x: int) -> int:
    if x == 1:
        raise _NeedsTwoArgumentsError("case 1", "bad road")
    return x


_PARENT_PID = os.getpid()


class _UnreadableInTheParent:
    """Pickles and unpickles in a worker, but its unpickling raises in the parent: a reply
    only the parent's guard can catch."""

    def __setstate__(self, _state: object) -> None:
        if os.getpid() == _PARENT_PID:
            raise ValueError("cannot be read here")

    def __getstate__(self) -> object:
        return {"any": 1}


def _unreadable(_x: int) -> _UnreadableInTheParent:
    return _UnreadableInTheParent()


def _dies_on_three(x: int) -> int:
    if x == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    return x


def _dies_once_on_one(path: str) -> tuple[str, int]:
    """Killed the first time it runs item "1" (a flag file with its pid says it ran); the
    item's name and the pid of the worker that finished it."""
    flag = Path(path)
    if flag.name == "1" and not flag.exists():
        flag.write_text(str(os.getpid()), encoding="utf-8")
        os.kill(os.getpid(), signal.SIGKILL)
    return flag.name, os.getpid()


def _children() -> list[int]:
    pid = os.getpid()
    return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]


@pytest.mark.parametrize("workers", [1, 2, 5])
def test_every_item_comes_once_at_its_index(workers: int) -> None:
    items = list(range(9))
    with WorkerPool(_square, workers) as pool:
        got = list(pool.results(items))
    assert sorted(i for i, _ in got) == items
    assert dict(got) == {i: i * i for i in items}
    assert pool.lost == {}


def test_a_jobs_exception_is_raised_with_the_workers_traceback() -> None:
    with pytest.raises(ValueError, match="bad item 2") as caught, WorkerPool(_fails, 2) as pool:
        list(pool.results(range(5)))
    cause = caught.value.__cause__
    assert isinstance(cause, WorkerError) and "in _fails" in str(cause)


def test_a_reply_that_does_not_pickle_is_an_error_not_a_dead_worker() -> None:
    with pytest.raises(RuntimeError, match="did not pickle"), WorkerPool(_lock, 2) as pool:
        list(pool.results(range(2)))


def test_an_exception_that_does_not_unpickle_is_named_with_the_workers_traceback() -> None:
    # An exception the parent cannot unpickle still names its type, the job and the
    # worker's traceback (not a bare TypeError from the parent's recv).
    with (
        pytest.raises(RuntimeError, match="_NeedsTwoArgumentsError: case 1: bad road") as caught,
        WorkerPool(_raises_needing_two_arguments, 2) as pool,
    ):
        list(pool.results(range(3)))
    cause = caught.value.__cause__
    assert isinstance(cause, WorkerError) and "in _raises_needing_two_arguments" in str(cause)


def test_a_reply_the_parent_cannot_unpickle_is_a_worker_error_naming_the_job() -> None:
    with (
        pytest.raises(WorkerError, match=r"reply of job 0 .* ValueError: cannot be read") as caught,
        WorkerPool(_unreadable, 1) as pool,
    ):
        list(pool.results(range(1)))
    assert isinstance(caught.value.__cause__, ValueError)


def test_a_job_that_kills_every_worker_is_given_up_and_the_others_come() -> None:
    with WorkerPool(_dies_on_three, 2) as pool:
        got = dict(pool.results(range(6)))
    assert got == {i: i for i in range(6) if i != 3}
    assert list(pool.lost) == [3] and pool.lost[3].endswith("killed by SIGKILL")


def test_a_job_whose_worker_died_once_runs_again(tmp_path: Path) -> None:
    items = [str(tmp_path / str(i)) for i in range(4)]
    with WorkerPool(_dies_once_on_one, 2) as pool:
        got = dict(pool.results(items))
    assert {i: name for i, (name, _) in got.items()} == {i: str(i) for i in range(4)}
    assert pool.lost == {}
    # Item 1's first worker died (its flag names it), and another finished it: the test
    # fails if no worker died.
    assert MAX_RERUNS >= 1
    died = int(Path(items[1]).read_text(encoding="utf-8"))
    assert died != got[1][1]


@pytest.mark.skipif(
    not Path(f"/proc/{os.getpid()}/task/{os.getpid()}/children").exists(),
    reason="needs Linux's /proc/PID/task/TID/children",
)
def test_a_stop_ends_the_iteration_and_leaving_the_pool_ends_its_workers() -> None:
    before = set(_children())
    taken: list[int] = []
    with WorkerPool(_square, 2) as pool:
        for i, _ in pool.results(range(50), stopped=lambda: len(taken) >= 3):
            taken.append(i)
        assert set(_children()) - before  # the workers are still there
    assert len(taken) == 3
    assert set(_children()) <= before  # gone, and reaped


def test_a_pool_needs_a_worker() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        WorkerPool(_square, 0)


def test_a_signal_at_the_end_of_a_start_leaves_the_worker_to_close(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A KeyboardInterrupt delivered as the mask is restored, after the fork, must not leave
    # the new worker out of the pool: close() still ends it and closes its pipe.
    real_sigmask = signal.pthread_sigmask

    def interrupted_on_restore(how: int, mask: object) -> object:
        old = real_sigmask(how, mask)  # type: ignore[arg-type]
        if how == signal.SIG_SETMASK and os.getpid() == _PARENT_PID:
            raise KeyboardInterrupt
        return old

    pool = WorkerPool(_square, 1)
    monkeypatch.setattr(signal, "pthread_sigmask", interrupted_on_restore)
    with pytest.raises(KeyboardInterrupt):
        pool._start()
    monkeypatch.undo()
    assert len(pool._workers) == 1
    worker = pool._workers[0]
    pid, conn = worker.process.pid, worker.conn
    pool.close()
    assert conn.closed
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # killed and reaped


@pytest.fixture
def default_stop_signals() -> Iterator[None]:
    """SIGHUP and SIGQUIT at their default action, as in a program that sets no handler
    (whatever the test runner was started with), SIGINT at Python's own handler."""
    names = ("SIGHUP", "SIGQUIT")
    saved = {name: signal.getsignal(getattr(signal, name)) for name in names}
    for name in names:
        signal.signal(getattr(signal, name), signal.SIG_DFL)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        for name, handler in saved.items():
            signal.signal(getattr(signal, name), handler)
        signal.signal(signal.SIGINT, before)


@pytest.mark.usefixtures("default_stop_signals")
def test_workers_keep_the_default_action_of_a_stop_signal_their_parent_does_not_handle() -> None:
    signums = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT]
    with WorkerPool(signal.getsignal, 2) as pool:
        handlers = dict(pool.results(signums))
    assert {signal.Signals(signums[i]).name: h for i, h in handlers.items()} == {
        "SIGINT": signal.SIG_IGN,  # Python's handler: a KeyboardInterrupt in the parent
        "SIGTERM": signal.SIG_DFL,
        "SIGHUP": signal.SIG_DFL,
        "SIGQUIT": signal.SIG_DFL,
    }


#: A program with no signal handlers of its own: a pool of two workers each writing its pid
#: into the directory argv[1] and then running a long job.
NO_HANDLERS = textwrap.dedent(
    """
    import os, signal, sys, time
    from pathlib import Path
    from tools.common.worker_pool import WorkerPool

    signal.signal(signal.SIGHUP, signal.SIG_DFL)  # as a terminal starts it, whatever we are

    def job(directory):
        Path(directory, str(os.getpid())).write_text("", encoding="utf-8")
        time.sleep(120)
        return os.getpid()

    with WorkerPool(job, 2) as pool:
        list(pool.results([sys.argv[1]] * 2))
    """
)


def _alive(pid: int) -> bool:
    """``pid`` runs (not gone, not a zombie waiting to be reaped)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux's /proc")
def test_a_closed_terminal_ends_the_workers_of_a_parent_without_handlers(tmp_path: Path) -> None:
    # A parent without a handler (brake-study) dies of SIGHUP: its workers must die with it,
    # not run on, orphaned, writing into its output.
    proc = subprocess.Popen(
        [sys.executable, "-c", NO_HANDLERS, str(tmp_path)],
        cwd=Path(__file__).resolve().parents[3],
        start_new_session=True,
    )
    pids: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while len(pids) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
            pids = [int(p.name) for p in tmp_path.iterdir()]
        assert len(pids) == 2, f"the workers did not start; rc {proc.poll()}"
        os.killpg(proc.pid, signal.SIGHUP)  # the terminal closed: to the whole group
        assert proc.wait(timeout=60) == -signal.SIGHUP
        deadline = time.monotonic() + 60
        while any(map(_alive, pids)) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not any(map(_alive, pids)), "a worker outlived its parent"
    finally:
        for pid in pids:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
