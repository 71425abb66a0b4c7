"""brake-plant's ``--results`` file: how it is written and what its parts say (the run's
statistics, a save that failed). The file's fields: docs/RESULTS.md."""

from __future__ import annotations

import json
from typing import Any

from tools.common.output import write_text_atomic
from vbus.errors import one_line
from vbus.wall import WallStats


def write_results(path: str, data: dict[str, Any]) -> None:
    """Replace ``path`` with ``data`` atomically (:func:`tools.common.output.write_text_atomic`):
    a reader, or a process killed at any moment, sees the old file or the new one whole. No
    ``fsync``: this runs between two events of the run (after each stop), where a disk flush
    could stall the loop for tens of ms; the rename is atomic for every crash of the process,
    only not for a power cut."""
    write_text_atomic(path, json.dumps(data, indent=2) + "\n", durable=False)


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
