"""brake-jitter's local workers: signals belong to the parent, a stop ends the campaign, and
a worker that dies at any moment costs no case and hangs nothing.

The hangs this guards against: forked workers inherited :func:`vbus.cli_common.run_cli`'s
handler, which only sets a flag on the first SIGTERM, so ``Pool.terminate``'s one SIGTERM did
not end a worker waiting for the task queue's lock and the parent waited for it forever; and
a worker of ``multiprocessing.Pool`` killed while idle took that lock with it, so that no task
was taken again and ``Pool.terminate`` waited for the lock forever.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

import tools.common.worker_pool as worker_pool
from tools.campaign.cases import sample
from tools.campaign.criteria import Criteria
from tools.campaign.runner import CampaignOptions, run_local
from tools.common.stop import Stop
from tools.common.worker_pool import MAX_RERUNS, WorkerPool
from vbus.cli_common import STOP_SIGNALS, StopRequest, run_cli

ROOT = Path(__file__).resolve().parents[3]
# Generous, as only a hang should reach it (the runs below take seconds), and below pytest's
# own 120 s per test, so that the test reports the hang itself.
EXIT_TIMEOUT_S = 60
# Short stops: the pool tests are about the campaign's plumbing, not the braking.
SHORT = [Stop(road="dry", speed_kmh=20.0)]


def _handlers_in_a_worker() -> dict[str, object]:
    """What a pool worker started inside ``run_cli`` sees for each stop signal."""
    seen: dict[str, object] = {}

    def body(_stop: StopRequest) -> int:
        with WorkerPool(signal.getsignal, 2) as pool:
            # An inherited Python handler would not even come back (a closure does not pickle).
            handlers = dict(pool.results(STOP_SIGNALS))
        seen.update({signal.Signals(STOP_SIGNALS[i]).name: h for i, h in handlers.items()})
        return 0

    assert run_cli(body, prog="test") == 0
    return seen


def test_workers_die_on_sigterm_and_leave_the_other_stop_signals_to_the_parent() -> None:
    # SIGHUP and SIGQUIT were the parent's handler, inherited: a group SIGHUP (the terminal
    # closed) killed the workers by the default action while the parent stopped.
    assert _handlers_in_a_worker() == {
        "SIGINT": signal.SIG_IGN,
        "SIGTERM": signal.SIG_DFL,
        "SIGHUP": signal.SIG_IGN,
        "SIGQUIT": signal.SIG_IGN,
    }


_INIT_WORKER = worker_pool._init_worker


def _signal_before_the_initializer(ignored: Sequence[int]) -> None:
    """A worker's set-up that first gets a group's SIGINT: the window between a worker's fork
    and its own handlers."""
    os.kill(os.getpid(), signal.SIGINT)
    _INIT_WORKER(ignored)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_stop_signal_between_fork_and_initializer_leaves_the_worker_alive(
    workers: int, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    # A worker must not run the parent's inherited handler, which re-raises SIGINT as
    # Python's default (a KeyboardInterrupt traceback and a dead worker, every replacement
    # too): the worker lives and the task below runs.
    monkeypatch.setattr(worker_pool, "_init_worker", _signal_before_the_initializer)
    pids: list[int] = []
    lost: dict[int, str] = {}

    def body(_stop: StopRequest) -> int:
        with WorkerPool(_worker_pid, workers) as pool:
            pids.extend(pid for _, pid in pool.results(range(workers)))
        lost.update(pool.lost)
        return 0

    assert run_cli(body, prog="test") == 0
    assert len(pids) == workers and os.getpid() not in pids and not lost
    assert "KeyboardInterrupt" not in capfd.readouterr().err
    # The parent's own mask is as it was: the stop signals still reach its handlers.
    assert not set(STOP_SIGNALS) & signal.pthread_sigmask(signal.SIG_BLOCK, [])


def _worker_pid(_index: int) -> int:
    return os.getpid()


@pytest.mark.parametrize("workers", [1, 2])
def test_a_stop_request_returns_the_finished_rows_and_runs_no_more(workers: int) -> None:
    cases = sample(SHORT, 12, seed=3)
    stop = StopRequest()
    rows = run_local(
        cases,
        Criteria(),
        workers,
        CampaignOptions(progress=lambda done, total: stop.request(), stop=stop),
    )
    # The stop came with the first result: no further one was waited for or run here.
    assert len(rows) == 1
    keys = [c.key for c in cases]
    assert rows[0].case.key == keys[0] if workers == 1 else rows[0].case.key in keys


def _jitter(*argv: str) -> contextlib.AbstractContextManager[subprocess.Popen[str]]:
    """``brake-jitter`` in its own session (:func:`_in_own_session`)."""
    return _in_own_session([sys.executable, "-m", "tools.jitter.cli", *argv])


@contextlib.contextmanager
def _in_own_session(command: list[str]) -> Iterator[subprocess.Popen[str]]:
    """``command`` in its own session, so that a Ctrl-C can go to the whole group, workers
    included, and leftovers be looked for; whatever the test's outcome, the group is killed."""
    proc = subprocess.Popen(
        command,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # a hung run must not outlive its test
        proc.wait()
        for pipe in (proc.stdout, proc.stderr):
            if pipe is not None:
                pipe.close()


def _finish(proc: subprocess.Popen[str], what: str) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=EXIT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"brake-jitter did not exit {what}") from None


