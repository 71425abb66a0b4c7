"""brake-plant's saves of ``--results`` between stops cost a bounded share of the run: each stop
is encoded once, a save waits for :data:`plant_results.SAVE_GAP_FACTOR` times the previous
one's duration, and two in a row that stall the loop past two WHEEL_SPEED periods end them.

Times come from a fake clock: each stop advances it by ``STOP_S``, each save by the duration
the spied save reports (in-process runs on python-can's ``virtual`` bus, no ECU).
"""

from __future__ import annotations

import json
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
    """The fake clock, and the spied save that advances it by the duration it reports."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, durations_s: list[float]) -> None:
        self.now_s = 0.0
        self.saved: list[tuple[int, str | None]] = []  # stops, stop_reason of each save
        self._durations_s = durations_s
        write, real_line, made = plant_results.write_results, plant_cli.result_line, []
        gate = plant_results.StopSaves

        def spy(path: str, data: dict[str, Any], **kw: Any) -> None:
            write(path, data, **kw)
            self.saved.append((len(data["stops"]), data["stop_reason"]))
            self.now_s += self._durations_s.pop(0) if self._durations_s else 0.0

        def a_stop_takes_time(*args: Any) -> str:
            self.now_s += STOP_S
            return real_line(*args)

        def saves(path: str, stall_max_s: float) -> plant_results.StopSaves:
            made.append(stall_max_s)
            return gate(path, stall_max_s, clock=lambda: self.now_s)

        self.stall_max_s = made
        monkeypatch.setattr(plant_results, "write_results", spy)
        monkeypatch.setattr(plant_cli, "result_line", a_stop_takes_time)
        monkeypatch.setattr(plant_results, "StopSaves", saves)


def test_a_save_waits_for_nineteen_times_the_last_ones_duration(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Each save reports 10 ms: the next is due 190 ms after it, two stops (100 ms each) later.
    fake = _Fake(monkeypatch, [0.01] * 10)
    results = tmp_path / "plant.json"
    argv = [*SHORT, "-c", "saves-gap", "--stops", "5", "--results", str(results)]
    assert plant_cli.main(argv) == 0
    capsys.readouterr()
    assert fake.saved == [(1, None), (3, None), (5, "finished")]
    assert fake.stall_max_s == [2 * 0.010]  # two periods of the DBC's 10 ms WHEEL_SPEED
    assert len(json.loads(results.read_text(encoding="utf-8"))["stops"]) == 5


def test_two_saves_in_a_row_that_stall_the_loop_end_the_saves_between_stops_not_the_final_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The saves after stops 1 and 11 report 50 ms each, past two 10 ms periods: no save until
    # the run ends (the second is due 19 x 50 ms after the first, ten 100 ms stops later).
    fake = _Fake(monkeypatch, [0.05, 0.05])
    results = tmp_path / "plant.json"
    argv = [*SHORT, "-c", "saves-stall", "--stops", "14", "--results", str(results)]
    assert plant_cli.main(argv) == 0
    err = capsys.readouterr().err
    assert fake.saved == [(1, None), (11, None), (14, "finished")]
    warnings = [line for line in err.splitlines() if "no more saves" in line]
    assert warnings == [
        f"brake-plant: warning: --results {results}: the save after stop 11 took 50.0 ms, over "
        "2 WHEEL_SPEED periods; no more saves until the run ends"
    ], err


def test_one_save_that_stalls_alone_does_not_end_the_saves(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Stop 1's save reports 50 ms (a host's preemption during it), the next ones nothing: the
    # saves go on once the gap after the slow one has passed.
    fake = _Fake(monkeypatch, [0.05])
    results = tmp_path / "plant.json"
    argv = [*SHORT, "-c", "saves-one-slow", "--stops", "14", "--results", str(results)]
    assert plant_cli.main(argv) == 0
    err = capsys.readouterr().err
    assert fake.saved == [(1, None), (11, None), (12, None), (13, None), (14, "finished")]
    assert "no more saves" not in err


def test_the_saves_gate_on_the_fake_clock() -> None:
    now = [0.0]
    saves = plant_results.StopSaves("unused", 1.0, clock=lambda: now[0])
    assert saves.due()

    def failing() -> dict[str, Any]:
        now[0] += 0.5  # the save's work, then the failure (a full disk)
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError):
        saves.save(failing)
    assert not saves.due() and saves.stalling is None
    now[0] = 0.5 + 19 * 0.5
    assert saves.due()
