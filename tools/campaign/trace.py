"""The plant's trace as the criteria read it: four columns of floats, bounded on a real bus.

:func:`columns` turns :class:`plant.node.TraceSample` objects into the ``(n, 4)`` array the
criteria read (time, car speed, slip, applied pressure); :class:`BoundedTrace` keeps a run's
trace in that form as it comes (32 bytes a sample instead of some 240 for the object, the list
slot included) and at most :data:`TRACE_SAMPLES_MAX` samples of it.

The plant takes one integration step per received frame besides its own (each frame cuts the
integration where it arrives), so on a bus without SecOC a peer flooding consistent
``BRAKE_PRESSURE_CMD`` frames adds a sample per frame, at any rate the bus carries. Past the
bound a sample is not kept but counted (:attr:`BoundedTrace.beyond_limit`): the trace is then
the run's beginning only, and the case is one not judged on its whole trace
(:attr:`tools.campaign.records.WallStats.trace_samples_beyond_limit`), never a pass.
"""

from __future__ import annotations

from array import array

import numpy as np
from numpy.typing import NDArray

from plant.node import TraceSample

#: Samples a :class:`BoundedTrace` keeps at most (8 MB of columns). A genuine stop holds some
#: 1 100 samples a second at the DBC's 10 ms periods (1 ms steps, a cut at every frame and
#: tick), 3 600 at the shortest 1 ms ``WHEEL_SPEED`` period; over the longest stop the plant
#: runs by default (:data:`tools.common.presets.MAX_RUN_S`, ``--max-s``: 30 s) that is 33 000
#: and 108 000: the bound is 8 times the first and more than twice the second.
TRACE_SAMPLES_MAX = 262_144

#: Columns of :func:`columns`.
COLUMNS = ("t_s", "v_m_s", "slip", "applied_pressure_bar")


def columns(samples: list[TraceSample]) -> NDArray[np.float64]:
    """The ``(n, 4)`` array of ``samples``' :data:`COLUMNS` (``n`` = 0 included)."""
    return np.array(
        [(s.t_s, s.v_m_s, s.slip, s.applied_pressure_bar) for s in samples], dtype=np.float64
    ).reshape(-1, 4)


class BoundedTrace:
    """A run's trace as :func:`columns` gives it, its first ``limit`` samples kept
    (:data:`TRACE_SAMPLES_MAX` by default) and the rest counted (module docstring). ``append``
    is the plant's trace sink."""

    def __init__(self, limit: int | None = None) -> None:
        if limit is None:
            limit = TRACE_SAMPLES_MAX
        if limit < 0:
            raise ValueError(f"limit must be >= 0, not {limit}")
        self._limit = limit
        self._data = array("d")
        #: Samples given past the limit, not kept.
        self.beyond_limit = 0

    def __len__(self) -> int:
        """The samples kept."""
        return len(self._data) // len(COLUMNS)

    @property
    def nbytes(self) -> int:
        """Bytes the kept samples take."""
        return self._data.itemsize * len(self._data)

    def append(self, sample: TraceSample) -> None:
        """Keep ``sample`` if fewer than the limit are, else count it."""
        if len(self._data) >= self._limit * len(COLUMNS):
            self.beyond_limit += 1
            return
        self._data.extend((sample.t_s, sample.v_m_s, sample.slip, sample.applied_pressure_bar))

    def columns(self) -> NDArray[np.float64]:
        """The kept samples as :func:`columns` gives them (a copy)."""
        return np.array(self._data, dtype=np.float64).reshape(-1, len(COLUMNS))
