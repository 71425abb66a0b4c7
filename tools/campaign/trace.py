"""The plant's trace as the criteria read it: four columns of floats, bounded on a real bus.

:class:`BoundedTrace` is the plant's trace sink in every campaign: it keeps each
:class:`plant.node.TraceSample` as the four floats the criteria read (time, car speed, slip,
applied pressure; 32 bytes a sample instead of some 240 for the object, the list slot
included), and gives them as an ``(n, 4)`` array. On the bus target it keeps at most
:data:`TRACE_SAMPLES_MAX` samples; in simulated time (``limit=None``) the run's length bounds
the trace: the plant ends a stop after its ``max_s`` of simulated time.

The plant takes one integration step per received frame besides its own (each frame cuts the
integration where it arrives), so on a bus without SecOC a peer flooding consistent
``BRAKE_PRESSURE_CMD`` frames adds a sample per frame, at any rate the bus carries. Past the
bound a sample is not kept but counted (:attr:`BoundedTrace.beyond_limit`): the trace is then
the run's beginning only, and the case is one not judged on its whole trace
(:attr:`tools.campaign.records.WallStats.trace_samples_beyond_limit`), never a pass.
"""

from __future__ import annotations

import sys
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

#: Columns of :meth:`BoundedTrace.columns`.
COLUMNS = ("t_s", "v_m_s", "slip", "applied_pressure_bar")


class BoundedTrace:
    """A run's trace as the :data:`COLUMNS` of its samples, the first ``limit`` kept (the bus
    target's :data:`TRACE_SAMPLES_MAX`; ``None``: all) and the rest counted (module docstring).
    ``append`` is the plant's trace sink."""

    def __init__(self, limit: int | None) -> None:
        if limit is not None and limit < 0:
            raise ValueError(f"limit must be >= 0 or None, not {limit}")
        # Floats kept at most: the check of every append is one comparison.
        self._capacity = sys.maxsize if limit is None else limit * len(COLUMNS)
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
        if len(self._data) >= self._capacity:
            self.beyond_limit += 1
            return
        self._data.extend((sample.t_s, sample.v_m_s, sample.slip, sample.applied_pressure_bar))

    def columns(self) -> NDArray[np.float64]:
        """The kept samples, an ``(n, 4)`` array of :data:`COLUMNS` (``n`` = 0 included; a
        copy)."""
        return np.array(self._data, dtype=np.float64).reshape(-1, len(COLUMNS))
