"""brake-jitter on a Dask cluster as a user runs it, losing a worker half-way.

``dask scheduler`` and two ``dask worker`` processes (each with its nanny, the default) run on
127.0.0.1; ``brake-jitter --dask`` runs a campaign on them, and once some but not all cases are
done one worker is killed with SIGKILL (its whole process group: nanny and worker process, as
when its host is lost; killing the worker process alone would let its nanny restart it). Dask
runs the killed worker's cases again on the survivor, and the campaign's outputs are compared
with the same campaign run by ``brake-jitter`` on this host alone.

Everything is compared byte for byte: stdout (the table), ``results.json``, ``passmap.png`` and
every per-case frame log (``.log``, candump format, whose timestamps are simulated time; an
``.asc`` header would carry the wall-clock date). Left out is only what legitimately
differs: the elapsed seconds on brake-jitter's progress lines on stderr (wall clock), and
stderr lines that are not brake-jitter's own (Dask's). Both runs use relative paths in their
own directories, so that the paths brake-jitter prints are the same too.

Every process the test starts runs in its own session and is killed with its group at the end,
pass or fail; the scheduler also ends itself after a minute without work (and the workers with
it), should the test process itself be killed.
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
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import pytest

pytest.importorskip("distributed", reason="Dask distributed (the cluster extra) is not installed")

BIN = Path(sys.executable).parent  # the console scripts installed next to this interpreter
REPO = Path(__file__).resolve().parents[2]
LOOPBACK = "127.0.0.1"
# 20 seeded cases of the random envelope (with background load and content faults) on slow
# roads: about half a CPU-second each here, so 2 workers take several seconds, the first
# progress line comes after 2 cases and leaves 18 to run when the worker is killed.
CASES = 20
CAMPAIGN = ["--sample", str(CASES), "--seed", "7", "--roads", "icy,dry-ice", "--speeds", "50",
            "--out", "out", "--log", "logs/case.log"]  # fmt: skip
PROGRESS = re.compile(r"^brake-jitter: (\d+)/(\d+) cases, +\d+\.\d s$")
START_S = 60.0  # scheduler and workers up (imports on a loaded 2-core host)
CAMPAIGN_S = 90.0  # either campaign, from its start
POLL_S = 0.05

# A second client, in a child process (Dask's event-loop threads outlive a client, and the
# suite's leak check fails a test that leaves threads behind): waits for N workers, then
# prints the workers by name and the scheduler's remove-worker events.
ASK_SCHEDULER = """
import json, sys
from distributed import Client
scheduler_file, wanted = sys.argv[1], int(sys.argv[2])
with Client(scheduler_file=scheduler_file, timeout=60) as client:
    if wanted:
        client.wait_for_workers(wanted, timeout=60)
    workers = {w["name"]: a for a, w in client.scheduler_info()["workers"].items()}
    removed = [m for _t, m in client.get_events("all") if m.get("action") == "remove-worker"]
print(json.dumps({"workers": workers, "removed": removed}, default=sorted))
"""


class ProcessGroups:
    """Processes started each in its own session; :meth:`close` kills every group.

    A group outlives its leader's exit while any member lives (a nanny's worker process), and
    Linux does not reuse a live group's id, so killing by group id never hits a stranger.
    """

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._outputs: list[IO[bytes]] = []

    def start(self, name: str, argv: list[str], cwd: Path, env: dict[str, str]) -> None:
        """Start ``argv`` as ``name``: stdout and stderr to ``NAME.out`` and ``NAME.err``."""
        out = (self.directory / f"{name}.out").open("wb")
        err = (self.directory / f"{name}.err").open("wb")
        self._outputs += [out, err]
        self.procs[name] = subprocess.Popen(
            argv, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=err,
            start_new_session=True,
        )  # fmt: skip

    def output(self, name: str, stream: str = "err") -> str:
        return (self.directory / f"{name}.{stream}").read_text(encoding="utf-8", errors="replace")

    def kill(self, name: str) -> None:
        """SIGKILL ``name``'s whole process group and reap its leader."""
        proc = self.procs[name]
        with contextlib.suppress(ProcessLookupError):  # the group has ended already
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)

    def pids(self, name: str) -> list[int]:
        """The live processes of ``name``'s group, the leader first."""
        import psutil  # a dependency of distributed

        leader = psutil.Process(self.procs[name].pid)
        return [leader.pid, *(c.pid for c in leader.children(recursive=True))]

    def close(self) -> None:
        for name in self.procs:
            self.kill(name)
        for stream in self._outputs:
            stream.close()


