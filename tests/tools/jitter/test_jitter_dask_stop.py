"""brake-jitter on Dask: a stop request ends the campaign with the finished rows, exit code 1.

A fake ``distributed`` module stands in for Dask: its client runs nothing until the test
finishes a future, so when each result arrives, and what the campaign does in between, is up
to the test (no cluster, no threads, no timing).
"""

from __future__ import annotations

import json
import sys
import time
import types
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, ClassVar

import pytest

from tests.helpers.jitter_saves import saved_documents
from tools.campaign import runner as jitter_campaign
from tools.campaign import save_throttle
from tools.campaign.cases import case_log_path, sample
from tools.campaign.criteria import Criteria
from tools.campaign.runner import CampaignOptions, run_dask, run_local
from tools.common.stop import Stop
from tools.jitter import cli as jitter
from vbus.cli_common import StopRequest

SHORT = [Stop(road="dry", speed_kmh=20.0)]
# The grid brake-jitter runs below: two cases that pass (so that only a stop can make exit 1).
PASSING = ["--roads", "dry", "--speeds", "60", "--periods", "10", "--jitters", "0,1",
           "--faults", ""]  # fmt: skip


class FakeFuture:
    """A Dask future of one submitted call, finished only by :meth:`FakeClient.finish`."""

    def __init__(self, client: FakeClient, key: str, call: Callable[[], Any]) -> None:
        self.client, self.key, self._call = client, key, call
        self.callbacks: list[Callable[[FakeFuture], None]] = []
        self.status = "pending"
        self.value: Any = None
        self.error: Exception | None = None  # what the call raised, raised again by result()
        self.released = False

    def add_done_callback(self, fn: Callable[[FakeFuture], None]) -> None:
        self.callbacks.append(fn)
        if self.status == "finished":
            fn(self)
        self.client.callback_added()

    def result(self) -> Any:
        assert self.status == "finished", f"{self.key}: result() of a {self.status} future"
        if self.error is not None:
            raise self.error
        return self.value

    def release(self) -> None:
        """Drop the client's claim on the result (the cluster may forget it)."""
        assert not self.released, f"{self.key}: released twice"
        self.released = True


class FakeClient:
    """Submits lazily; ``order`` (future indices) is the order the "cluster" finishes them in:
    the first once every future has its callback, each next one when the test calls
    :meth:`next_result` (from the campaign's progress callback). Without an order (a client
    made from an address) every future finishes, as submitted, once all have their callback."""

    made: ClassVar[
        list[FakeClient]
    ] = []  # the clients made by run_dask from an address (fixture resets)

    def __init__(self, address: object = None, order: Sequence[int] | None = None) -> None:
        self.address = address
        self.order = None if order is None else list(order)
        self.futures: list[FakeFuture] = []
        self.submitted: list[tuple[Any, ...]] = []  # the arguments of each call
        self.cancelled: list[str] = []
        self.closed = False
        self._callbacks = 0
        if address is not None:
            FakeClient.made.append(self)

    def submit(self, fn: Callable[..., Any], *args: Any, key: str, pure: bool) -> FakeFuture:
        assert pure is False  # every case is run, never deduplicated by Dask
        future = FakeFuture(self, key, lambda: fn(*args))
        self.futures.append(future)
        self.submitted.append(args)
        return future

    def finish(self, i: int) -> None:
        future = self.futures[i]
        try:
            future.value = future._call()
        except Exception as exc:  # as Dask: the future holds the error, result() raises it
            future.error = exc
        future.status = "finished"
        for fn in future.callbacks:
            fn(future)

    def callback_added(self) -> None:
        self._callbacks += 1
        if self._callbacks < len(self.futures):
            return
        if self.order is None:
            for i in range(len(self.futures)):
                self.finish(i)
        else:
            self.next_result()

    def next_result(self) -> None:
        if self.order:
            self.finish(self.order.pop(0))

    def cancel(self, futures: Sequence[FakeFuture]) -> None:
        self.cancelled += [f.key for f in futures]
        for f in futures:
            if f.status == "pending":
                f.status = "cancelled"

    def close(self) -> None:
        self.closed = True


