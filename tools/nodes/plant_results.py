"""brake-plant's ``--results`` file: how it is written and what its parts say (the run's
statistics, a save that failed). The file's fields: docs/RESULTS.md."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from typing import Any

from tools.common.output import write_text_atomic
from vbus.errors import one_line
from vbus.wall import WallStats

#: After a save between stops that took d seconds, the next waits until this many times d have
#: passed (:class:`StopSaves`): those saves take at most a twentieth of the run's wall time.
SAVE_GAP_FACTOR = 19.0


def write_results(path: str, data: dict[str, Any], *, parts: list[str] | None = None) -> None:
    """Replace ``path`` with ``json.dumps(data, indent=2)`` atomically
    (:func:`tools.common.output.write_text_atomic`): a reader, or a process killed at any
    moment, sees the old file or the new one whole. ``parts``: that text already made, in
    pieces (:func:`results_parts`), written one after the other. No ``fsync``: saves run while
    the run goes on, where a disk flush could take tens of ms; the rename is atomic for every
    crash of the process, only not for a power cut."""
    text = [json.dumps(data, indent=2)] if parts is None else parts
    write_text_atomic(path, [*text, "\n"], durable=False)


def _nested(text: str, spaces: int) -> str:
    """``text`` (``json.dumps(..., indent=2)``) as a value nested ``spaces`` deep: JSON's
    strings carry no raw newline, so every newline is one of the indentation's."""
    return text.replace("\n", "\n" + " " * spaces)


def results_parts(data: dict[str, Any], encoded_stops: list[str]) -> list[str]:
    """``json.dumps(data, indent=2)`` in pieces, its ``"stops"`` from ``encoded_stops``: each
    stop's text as it stands in the file (with the separator before it), extended here with
    those of ``data["stops"]`` beyond them, so that each stop is encoded once in a run, not at
    every save, and a save of a long run joins no large string."""
    stops = data.get("stops")
    if not isinstance(stops, list) or not data:
        return [json.dumps(data, indent=2)]
    for stop in stops[len(encoded_stops) :]:
        separator = ",\n" if encoded_stops else ""
        encoded_stops.append(separator + "    " + _nested(json.dumps(stop, indent=2), 4))
    keys = list(data)
    at = keys.index("stops")
    # The other keys as they stand in the file, those before "stops" and those after it.
    items = [
        f"  {json.dumps(k)}: {_nested(json.dumps(data[k], indent=2), 2)}"
        for k in keys
        if k != "stops"
    ]
    before, after = items[:at], items[at:]
    texts = encoded_stops[: len(stops)]
    if not texts:
        return ["{\n" + ",\n".join([*before, '  "stops": []', *after]) + "\n}"]
    opening = "{\n" + "".join(b + ",\n" for b in before) + '  "stops": [\n'
    closing = "\n  ]" + "".join(",\n" + a for a in after) + "\n}"
    return [opening, *texts, closing]


def results_text(data: dict[str, Any], encoded_stops: list[str]) -> str:
    """:func:`results_parts` joined: ``json.dumps(data, indent=2)``."""
    return "".join(results_parts(data, encoded_stops))