def _group_is_gone(pgid: int) -> bool:
    """No live process is left in group ``pgid`` (a zombie is none: an orphan waits for
    whichever process reaps orphans here)."""
    proc = Path("/proc")
    if not proc.is_dir():
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        return False
    for stat in proc.glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):
            # pid (comm) state ppid pgrp ...: comm may hold spaces, so split after its ")"
            state, _ppid, pgrp = stat.read_text().rpartition(")")[2].split()[:3]
            if int(pgrp) == pgid and state != "Z":
                return False
    return True


def test_a_two_worker_sample_exits_with_every_case(tmp_path: Path) -> None:
    with _jitter(
        "--sample", "8", "--seed", "7", "--workers", "2", "--roads", "dry", "--speeds", "20",
        "--out", str(tmp_path), "--no-figure",
    ) as proc:  # fmt: skip
        out, err = _finish(proc, "after its last case")
        assert _group_is_gone(proc.pid), "a worker outlived brake-jitter"
    assert proc.returncode in (0, 1) and out, err
    assert out.splitlines()[-1].endswith("/8 cases passed"), out
    assert "stopped" not in err
    doc = json.loads((tmp_path / "results.json").read_text())
    assert (doc["cases_requested"], doc["cases_run"], doc["stopped_by"]) == (8, 8, None)
    assert len(doc["cases"]) == 8


@pytest.mark.parametrize(
    ("signum", "to_group"),
    [
        (signal.SIGTERM, False),
        # `timeout`'s SIGTERM to the group: the workers die of it, the parent stops
        (signal.SIGTERM, True),
        (signal.SIGINT, True),
        (signal.SIGHUP, True),
        (signal.SIGQUIT, True),
    ],
)
def test_a_signal_while_workers_run_stops_the_campaign(
    signum: signal.Signals, to_group: bool, tmp_path: Path
) -> None:
    # Stops on icy roads take seconds of simulation each: 40 cases outlast the signal, sent as
    # soon as the first results are in (so the workers are mid-case).
    out_dir = tmp_path / "out"
    with _jitter(
        "--sample", "40", "--workers", "2", "--roads", "icy", "--speeds", "80",
        "--out", str(out_dir), "--no-figure",
    ) as proc:  # fmt: skip
        assert proc.stderr is not None
        for line in proc.stderr:
            if re.search(r"\d+/40 cases", line):
                break
        else:
            raise AssertionError(f"no progress line; rc {proc.wait()}")
        if to_group:
            # Ctrl-C, Ctrl-\, the terminal closed: the terminal signals the whole group
            os.killpg(proc.pid, signum)
        else:
            proc.send_signal(signum)  # `kill`: the parent alone
        out, err = _finish(proc, f"after {signum.name}")
        assert _group_is_gone(proc.pid), "a worker outlived brake-jitter"  # ended, not orphaned
    stopped = re.search(rf"stopped by {signum.name} after (\d+)/40 cases", err)
    assert stopped, err
    done = int(stopped.group(1))
    # One line says so, and nothing else (no worker's death): the rest of stderr is progress.
    progress = re.compile(r"brake-jitter: \d+/40 cases.*")
    others = [line for line in err.splitlines() if not progress.fullmatch(line)]
    assert others == [f"brake-jitter: stopped by {signum.name} after {done}/40 cases"], err
    assert 0 < done < 40
    assert out.splitlines()[-2:] == [
        f"{out.count('PASS')}/{done} cases passed",
        f"{40 - done} of 40 cases not run: the campaign was stopped by {signum.name}",
    ], out
    assert proc.returncode == 128 + signum  # stopped: not every case ran
    doc = json.loads((out_dir / "results.json").read_text())
    assert (doc["cases_requested"], doc["cases_run"], doc["stopped_by"]) == (40, done, signum.name)
    assert len(doc["cases"]) == done