@pytest.fixture
def fake_dask(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[FakeClient]]:
    """``distributed`` replaced by the fake; yields the clients run_dask made from an address."""
    module = types.ModuleType("distributed")
    module.Client = FakeClient  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "distributed", module)
    monkeypatch.setattr(FakeClient, "made", [])
    monkeypatch.setattr(jitter_campaign, "STOP_POLL_S", 0.01)
    yield FakeClient.made


class CountingStop:
    """A stop request that comes true on its ``after``-th look (0: never)."""

    def __init__(self, after: int) -> None:
        self.after, self.looks = after, 0

    @property
    def requested(self) -> bool:
        self.looks += 1
        return 0 < self.after <= self.looks


@pytest.mark.usefixtures("fake_dask")
def test_without_a_stop_every_row_comes_back_in_case_order() -> None:
    cases = sample(SHORT, 4, seed=3)
    client = FakeClient(order=[2, 0, 3, 1])
    seen: list[tuple[int, int]] = []

    def progress(done: int, total: int) -> None:
        seen.append((done, total))
        client.next_result()

    rows = run_dask(
        cases, Criteria(), client, CampaignOptions(progress=progress, stop=StopRequest())
    )
    assert [r.case.key for r in rows] == [c.key for c in cases]
    assert rows == run_local(cases, Criteria())
    assert seen == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert client.cancelled == [] and not client.closed  # a client given is the caller's
    # Every result is released once taken: a lost worker's results are not recomputed.
    assert all(f.released for f in client.futures)


