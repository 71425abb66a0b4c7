"""brake-plant saves ``--results`` after every stop, atomically, and a bus that is gone ends the
run with its reason in the results and every finished stop kept.

In-process runs on python-can's ``virtual`` bus with no ECU (the hydraulics follow the driver: a
stop from 30 km/h takes about a second of wall-clock time).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import vbus.cli_common
from tests.helpers.buses import GoneAfter
from tests.vbus.multicast_bus import MulticastLike
from tools.nodes import plant_cli, plant_results
from vbus import wall
from vbus.busconfig import EchoFilterBus
from vbus.wall import BUS_GONE, BUS_GONE_NS

SHORT = ["-i", "virtual", "--wait-ecu-s", "0", "--speed-kmh", "30"]


@pytest.fixture
def saved(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """Every version of the results file written, in order, as a reader sees it."""
    versions: list[dict[str, Any]] = []
    write = plant_results.write_results

    def spy(path: str, data: dict[str, Any], **kw: Any) -> None:
        write(path, data, **kw)
        versions.append(json.loads(Path(path).read_text(encoding="utf-8")))

    monkeypatch.setattr(plant_results, "write_results", spy)
    return versions


def test_results_are_saved_after_every_stop(
    tmp_path: Path, saved: list[dict[str, Any]], capsys: pytest.CaptureFixture[str]
) -> None:
    results = tmp_path / "plant.json"
    argv = [*SHORT, "-c", "saved-each", "--stops", "3", "--pause-s", "0.1"]
    assert plant_cli.main([*argv, "--results", str(results)]) == 0
    capsys.readouterr()
    # After stops 1 and 2 (the run still going), then once at the end.
    assert [len(s["stops"]) for s in saved] == [1, 2, 3]
    assert [s["stop_reason"] for s in saved] == [None, None, "finished"]
    assert all(s["stops"][0]["completed"] for s in saved)
    assert saved[0]["wall"]["frames_tx"] > 0 and saved[0]["wall"]["rx_dropped"] == {}
    assert saved[0]["wall"]["rx_kernel_dropped"] is None  # virtual: not measurable
    assert saved[0]["wall"]["echoes_forgotten"] == 0  # virtual: no echo filter, none awaited
    assert saved[-1] == json.loads(results.read_text(encoding="utf-8"))
    # No temporary file left (the lock file stays: claimed_output_file).
    assert sorted(p.name for p in tmp_path.iterdir()) == [".plant.json.lock", "plant.json"]


class _GrowingDrops:
    """Stands in for vbus.kernel_drops.KernelDrops: 10 more drops at each reading."""

    def __init__(self, bus: object) -> None:
        self._read = 0

    def since_start(self) -> int:
        self._read += 1
        return 10 * self._read


def test_the_saves_between_stops_carry_the_counts_so_far(
    tmp_path: Path,
    saved: list[dict[str, Any]],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    # A bus that gives every frame sent back, marked, as udp_multicast does: the echo filter
    # drops them. Each save reads its counts, and the kernel's drops, as they are then.
    buses: list[EchoFilterBus] = []

    def echoing(_args: object) -> EchoFilterBus:
        buses.append(EchoFilterBus(MulticastLike()))
        return buses[-1]

    monkeypatch.setattr(vbus.cli_common, "open_bus_from_args", echoing)
    monkeypatch.setattr(wall, "KernelDrops", _GrowingDrops)
    argv = [*SHORT, "-c", "saved-counts", "--stops", "2", "--pause-s", "0.1"]
    assert plant_cli.main([*argv, "--results", str(tmp_path / "plant.json")]) == 0
    assert "kernel dropped 20" in capsys.readouterr().err
    # Read for the save after stop 1, then at the end of the run (the final save).
    assert [s["wall"]["rx_kernel_dropped"] for s in saved] == [10, 20]
    dropped = [s["wall"]["own_echoes_dropped"] for s in saved]
    assert len(dropped) == 2 and 0 < dropped[0] < dropped[1] == buses[0].own_echoes_dropped
    assert saved[0]["wall"]["own_echoes_dropped"] <= saved[0]["wall"]["frames_tx"]
    assert [s["wall"]["forged_echoes"] for s in saved] == [0, 0]


def test_a_bus_that_is_gone_ends_the_run_with_the_reason_and_the_finished_stops(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Stop 1 (about a second), then a pause longer than the bus takes to be declared gone.
    monkeypatch.setattr(vbus.cli_common, "open_bus_from_args", lambda _args: GoneAfter("gone", 1.5))
    results = tmp_path / "plant.json"
    argv = [*SHORT, "-c", "gone", "--stops", "2", "--pause-s", str(10 * BUS_GONE_NS / 1e9)]
    rc = plant_cli.main([*argv, "--results", str(results)])
    captured = capsys.readouterr()
    assert rc == 1
    data = json.loads(results.read_text(encoding="utf-8"))
    assert data["stop_reason"] == BUS_GONE
    assert data["stop_detail"].startswith("every receive failed for 2.0 s, last CanOperationError")
    assert len(data["stops"]) == 1 and data["stops"][0]["completed"], data["stops"]
    assert data["wall"]["rx_dropped"]["interface_error"] > 0
    err = captured.err.splitlines()
    assert err[-1].startswith("brake-plant: error: bus gone: every receive failed for 2.0 s")
    assert any(line.startswith(f"{BUS_GONE} (every receive failed") for line in err), err
    assert captured.out.startswith("stop 1: ")


def test_the_results_file_is_never_written_through_a_planted_link(tmp_path: Path) -> None:
    """The temporary file's name cannot be guessed and is created new, never through a
    symlink: links planted at the names the old code used are left alone."""
    import os

    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    target = tmp_path / "plant.json"
    planted = tmp_path / f".plant.json.{os.getpid()}.tmp"
    planted.symlink_to(victim)
    plant_results.write_results(str(target), {"stops": [1, 2]})
    assert victim.read_text() == "precious\n"
    assert planted.is_symlink()
    assert json.loads(target.read_text()) == {"stops": [1, 2]}
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp") and p != planted]
    assert leftovers == []


def test_a_full_disk_under_the_saves_between_stops_does_not_end_the_series(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The saves after stops 1 and 2 fail as on a full disk; room again for the final one.
    results = tmp_path / "plant.json"
    write = plant_results.write_results
    calls: list[int] = []

    def full_then_room(path: str, data: dict[str, Any], **kw: Any) -> None:
        calls.append(len(data["stops"]))
        if len(calls) <= 2:
            raise OSError(28, "No space left on device")
        write(path, data, **kw)

    monkeypatch.setattr(plant_results, "write_results", full_then_room)
    argv = [*SHORT, "-c", "full-disk", "--stops", "3", "--pause-s", "0.1"]
    assert plant_cli.main([*argv, "--results", str(results)]) == 0
    err = capsys.readouterr().err
    assert calls == [1, 2, 3]  # every stop ran, each save was tried
    saved = json.loads(results.read_text(encoding="utf-8"))
    assert [s["completed"] for s in saved["stops"]] == [True, True, True]
    warnings = [line for line in err.splitlines() if "not saved" in line]
    assert len(warnings) == 1 and "No space left on device" in warnings[0], err


def test_an_exception_that_ends_the_run_is_written_with_the_finished_stops(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Besides the error: line and exit 1, --results records the stops finished and a
    # stop_reason, not a run still going ("stop_reason": null).
    real = plant_cli.result_line

    def breaks_at_stop_2(result: Any, *args: Any) -> str:
        if result.index == 2:
            raise ZeroDivisionError("division by zero")
        return real(result, *args)

    monkeypatch.setattr(plant_cli, "result_line", breaks_at_stop_2)
    results = tmp_path / "plant.json"
    argv = [*SHORT, "-c", "raises", "--stops", "3", "--pause-s", "0.1"]
    assert plant_cli.main([*argv, "--results", str(results)]) == 1
    err = capsys.readouterr().err
    data = json.loads(results.read_text(encoding="utf-8"))
    assert (data["stop_reason"], data["stop_detail"]) == ("error", "division by zero")
    assert len(data["stops"]) == 2 and data["stops"][0]["completed"], data["stops"]
    assert [line for line in err.splitlines() if "error:" in line] == [
        "brake-plant: error: division by zero"
    ]


def test_a_failing_final_save_names_the_file_and_what_it_holds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The disk fills after stop 1's save: the final save fails. The error line names the
    # results file (not the temporary file the OSError carries) and what the file holds
    # instead: the save after stop 1, which says the run goes on.
    results = tmp_path / "plant.json"
    write = plant_results.write_results

    def room_then_full(path: str, data: dict[str, Any], **kw: Any) -> None:
        if len(data["stops"]) >= 2:
            raise OSError(28, "No space left on device", str(tmp_path / ".plant.json.1.ab.tmp"))
        write(path, data, **kw)

    monkeypatch.setattr(plant_results, "write_results", room_then_full)
    argv = [*SHORT, "-c", "final-full", "--stops", "2", "--pause-s", "0.1"]
    assert plant_cli.main([*argv, "--results", str(results)]) == 1
    errors = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
    assert errors == [
        f"brake-plant: error: --results {results}: not saved (No space left on device); it "
        'holds this run\'s save after stop 1 ("stop_reason": null), not the end'
    ]
    assert len(json.loads(results.read_text(encoding="utf-8"))["stops"]) == 1


def test_a_run_that_never_began_leaves_the_previous_results_as_they_were(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The bus does not open (no such SocketCAN device, or none at all): nothing ran, so the
    # results of an earlier run at that path stay whole (before, they became an empty error run).
    results = tmp_path / "plant.json"
    earlier = '{"stops": [{"completed": true}], "stop_reason": "finished"}\n'
    results.write_text(earlier, encoding="utf-8")
    argv = ["-i", "socketcan", "-c", "nonexistent-can9", "--wait-ecu-s", "0"]
    assert plant_cli.main([*argv, "--results", str(results)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"brake-plant: the run never began: --results {results} left as it was"
    assert err[-1].startswith("brake-plant: error: ")
    assert results.read_text(encoding="utf-8") == earlier
