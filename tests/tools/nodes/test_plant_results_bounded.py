"""brake-plant's saves of ``--results`` between stops cost a bounded share of the run: each stop
is encoded once, a save waits for :data:`plant_results.SAVE_GAP_FACTOR` times the previous
one's duration, and a writer thread writes it while the stops run on.

Times come from a fake clock: each stop advances it by ``STOP_S``, each save by the duration
the spied save reports (in-process runs on python-can's ``virtual`` bus, no ECU).
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import pytest

from tools.nodes import plant_cli, plant_results

SHORT = ["-i", "virtual", "--wait-ecu-s", "0", "--speed-kmh", "30", "--pause-s", "0.05"]
STOP_S = 0.1  # fake time a stop takes [s]


def _sample() -> dict[str, Any]:
    stop = {"index": 1, "x_m": 1.25, "d": {"a": [1, {"b": None}], "e": {}}, "s": "a\nb", "l": []}
    return {
        "settings": {"road": "dry", "stops": 3, "nested": {"k": [1.5, "x"]}},
        "limit_m": 30.1,
        "empty": {},
        "stops": [stop, {**stop, "index": 2}, {**stop, "index": 3, "d": {}}],
        "wall": None,
    }


def test_the_text_with_stops_encoded_once_is_json_dumps_text() -> None:
    data = _sample()
    encoded: list[str] = []
    for n in range(4):  # the stops grow as a run's do; the text is json.dumps's each time
        part = {**data, "stops": data["stops"][:n]}
        assert plant_results.results_text(part, encoded) == json.dumps(part, indent=2)
    assert len(encoded) == 3
    assert plant_results.results_text({}, []) == "{}"


class _Fake:
    """The fake clock, and the spied save that advances it by the duration it reports. A stop's
    line waits for the save in flight first, so each save ends before the next is considered
    (the writer thread then runs as a stop that outlasts it would see it)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, durations_s: list[float]) -> None:
        self.now_s = 0.0
        self.saved: list[tuple[int, str | None]] = []  # stops, stop_reason of each save
        self._durations_s = durations_s
        write, real_line = plant_results.write_results, plant_cli.result_line
        gate = plant_results.StopSaves
        made: list[plant_results.StopSaves] = []

        def spy(path: str, data: dict[str, Any], **kw: Any) -> None:
            write(path, data, **kw)
            self.saved.append((len(data["stops"]), data["stop_reason"]))
            self.now_s += self._durations_s.pop(0) if self._durations_s else 0.0

        def a_stop_takes_time(*args: Any) -> str:
            for saves in made:
                saves.finish()
            self.now_s += STOP_S
            return real_line(*args)

        def saves(path: str) -> plant_results.StopSaves:
            made.append(gate(path, clock=lambda: self.now_s))
            return made[-1]

        monkeypatch.setattr(plant_results, "write_results", spy)
        monkeypatch.setattr(plant_cli, "result_line", a_stop_takes_time)
        monkeypatch.setattr(plant_results, "StopSaves", saves)


def _run_saves(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, save_s: float, stops: int
) -> tuple[list[tuple[int, str | None]], int]:
    """A series of ``stops`` on the fake clock, each save reporting ``save_s``: the saves
    (stops, stop_reason) and the stops the file holds."""
    fake = _Fake(monkeypatch, [save_s] * 10)
    results = tmp_path / "plant.json"
    argv = [*SHORT, "-c", f"saves-{stops}", "--stops", str(stops), "--results", str(results)]
    assert plant_cli.main(argv) == 0
    held = len(json.loads(results.read_text(encoding="utf-8"))["stops"])
    return fake.saved, held