def test_a_campaign_killed_outright_leaves_its_finished_cases(tmp_path: Path) -> None:
    # The simulated target saves results.json as its cases finish: a SIGKILL (the OOM killer,
    # as it kills: the parent alone) loses none of the finished cases.
    from tests.helpers.results_docs import check_output
    from tools.jitter.cli import build_cases, build_parser
    from tools.jitter.records import RUNNING, JitterResults

    out_dir = tmp_path / "out"
    argv = ["--sample", "40", "--workers", "2", "--roads", "icy", "--speeds", "80",
            "--out", str(out_dir), "--no-figure"]  # fmt: skip
    results = out_dir / "results.json"
    with _jitter(*argv) as proc:
        assert proc.stderr is not None
        reported = 0
        for line in proc.stderr:
            progress = re.search(r"(\d+)/40 cases", line)
            if progress and int(progress.group(1)) >= 2:
                reported = int(progress.group(1))
                break
        else:
            raise AssertionError(f"no progress line; rc {proc.wait()}")
        # A save may wait for the next poll (the throttle): the file catches up within it.
        deadline = time.monotonic() + EXIT_TIMEOUT_S
        while proc.poll() is None and time.monotonic() < deadline:
            with contextlib.suppress(FileNotFoundError, ValueError):
                if json.loads(results.read_text())["cases_run"] >= reported:
                    break
            time.sleep(0.02)
        assert proc.poll() is None, "the campaign ended before it could be killed"
        proc.kill()
        assert proc.wait(timeout=EXIT_TIMEOUT_S) == -signal.SIGKILL
        # Its workers see it gone once their case is done, and end (a worker that kept a copy
        # of the parent's end of a pipe would wait for a task forever).
        deadline = time.monotonic() + EXIT_TIMEOUT_S
        while not _group_is_gone(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _group_is_gone(proc.pid), "a worker outlived its killed brake-jitter"
    doc = check_output("jitter", results)  # whole, valid: each save replaced it atomically
    assert isinstance(doc, JitterResults) and doc.stopped_by == RUNNING
    assert doc.cases_requested == 40 and reported <= doc.cases_run == len(doc.cases) < 40
    keys = [case.key for case in build_cases(build_parser().parse_args(argv))]
    saved = [row.case.key for row in doc.cases]
    assert saved == [key for key in keys if key in saved]  # the final file's order


#: brake-jitter (its ``main``, argv after the first two arguments) in which the first worker
#: to start a case sends the stop signal SIGNAL: to its whole process group (as a terminal
#: does) or to the parent alone (as ``kill`` does), and then, if it is still alive, writes its
#: pid to MARKER: a deterministic "signal while a worker is mid-case".
_SIGNAL_FROM_A_WORKER = """
import os, signal, sys
from pathlib import Path
from tools.campaign import runner
from tools.jitter import cli

marker, signum, target = Path(sys.argv[1]), getattr(signal, sys.argv[2]), sys.argv[3]
real = runner.run_case

def run_case(case, criteria, log_path=None):
    try:
        os.close(os.open(f"{marker}.sent", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return real(case, criteria, log_path)
    if target == "group":
        os.killpg(os.getpgrp(), signum)
    else:
        os.kill(os.getppid(), signum)
    marker.write_text(str(os.getpid()))
    return real(case, criteria, log_path)

runner.run_case = run_case  # (the forked workers inherit it)
sys.exit(cli.main(sys.argv[4:]))
"""


@pytest.mark.parametrize(
    ("name", "target"),
    [("SIGTERM", "parent"), ("SIGHUP", "group"), ("SIGQUIT", "group"), ("SIGINT", "group")],
)
def test_a_group_stop_signal_ends_the_campaign_as_a_sigterm_to_the_parent(
    name: str, target: str, tmp_path: Path
) -> None:
    """The worker that got the group's signal runs on until the parent ends the pool, and the
    campaign ends as after a SIGTERM to the parent: one line, the finished rows, exit 128 + the
    signal."""
    marker, out_dir = tmp_path / "survivor", tmp_path / "out"
    grid = ["--sample", "8", "--seed", "7", "--workers", "2", "--roads", "dry", "--speeds", "20"]
    command = [sys.executable, "-c", _SIGNAL_FROM_A_WORKER, str(marker), name, target, *grid]
    with _in_own_session([*command, "--out", str(out_dir), "--no-figure"]) as proc:
        out, err = _finish(proc, f"after {name}")
        assert _group_is_gone(proc.pid), "a worker outlived brake-jitter"
    # The worker survives its group's SIGHUP or SIGQUIT (it leaves its marker): killed by the
    # default action, it could die holding a queue lock the pool's end would wait on forever.
    assert marker.read_text().isdigit(), f"the worker died of its group's {name}"
    stopped = re.search(rf"brake-jitter: stopped by {name} after (\d+)/8 cases", err)
    assert stopped, err
    done = int(stopped.group(1))
    progress = re.compile(r"brake-jitter: (\d+/8 cases.*|8 cases, target sim)")
    assert [line for line in err.splitlines() if not progress.fullmatch(line)] == [
        stopped.group(0)
    ], err
    assert proc.returncode == 128 + signal.Signals[name]
    not_run = [f"{8 - done} of 8 cases not run: the campaign was stopped by {name}"]
    table_end = [f"{out.count('PASS')}/{done} cases passed", *(not_run if done < 8 else [])]
    assert out.splitlines()[-len(table_end) :] == table_end, out
    doc = json.loads((out_dir / "results.json").read_text())
    assert (doc["cases_requested"], doc["cases_run"], doc["stopped_by"]) == (8, done, name)
    assert len(doc["cases"]) == done


#: A campaign of 4 short cases in which the worker running case 1 is killed (SIGKILL, as the
#: OOM killer does) the first ``KILLS`` times it runs it; prints the rows' keys, or the error.
_KILLED_WORKER = """
import os, signal, sys
from pathlib import Path
from tools.campaign import runner
from tools.campaign.cases import sample
from tools.campaign.criteria import Criteria
from tools.common.stop import Stop

flags, kills = Path(sys.argv[1]), int(sys.argv[2])
cases = sample([Stop(road="dry", speed_kmh=20.0)], 4, seed=3)
real = runner.run_case

def run_case(case, criteria, log_path=None):
    if case.key == cases[1].key:
        flags.mkdir(exist_ok=True)
        done = len(list(flags.iterdir()))
        if done < kills:
            (flags / str(done)).touch()
            os.kill(os.getpid(), signal.SIGKILL)
    return real(case, criteria, log_path)

runner.run_case = run_case  # (the forked workers inherit it)
try:
    rows = runner.run_local(cases, Criteria(), 2)
except runner.WorkerLostError as exc:
    print("lost", len(exc.rows), exc)
else:
    print("rows", " ".join(r.case.key for r in rows) == " ".join(c.key for c in cases))
"""


def _campaign_with_a_killed_worker(tmp_path: Path, kills: int) -> str:
    command = [sys.executable, "-c", _KILLED_WORKER, str(tmp_path / "kills"), str(kills)]
    with _in_own_session(command) as proc:
        try:
            out, err = proc.communicate(timeout=EXIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise AssertionError("the campaign hung on the case its killed worker lost") from None
    assert proc.returncode == 0, err
    return out.strip()


def test_a_worker_killed_mid_case_costs_no_case_and_no_hang(tmp_path: Path) -> None:
    # Pool workers are not watched by multiprocessing: the killed one's case never came back,
    # and the parent waited for it forever (130 of 144 cases, then nothing, in a real run).
    assert _campaign_with_a_killed_worker(tmp_path, kills=1) == "rows True"


def test_a_case_that_kills_every_worker_is_an_error_with_the_finished_rows(
    tmp_path: Path,
) -> None:
    out = _campaign_with_a_killed_worker(tmp_path, kills=99)
    assert out.startswith("lost 3 1 case(s) lost") and "killed by SIGKILL" in out, out


#: A campaign of 2 short cases on 2 workers in which the worker that ran case 0 is killed
#: (SIGKILL) once it is idle: from case 1's worker, after the parent has taken case 0's row
#: (``progress``) and a moment more, by when the idle worker is waiting for its next task.
#: ``multiprocessing.Pool``'s idle worker waits for a task holding the task queue's lock: the
#: kill took the lock with it. Prints whether the rows came, whole and in case order.
_IDLE_WORKER_KILLED = """
import os, signal, sys, time
from pathlib import Path
from tools.campaign import runner
from tools.campaign.cases import sample
from tools.campaign.criteria import Criteria
from tools.common.stop import Stop

flags = Path(sys.argv[1])
flags.mkdir()
cases = sample([Stop(road="dry", speed_kmh=20.0)], 2, seed=3)
real = runner.run_case

def run_case(case, criteria, log_path=None):
    if case.key == cases[0].key:
        (flags / "idle.pid").write_text(str(os.getpid()))
    else:
        while not (flags / "row0").exists():
            time.sleep(0.01)
        time.sleep(0.2)
        os.kill(int((flags / "idle.pid").read_text()), signal.SIGKILL)
    return real(case, criteria, log_path)

runner.run_case = run_case  # (the forked workers inherit it)
options = runner.CampaignOptions(progress=lambda done, total: (flags / "row0").touch())
rows = runner.run_local(cases, Criteria(), 2, options)
print("rows", [r.case.key for r in rows] == [c.key for c in cases])
"""


def test_a_worker_killed_while_idle_hangs_nothing(tmp_path: Path) -> None:
    # A pool whose end waits on a dead idle worker (multiprocessing.Pool's terminate does)
    # would hang here.
    command = [sys.executable, "-c", _IDLE_WORKER_KILLED, str(tmp_path / "flags")]
    with _in_own_session(command) as proc:
        out, err = _finish(proc, "after its idle worker was killed")
    assert proc.returncode == 0, err
    assert out.strip() == "rows True"


#: A campaign of many short cases on 2 workers, told to print the rows' keys.
_SHORT_CAMPAIGN = """
import sys
from tools.campaign import runner
from tools.campaign.cases import sample
from tools.campaign.criteria import Criteria
from tools.common.stop import Stop

cases = sample([Stop(road="dry", speed_kmh=20.0)], int(sys.argv[1]), seed=5)
print("ready", flush=True)
rows = runner.run_local(cases, Criteria(), 2)
print("rows", [r.case.key for r in rows] == [c.key for c in cases], len(rows))
"""


def _children(pid: int) -> list[int]:
    """The processes ``pid`` forked (its worker processes) as Linux lists them."""
    return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]


@pytest.mark.skipif(
    not Path(f"/proc/{os.getpid()}/task/{os.getpid()}/children").exists(),
    reason="needs Linux's /proc/PID/task/TID/children",
)
@pytest.mark.parametrize("seed", range(5))
def test_workers_killed_at_random_moments_cost_no_case_and_hang_nothing(
    seed: int, tmp_path: Path
) -> None:
    """SIGKILL a worker, idle or busy, at a random moment, :data:`MAX_RERUNS` times a
    campaign: no case can be given up, and every row must come, in case order."""
    import random

    rng = random.Random(seed)
    # Enough cases that the campaign outlasts the kills on a fast or a loaded host: with 60 it
    # sometimes ended before the first of them under load.
    cases = 200
    with _in_own_session([sys.executable, "-c", _SHORT_CAMPAIGN, str(cases)]) as proc:
        assert proc.stdout is not None and proc.stdout.readline() == "ready\n"
        kills = 0
        while kills < MAX_RERUNS and proc.poll() is None:
            time.sleep(rng.uniform(0.0, 0.4))
            with contextlib.suppress(FileNotFoundError, ProcessLookupError):
                workers = _children(proc.pid)
                if workers:
                    os.kill(rng.choice(workers), signal.SIGKILL)
                    kills += 1
        out, err = _finish(proc, f"after {kills} of its workers were killed (seed {seed})")
    assert kills == MAX_RERUNS, "the campaign ended before its workers were killed"
    assert proc.returncode == 0, err
    assert out.strip() == f"rows True {cases}", (out, err)


def test_brake_jitter_writes_the_finished_cases_when_its_workers_keep_dying(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from tools.campaign import runner
    from tools.common.records import load
    from tools.jitter import cli as jitter
    from tools.jitter.records import JitterResults

    real = runner.run_local

    def dying(cases: list[Any], criteria: Criteria, *_args: Any, **_kw: Any) -> list[Any]:
        finished = real(cases[:1], criteria, 1)
        raise runner.WorkerLostError(
            "1 case(s) lost, each worker running them died 3 times: case x (killed by SIGKILL)",
            finished,
        )

    monkeypatch.setattr(runner, "run_local", dying)
    out = tmp_path / "out"
    argv = ["--roads", "dry", "--speeds", "20", "--periods", "10", "--jitters", "0,1"]
    rc = jitter.main([*argv, "--workers", "2", "--out", str(out), "--no-figure"])
    assert rc == 1
    assert "brake-jitter: error: 1 case(s) lost" in capsys.readouterr().err
    results = load(JitterResults, out / "results.json")
    assert results.stopped_by == "worker lost"
    assert results.cases_run == len(results.cases) == 1 < results.cases_requested