class StopSaves:
    """The saves of ``--results`` between stops, made by a writer thread at a bounded cost.

    Writing the whole file after every stop costs as much as all the stops so far, and made in
    the run loop it stalled the plant's ``WHEEL_SPEED`` stream that long (past the ECU's
    receive timeout in a long run at a 1 ms period). So a save hands the text to a
    thread that replaces the file (:func:`write_results`), each stop encoded once, by the
    run loop (:func:`results_parts`); the loop goes on at once. A save is due after the first stop,
    then after the first stop once no save is in flight and :data:`SAVE_GAP_FACTOR` times the
    previous save's duration has passed since it ended: the saves take at most a twentieth of
    the run's wall time, however large the file grows. The data handed over must not change
    after (a finished stop's result does not). :meth:`finish` waits for the save in flight:
    the caller's final save, always made, is then the last write.

    Parameters
    ----------
    path
        The ``--results`` file.
    clock
        Seconds, monotonic: each save's duration, and when the next is due.
    """

    def __init__(self, path: str, clock: Callable[[], float] = time.monotonic) -> None:
        self._path, self._clock = path, clock
        self._encoded: list[str] = []  # each stop's text in the file (results_parts)
        self._due_s = -float("inf")
        self._writer: threading.Thread | None = None
        self._failed: tuple[int, OSError] | None = None  # not yet reported
        self._broken: Exception | None = None  # a save's error other than OSError: a bug
        self._lock = threading.Lock()  # the two above, set by the writer, taken by the loop
        self._warned = False  # a failed save has been warned of (once a run)
        self._kept: Exception | None = None  # a broken save, raised after the final one
        #: The stops finished at the last save that reached the file (None: none did).
        self.saved_after: int | None = None

    def due(self) -> bool:
        """Whether a save between stops is to be made now."""
        in_flight = self._writer is not None and self._writer.is_alive()
        return not in_flight and self._clock() >= self._due_s

    def save(self, data: dict[str, Any], stops: int) -> None:
        """Write ``data`` (the run after ``stops`` stops) in the writer thread; encoded here,
        the new stops only (Python code in the writer would hold the interpreter's lock for
        its switch interval, 5 ms, against the run loop; its writes release it)."""
        self.finish()  # (none is in flight when due)
        start_s = self._clock()
        parts = results_parts(data, self._encoded)
        self._writer = threading.Thread(
            target=self._write,
            args=(data, parts, stops, start_s),
            name="brake-plant --results",
            daemon=True,
        )
        self._writer.start()

    def _write(self, data: dict[str, Any], parts: list[str], stops: int, start_s: float) -> None:
        try:
            write_results(self._path, data, parts=parts)
            self.saved_after = stops
        except OSError as exc:
            with self._lock:
                self._failed = (stops, exc)
        except Exception as exc:  # handed to the run loop, which raises it (failure)
            with self._lock:
                self._broken = exc
        finally:
            end_s = self._clock()
            self._due_s = end_s + SAVE_GAP_FACTOR * (end_s - start_s)

    def failure(self) -> tuple[int, OSError] | None:
        """A save that failed since the last call (the stops it held, its error), once; a
        save's error other than an ``OSError`` is raised."""
        with self._lock:
            broken, self._broken = self._broken, None
            failed, self._failed = self._failed, None
        if broken is not None:
            raise broken
        return failed

    def warning(self, *, ended: bool) -> str | None:
        """The warning of a save between stops that failed, the first one a run (later ones,
        or none: None); ``ended``: the run has ended (the final save comes next). A save's
        error other than an ``OSError`` is raised (:meth:`failure`)."""
        failed = self.failure()
        if failed is None or self._warned:
            return None
        self._warned = True
        stops, exc = failed
        then = (
            "the final save is tried now"
            if ended
            else "the stops go on, the next save is tried after a later stop"
        )
        why = exc.strerror or exc
        return f"--results {self._path} not saved after stop {stops} ({why}); {then}"

    def before_final(self) -> tuple[list[int], str | None]:
        """Wait for the save in flight: the stops the file then holds (``[N]``, or ``[]`` if
        no save of this run reached it) and the warning of a failed one (:meth:`warning`); a
        broken one is kept for :meth:`raise_broken`, so that the final save is made first."""
        self.finish()
        try:
            line = self.warning(ended=True)
        except Exception as exc:
            self._kept, line = exc, None
        return ([] if self.saved_after is None else [self.saved_after]), line

    def raise_broken(self) -> None:
        """Raise the broken save :meth:`before_final` kept, if any."""
        if self._kept is not None:
            raise self._kept

    def finish(self) -> None:
        """Wait for the save in flight, if any (its failure stays for :meth:`failure`)."""
        if self._writer is not None:
            self._writer.join()
            self._writer = None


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