def test_a_save_waits_for_nineteen_times_the_last_ones_duration(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Each save reports 10 ms: the next is due 190 ms after it, two stops (100 ms each) later.
    saved, held = _run_saves(tmp_path, monkeypatch, 0.01, 5)
    capsys.readouterr()
    assert saved == [(1, None), (3, None), (5, "finished")] and held == 5


def test_saves_go_on_however_long_each_takes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Every save reports 50 ms (five WHEEL_SPEED periods): written beside the run loop, none
    # stalls it, so none ends the saves (two of them did, in the loop); each waits 19 x 50 ms.
    saved, held = _run_saves(tmp_path, monkeypatch, 0.05, 25)
    err = capsys.readouterr().err
    assert saved == [(1, None), (11, None), (21, None), (25, "finished")] and held == 25
    assert "no more saves" not in err and "not saved" not in err, err


def test_the_run_loop_does_not_wait_for_a_save(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The save after stop 1 cannot finish before stop 3 has ended: written in the run loop it
    # would hold the stops up (the wait times out, 10 s); beside it, stop 3 ends and frees it.
    stop_3_ended = threading.Event()
    waited: list[bool] = []
    versions: list[tuple[int, str | None]] = []
    write, real_line = plant_results.write_results, plant_cli.result_line

    def held(path: str, data: dict[str, Any], **kw: Any) -> None:
        if not waited:
            waited.append(stop_3_ended.wait(10.0))
        write(path, data, **kw)
        versions.append((len(data["stops"]), data["stop_reason"]))

    def line(result: Any, *args: Any) -> str:
        if result.index == 3:
            stop_3_ended.set()
        return real_line(result, *args)

    monkeypatch.setattr(plant_results, "write_results", held)
    monkeypatch.setattr(plant_cli, "result_line", line)
    results = tmp_path / "plant.json"
    argv = [*SHORT, "-c", "saves-beside", "--stops", "4", "--results", str(results)]
    assert plant_cli.main(argv) == 0
    capsys.readouterr()
    assert waited == [True]
    # No second save while the first was in flight; the final one after it, whole.
    assert versions[0] == (1, None) and versions[-1] == (4, "finished")
    assert len(json.loads(results.read_text(encoding="utf-8"))["stops"]) == 4


def test_the_saves_gate_on_the_fake_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    now = [0.0]
    saves = plant_results.StopSaves("unused", clock=lambda: now[0])
    assert saves.due() and saves.saved_after is None

    def full_disk(path: str, data: dict[str, Any], **kw: Any) -> None:
        now[0] += 0.5  # the save's work, then the failure
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plant_results, "write_results", full_disk)
    saves.save({"stops": [{}]}, 1)
    saves.finish()
    failed = saves.failure()
    assert failed is not None and failed[0] == 1 and failed[1].errno == 28
    assert saves.failure() is None  # reported once
    assert not saves.due() and saves.saved_after is None
    now[0] = 0.5 + 19 * 0.5
    assert saves.due()


def test_a_save_that_breaks_otherwise_is_raised_in_the_run_loop(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    saves = plant_results.StopSaves("unused")

    def broken(path: str, data: dict[str, Any], **kw: Any) -> None:
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(plant_results, "write_results", broken)
    saves.save({"stops": []}, 1)
    saves.finish()
    with pytest.raises(ZeroDivisionError):
        saves.failure()


def test_a_broken_save_between_stops_is_raised_after_the_final_save(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The save after the last-but-one stop breaks (not an OSError: a bug): the final save is
    # still made, whole, and then the error ends the run (exit 1).
    write = plant_results.write_results
    calls: list[int] = []

    def breaks_between(path: str, data: dict[str, Any], **kw: Any) -> None:
        calls.append(len(data["stops"]))
        if data["stop_reason"] is None and len(data["stops"]) == 1:
            raise ZeroDivisionError("division by zero")
        write(path, data, **kw)

    monkeypatch.setattr(plant_results, "write_results", breaks_between)
    results = tmp_path / "plant.json"
    argv = [*SHORT, "-c", "saves-broken", "--stops", "2", "--results", str(results)]
    assert plant_cli.main(argv) == 1
    err = capsys.readouterr().err
    assert "error: division by zero" in err
    saved = json.loads(results.read_text(encoding="utf-8"))
    assert saved["stop_reason"] == "finished" and len(saved["stops"]) == 2


def test_a_failed_save_warned_of_after_the_run_says_the_final_save_comes() -> None:
    saves = plant_results.StopSaves("plant.json")
    saves._failed = (3, OSError(28, "No space left on device"))
    held, line = saves.before_final()
    assert held == [] and line == (
        "--results plant.json not saved after stop 3 (No space left on device); the final "
        "save is tried now"
    )
    assert saves.warning(ended=True) is None  # once a run