@pytest.fixture
def groups(tmp_path: Path) -> Iterator[ProcessGroups]:
    """The test's processes, each group killed at the end whatever happened."""
    running = ProcessGroups(tmp_path)
    try:
        yield running
    finally:
        running.close()


def _environment(tmp_path: Path) -> dict[str, str]:
    """This environment without the user's Dask settings (``DASK_*``, ``~/.config/dask``)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    config = tmp_path / "dask-config"
    config.mkdir()
    env["DASK_CONFIG"] = str(config)
    return env


def _campaign_dir(tmp_path: Path, name: str) -> Path:
    directory = tmp_path / name
    (directory / "logs").mkdir(parents=True)
    return directory


def _wait_until(what: str, ready: Any, deadline_s: float, alive: Any) -> Any:
    """Poll ``ready()`` until it returns something true; fail on the deadline or if ``alive()``
    turns false first."""
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        value = ready()
        if value:
            return value
        if not alive():
            pytest.fail(f"{what}: the process ended first")
        time.sleep(POLL_S)
    pytest.fail(f"{what}: not within {deadline_s:g} s")


def _ask_scheduler(scheduler_file: Path, env: dict[str, str], wanted: int) -> dict[str, Any]:
    proc = subprocess.run(
        [sys.executable, "-c", ASK_SCHEDULER, str(scheduler_file), str(wanted)],
        capture_output=True, text=True, timeout=2 * START_S, env=env, cwd=REPO,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    answer: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return answer


def _listening_addresses(groups: ProcessGroups, name: str) -> set[str]:
    import psutil

    found = set()
    for pid in groups.pids(name):
        for conn in psutil.Process(pid).net_connections(kind="inet"):
            if conn.status == psutil.CONN_LISTEN:
                found.add(conn.laddr.ip)
    return found


def _address(scheduler_file: Path) -> str | None:
    """The scheduler's address once its file is written whole (None before)."""
    try:
        address: str = json.loads(scheduler_file.read_text(encoding="utf-8"))["address"]
    except (FileNotFoundError, ValueError, KeyError):
        return None
    return address


def _start_cluster(groups: ProcessGroups, tmp_path: Path, env: dict[str, str]) -> Path:
    """``dask scheduler`` and workers ``a`` and ``b`` on 127.0.0.1, free ports; returns the
    scheduler file once both workers are registered."""
    dask = str(BIN / "dask")
    scheduler_file = tmp_path / "scheduler.json"
    # --no-dashboard drops the dashboard's pages only: the HTTP server (health, metrics) still
    # listens, on every interface unless --dashboard-address says otherwise.
    http = ["--no-dashboard", "--dashboard-address", f"{LOOPBACK}:0"]
    groups.start(
        "scheduler",
        [dask, "scheduler", "--host", LOOPBACK, "--port", "0", *http,
         "--scheduler-file", str(scheduler_file), "--idle-timeout", "60s"],
        tmp_path, env,
    )  # fmt: skip
    _wait_until("scheduler file", lambda: _address(scheduler_file), START_S,
                lambda: groups.procs["scheduler"].poll() is None)  # fmt: skip
    for name in ("a", "b"):
        groups.start(
            name,
            [dask, "worker", "--scheduler-file", str(scheduler_file), "--name", name,
             "--host", LOOPBACK, *http, "--nworkers", "1", "--nthreads", "1",
             "--local-directory", str(tmp_path / f"worker-{name}")],
            tmp_path, env,
        )  # fmt: skip
    assert set(_ask_scheduler(scheduler_file, env, wanted=2)["workers"]) == {"a", "b"}
    return scheduler_file