@pytest.mark.usefixtures("fake_dask")
def test_each_finished_row_is_given_to_be_saved_in_case_order(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # run_dask hands each finished row to the save, so brake-jitter --dask saves as it goes.
    monkeypatch.setattr(save_throttle, "SAVE_GAP_FACTOR", 0.0)  # every finished case saved
    cases = sample(SHORT, 4, seed=3)
    client = FakeClient(order=[2, 0, 3, 1])
    saved: list[list[str]] = []

    def on_row(rows: list[Any]) -> None:
        saved.append([r.case.key for r in rows])

    options = CampaignOptions(progress=lambda *_: client.next_result(), on_row=on_row)
    rows = run_dask(cases, Criteria(), client, options)
    keys = [c.key for c in cases]
    assert [r.case.key for r in rows] == keys
    assert saved == [[keys[2]], [keys[0], keys[2]], [keys[0], keys[2], keys[3]], keys]


@pytest.mark.usefixtures("fake_dask")
def test_a_stop_saves_the_rows_finished_so_far(monkeypatch: pytest.MonkeyPatch) -> None:
    # A save not yet due when the stop came is made before run_dask returns: the caller's
    # final write may never come (a second signal, a kill).
    monkeypatch.setattr(save_throttle, "SAVE_GAP_FACTOR", 1e9)  # after the first: none due
    cases = sample(SHORT, 4, seed=3)
    client = FakeClient(order=[1, 3, 0, 2])
    stop = StopRequest()
    saved: list[list[str]] = []

    def progress(done: int, _total: int) -> None:
        if done == 2:
            stop.request("SIGTERM")
        client.next_result()

    def on_row(rows: list[Any]) -> None:
        saved.append([r.case.key for r in rows])
        time.sleep(0.001)  # a save that takes time: the next is due 1e6 s later

    rows = run_dask(
        cases, Criteria(), client, CampaignOptions(progress=progress, stop=stop, on_row=on_row)
    )
    assert saved == [[cases[1].key], [cases[1].key, cases[3].key]]
    assert [r.case.key for r in rows] == saved[-1]


@pytest.mark.usefixtures("fake_dask")
def test_a_stop_after_a_result_cancels_the_rest_and_returns_the_finished_rows() -> None:
    cases = sample(SHORT, 6, seed=3)
    client = FakeClient(order=[4, 1, 0, 2, 3, 5])
    stop = StopRequest()

    def progress(done: int, _total: int) -> None:
        if done == 2:
            stop.request("SIGINT")
        client.next_result()  # the cluster goes on: the next result is ready, not taken

    rows = run_dask(cases, Criteria(), client, CampaignOptions(progress=progress, stop=stop))
    assert [r.case.key for r in rows] == [cases[1].key, cases[4].key]  # case order
    # Every case not reported is cancelled (released): 0 finished after the stop, the rest ran.
    assert client.cancelled == [client.futures[i].key for i in (0, 2, 3, 5)]
    assert [f.status for f in client.futures] == [
        "finished", "finished", "cancelled", "cancelled", "finished", "cancelled",
    ]  # fmt: skip
    assert [f.released for f in client.futures] == [i in (1, 4) for i in range(6)]  # taken


@pytest.mark.usefixtures("fake_dask")
def test_a_case_that_raises_ends_the_campaign_with_the_finished_rows(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A worker's exception ends run_dask with the rows finished handed to the caller, whose
    # results.json then says how it stopped, not "running".
    cases = sample(SHORT, 3, seed=3)
    real = jitter_campaign.run_sim

    def broken(case: Any, *args: Any) -> Any:
        if case.key == cases[1].key:
            raise ZeroDivisionError("division by zero")
        return real(case, *args)

    monkeypatch.setattr(jitter_campaign, "run_sim", broken)
    client = FakeClient(order=[0, 1, 2])
    saved: list[list[str]] = []
    options = CampaignOptions(
        progress=lambda *_: client.next_result(),
        on_row=lambda rows: saved.append([r.case.key for r in rows]),
    )
    with pytest.raises(jitter_campaign.CampaignError) as raised:
        run_dask(cases, Criteria(), client, options)
    assert str(raised.value) == f"case {cases[1].key}: division by zero"
    assert [r.case.key for r in raised.value.rows] == [cases[0].key] == saved[-1]
    # The rest is not left running (the failed one is cancelled too: Dask ignores that).
    assert client.cancelled == [client.futures[1].key, client.futures[2].key]


@pytest.mark.usefixtures("fake_dask")
def test_a_stop_while_no_result_comes_is_seen_and_cancels_every_case() -> None:
    cases = sample(SHORT, 3, seed=3)
    client = FakeClient(order=[])  # nothing ever finishes: only polling sees the stop
    stop = CountingStop(after=3)
    assert run_dask(cases, Criteria(), client, CampaignOptions(stop=stop)) == []
    assert stop.looks == 3  # looked for again while waiting, not only between results
    assert client.cancelled == [f.key for f in client.futures] and len(client.cancelled) == 3


def test_an_address_gets_its_own_client_closed_after_a_stop(fake_dask: list[FakeClient]) -> None:
    cases = sample(SHORT, 3, seed=3)
    rows = run_dask(
        cases, Criteria(), "tcp://scheduler:8786", CampaignOptions(stop=CountingStop(after=1))
    )
    (client,) = fake_dask
    assert client.address == "tcp://scheduler:8786" and client.closed
    assert rows == [] and len(client.cancelled) == 3


@pytest.mark.usefixtures("fake_dask")
def test_a_relative_log_template_reaches_the_workers_absolute(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker resolves a relative path in its own directory, not in the one brake-jitter
    checked: the template is sent absolute, each case's name derived from it as locally."""
    monkeypatch.chdir(tmp_path)
    cases = sample(SHORT, 2, seed=3)
    client = FakeClient(order=[])  # nothing runs: only the submitted arguments matter
    run_dask(
        cases, Criteria(), client, CampaignOptions(log="logs/c.log", stop=CountingStop(after=1))
    )
    template = str(tmp_path / "logs" / "c.log")
    assert [args[2] for args in client.submitted] == [
        case_log_path(template, i, c) for i, c in enumerate(cases)
    ]


def _body(argv: Sequence[str], stop: StopRequest) -> int:
    return jitter.body(jitter.build_parser().parse_args(argv), stop)


def test_passing_cases_exit_0_on_either_path(
    fake_dask: list[FakeClient], capsys: pytest.CaptureFixture[str]
) -> None:
    assert _body(PASSING, StopRequest()) == 0
    assert _body([*PASSING, "--dask", "tcp://scheduler:8786"], StopRequest()) == 0
    out = capsys.readouterr().out
    assert out.count("2/2 cases passed") == 2
    (client,) = fake_dask
    assert client.closed and client.cancelled == []


def _signal_on_progress(
    monkeypatch: pytest.MonkeyPatch,
    stop: StopRequest,
    signal_name: str,
    when: Callable[[int, int], bool],
) -> None:
    """brake-jitter's progress, which also requests ``stop`` (as ``signal_name`` would) after
    each step for which ``when(done, total)`` holds: a signal at a known point of the run."""
    real_progress = jitter.Progress

    def progress_then_signal(*args: Any) -> Callable[[int, int], None]:
        shown = real_progress(*args)

        def step(done: int, total: int) -> None:
            shown(done, total)
            if when(done, total):
                stop.request(signal_name)

        return step

    monkeypatch.setattr(jitter, "Progress", progress_then_signal)


@pytest.mark.usefixtures("fake_dask")
@pytest.mark.parametrize("path", ["local", "dask"])
def test_a_stop_is_exit_143_even_after_the_last_case(
    path: str,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The signal arrives as the last result is taken: every case ran and passed, yet the
    campaign was stopped, so brake-jitter reports it and exits 128 + SIGTERM (as the README
    says)."""
    stop = StopRequest()
    _signal_on_progress(monkeypatch, stop, "SIGTERM", lambda done, total: done == total)
    argv = [*PASSING, "--dask", "tcp://scheduler:8786"] if path == "dask" else PASSING
    assert _body(argv, stop) == 143
    captured = capsys.readouterr()
    assert "stopped by SIGTERM after 2/2 cases" in captured.err
    assert captured.out.splitlines()[-1] == "2/2 cases passed"


def test_brake_jitter_on_dask_saves_results_json_as_cases_finish(
    fake_dask: list[FakeClient], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tools.jitter.records import RUNNING

    saved = saved_documents(monkeypatch)
    argv = [*PASSING, "--dask", "tcp://scheduler:8786", "--out", str(tmp_path), "--no-figure"]
    assert _body(argv, StopRequest()) == 0
    assert [(doc["cases_run"], doc["stopped_by"]) for doc in saved] == [(1, RUNNING), (2, RUNNING)]
    final = json.loads((tmp_path / "results.json").read_text(encoding="utf-8"))
    assert final["stopped_by"] is None and final["cases"] == saved[-1]["cases"]


def test_a_campaign_stopped_part_way_says_so_on_stdout(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Stopped after the first of three cases: the table ends '1/1 cases passed', the cases
    that ran; the line after it says two were never run (it was the table's last line, and
    stdout alone read as a whole campaign that passed)."""
    stop = StopRequest()
    _signal_on_progress(monkeypatch, stop, "SIGINT", lambda done, total: True)
    three = ["--roads", "dry", "--speeds", "60", "--periods", "10", "--jitters", "0,0.5,1",
             "--faults", ""]  # fmt: skip
    assert _body(three, stop) == 130  # (128 + SIGINT)
    lines = capsys.readouterr().out.splitlines()
    assert lines[-2:] == [
        "1/1 cases passed",
        "2 of 3 cases not run: the campaign was stopped by SIGINT",
    ]


@pytest.mark.usefixtures("fake_dask")
def test_each_replica_is_a_task_and_the_rows_are_the_local_ones() -> None:
    cases = sample(SHORT, 2, seed=3)
    rows = run_dask(cases, Criteria(), "tcp://scheduler:8786", CampaignOptions(replicas=3))
    (client,) = FakeClient.made
    assert [f.key for f in client.futures] == [
        f"jitter-{i}-{c.key}{suffix}"
        for i, c in enumerate(cases)
        for suffix in ("", "_rep1of3", "_rep2of3")
    ]
    assert rows == run_local(cases, Criteria(), options=CampaignOptions(replicas=3))
    assert all(f.released for f in client.futures) and client.cancelled == []
