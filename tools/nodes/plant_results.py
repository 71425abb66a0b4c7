"""brake-plant's ``--results`` file: how it is written and what its parts say (the run's
statistics, a save that failed). The file's fields: docs/RESULTS.md."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

from tools.common.output import write_text_atomic
from vbus.errors import one_line
from vbus.wall import WallStats

#: After a save between stops that took d seconds, the next waits until this many times d have
#: passed (:class:`StopSaves`): those saves take at most a twentieth of the run's wall time.
SAVE_GAP_FACTOR = 19.0


def write_results(
    path: str, data: dict[str, Any], *, encoded_stops: list[str] | None = None
) -> None:
    """Replace ``path`` with ``data`` atomically (:func:`tools.common.output.write_text_atomic`):
    a reader, or a process killed at any moment, sees the old file or the new one whole. No
    ``fsync``: this runs between two events of the run (after each stop), where a disk flush
    could stall the loop for tens of ms; the rename is atomic for every crash of the process,
    only not for a power cut. ``encoded_stops``: ``json.dumps(stop, indent=2)`` of the first
    stops of ``data["stops"]``, in order (:class:`StopSaves` keeps them; extended here with the
    rest); the text written is ``json.dumps(data, indent=2)`` either way."""
    text = (
        json.dumps(data, indent=2) if encoded_stops is None else results_text(data, encoded_stops)
    )
    write_text_atomic(path, text + "\n", durable=False)


def _nested(text: str, spaces: int) -> str:
    """``text`` (``json.dumps(..., indent=2)``) as a value nested ``spaces`` deep: JSON's
    strings carry no raw newline, so every newline is one of the indentation's."""
    return text.replace("\n", "\n" + " " * spaces)


def results_text(data: dict[str, Any], encoded_stops: list[str]) -> str:
    """``json.dumps(data, indent=2)``, its ``"stops"`` from ``encoded_stops`` (the stops' own
    ``json.dumps(stop, indent=2)``, extended with those of ``data["stops"]`` beyond them):
    each stop is encoded once in a run, not at every save."""
    stops = data.get("stops")
    if not isinstance(stops, list) or not data:
        return json.dumps(data, indent=2)
    encoded_stops.extend(json.dumps(stop, indent=2) for stop in stops[len(encoded_stops) :])
    parts = []
    for key, value in data.items():
        if key == "stops":
            texts = encoded_stops[: len(stops)]
            body = (
                "[\n" + ",\n".join("    " + _nested(t, 4) for t in texts) + "\n  ]"
                if texts
                else "[]"
            )
        else:
            body = _nested(json.dumps(value, indent=2), 2)
        parts.append(f"  {json.dumps(key)}: {body}")
    return "{\n" + ",\n".join(parts) + "\n}"


class StopSaves:
    """The saves of ``--results`` between stops, at a bounded cost.

    Writing the whole file after every stop costs as much as all the stops so far, and stalls
    the run loop (the plant's ``WHEEL_SPEED`` stream) that long. So each stop is encoded once
    (:func:`results_text`), and a save is due after the first stop, then after the first stop
    once :data:`SAVE_GAP_FACTOR` times the previous save's duration (its encoding included)
    has passed since it ended: the saves between stops take at most a twentieth of the run's
    wall time. Two saves in a row that took longer than ``stall_max_s`` end the saves between
    stops (:attr:`stalling`): another would stall the loop as long or longer (one alone may be
    a host's preemption during it, which the next save does not meet). The final save is the
    caller's, always made.

    Parameters
    ----------
    path
        The ``--results`` file.
    stall_max_s
        The longest stall of the run loop a save between stops may cause [s].
    clock
        Seconds, monotonic: each save's duration, and when the next is due.
    """

    def __init__(
        self, path: str, stall_max_s: float, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._path, self._stall_max_s, self._clock = path, stall_max_s, clock
        self._encoded: list[str] = []
        self._due_s = -float("inf")
        #: The duration of the save that ended the saves between stops [s]; None: none did.
        self.stalling: float | None = None
        self._slow_in_a_row = 0  # saves longer than stall_max_s since the last quicker one

    def due(self) -> bool:
        """Whether a save between stops is to be made now."""
        return self.stalling is None and self._clock() >= self._due_s

    def save(self, data: Callable[[], dict[str, Any]]) -> None:
        """Write ``data()`` (raises the save's ``OSError``); its duration sets the next one's
        due time."""
        start_s = self._clock()
        try:
            write_results(self._path, data(), encoded_stops=self._encoded)
        finally:
            end_s = self._clock()
            self._due_s = end_s + SAVE_GAP_FACTOR * (end_s - start_s)
            slow = end_s - start_s > self._stall_max_s
            self._slow_in_a_row = self._slow_in_a_row + 1 if slow else 0
            if self._slow_in_a_row >= 2:
                self.stalling = end_s - start_s


def unsaved_line(path: str, exc: OSError, saved: list[int]) -> str:
    """The final save of ``--results`` failed: why, and what the file holds instead (this run's
    last save, after ``saved[0]`` stops, which says ``"stop_reason": null``, or none)."""
    why = exc.strerror or one_line(exc)  # (not the temporary file's name the OSError carries)
    held = (
        f'it holds this run\'s save after stop {saved[0]} ("stop_reason": null), not the end'
        if saved
        else "no save of this run reached it"
    )
    return f"--results {path}: not saved ({why}); {held}"


def wall_summary(stats: WallStats) -> dict[str, Any]:
    """The runner's statistics as the results file gives them."""
    return {
        "ticks": stats.ticks,
        "late_ticks": stats.late_ticks,
        "lateness_p50_ms": stats.lateness_percentile_ns(50) / 1e6,
        "lateness_p99_ms": stats.lateness_percentile_ns(99) / 1e6,
        "frames_rx": stats.frames_rx,
        "frames_tx": stats.frames_tx,
        "tx_errors": stats.tx_errors,
        "own_echoes_dropped": stats.own_echoes_dropped,
        "forged_echoes": stats.forged_echoes,
        "echoes_forgotten": stats.echoes_forgotten,  # never echoed (vbus.wall)
        "rx_unstamped": stats.rx_unstamped,
        "rx_dropped": dict(sorted(stats.rx_dropped.items())),
        "drained_frames": stats.drained_frames,
        # Frames waiting on the bus at the end, logged, not given to the plant (vbus.wall).
        "rx_drained_at_stop": stats.rx_drained_at_stop,
        # Frames the kernel dropped at the bus's socket (null: not measurable on the interface).
        "rx_kernel_dropped": stats.rx_kernel_dropped,
        # Only when the log failed (vbus.wall, "A log that fails"): why, and what it lacks.
        **(
            {"log_error": stats.log_error, "log_unwritten": stats.log_unwritten}
            if stats.log_error
            else {}
        ),
        # Only when the log held its most records (vbus.log.REORDER_MAX_PENDING).
        **({"log_written_early": stats.log_written_early} if stats.log_written_early else {}),
    }