def _saved(campaign_dir: Path, cases: int) -> dict[str, Any] | None:
    """The campaign's results.json once it holds at least ``cases`` rows (None before)."""
    try:
        doc: dict[str, Any] = json.loads((campaign_dir / "out" / "results.json").read_text())
    except (FileNotFoundError, ValueError):
        return None
    return doc if doc["cases_run"] >= cases else None


def _jitter_lines(stderr: str) -> list[str]:
    """brake-jitter's own stderr lines, the elapsed seconds of progress lines blanked."""
    lines = [line for line in stderr.splitlines() if line.startswith("brake-jitter: ")]
    return [re.sub(r", +\d+\.\d s$", ", (elapsed)", line) for line in lines]


def _files(directory: Path) -> dict[str, bytes]:
    return {p.relative_to(directory).as_posix(): p.read_bytes() for p in directory.rglob("*")
            if p.is_file()}  # fmt: skip


@pytest.mark.slow
def test_a_worker_killed_mid_campaign_changes_nothing(
    groups: ProcessGroups, tmp_path: Path
) -> None:
    env = _environment(tmp_path)
    jitter = str(BIN / "brake-jitter")
    # The reference runs meanwhile, on this host alone (in the brake-jitter process).
    local_dir = _campaign_dir(tmp_path, "local")
    groups.start("local", [jitter, *CAMPAIGN, "--workers", "1"], local_dir, env)

    scheduler_file = _start_cluster(groups, tmp_path, env)
    for name in ("scheduler", "a", "b"):
        assert _listening_addresses(groups, name) == {LOOPBACK}, name
    address = _address(scheduler_file)
    assert address is not None and address.startswith(f"tcp://{LOOPBACK}:")
    dask_dir = _campaign_dir(tmp_path, "dask")
    groups.start("dask", [jitter, *CAMPAIGN, "--dask", address], dask_dir, env)
    campaign = groups.procs["dask"]

    def some_done() -> int:
        done = [int(m[1]) for m in map(PROGRESS.match, groups.output("dask").splitlines()) if m]
        return done[-1] if done else 0

    done_at_kill = _wait_until("a first result", some_done, CAMPAIGN_S,
                               lambda: campaign.poll() is None)  # fmt: skip
    groups.kill("a")
    assert campaign.poll() is None and 0 < done_at_kill < CASES
    # The finished cases are saved as they come (a kill of brake-jitter itself would leave
    # them), at the latest one poll after each.
    saved = _wait_until("the finished cases saved", lambda: _saved(dask_dir, done_at_kill),
                        CAMPAIGN_S, lambda: campaign.poll() is None)  # fmt: skip
    assert saved["stopped_by"] == "running" and saved["cases_requested"] == CASES

    assert campaign.wait(timeout=CAMPAIGN_S) == groups.procs["local"].wait(timeout=CAMPAIGN_S)
    # The kill was seen and lost running cases, which the survivor ran; no finished result
    # was lost with it (each is released from the cluster once brake-jitter has taken it).
    cluster = _ask_scheduler(scheduler_file, env, wanted=0)
    assert set(cluster["workers"]) == {"b"}
    (removed,) = cluster["removed"]
    assert removed["worker"] not in cluster["workers"].values()
    assert removed.get("expected", False) is False  # a loss, not a retirement
    assert removed["processing-tasks"], "the kill interrupted no case: nothing was rescheduled"
    # A result is released once brake-jitter has taken it, so a finished case is lost with the
    # worker only when it finished in the instant before the kill, before brake-jitter could
    # take it: at most the one case the worker's single thread had just finished (it is run
    # again, and the outputs below stay the same).
    assert len(removed["lost-computed-tasks"]) <= 1, removed["lost-computed-tasks"]

    assert groups.output("dask", "out") == groups.output("local", "out")
    assert _jitter_lines(groups.output("dask")) == _jitter_lines(groups.output("local"))
    local, remote = _files(local_dir), _files(dask_dir)
    assert sorted(remote) == sorted(local)
    assert sum(name.startswith("logs/") for name in local) == CASES
    assert {"out/results.json", "out/passmap.png"} <= set(local)
    for name, content in local.items():
        assert remote[name] == content, name
    results = json.loads(local["out/results.json"])
    assert results["cases_run"] == results["cases_requested"] == CASES
    assert results["stopped_by"] is None
