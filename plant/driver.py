"""The driver's brake pedal: the master-cylinder pressure the driver demands over time.

A profile is piecewise linear in time. The plant node lands integration steps on its
``breakpoints_s`` (where the slope changes) and, with conventional hydraulics, on the instants
the driver's pressure crosses the held command (``level_crossings_s``), so that on every piece
the wheel pressure is either a constant or the driver's own linear ramp.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from plant.errors import range_checked


class DriverProfile(Protocol):
    """What the plant node needs of a pedal profile (piecewise linear, constant after its last
    breakpoint)."""

    def pressure_at(self, t_s: float) -> float:
        """Driver pressure at time ``t_s`` [bar]."""
        ...

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        """Instants where the profile changes slope, in increasing order."""
        ...

    def is_constant(self, t0_s: float, t1_s: float) -> bool:
        """True if the pressure does not change inside (t0_s, t1_s)."""
        ...

    def level_crossings_s(self, level_bar: float, t0_s: float, t1_s: float) -> tuple[float, ...]:
        """Instants strictly inside (t0_s, t1_s) where a ramp passes ``level_bar``."""
        ...


def _ramp_crossing_s(
    level_bar: float, t_a: float, p_a: float, t_b: float, p_b: float
) -> float | None:
    """Where the linear ramp from (t_a, p_a) to (t_b, p_b) passes ``level_bar`` strictly
    between its ends, or None (a step, a flat piece, a level outside the ramp)."""
    if t_b <= t_a or not (min(p_a, p_b) < level_bar < max(p_a, p_b)):
        return None
    return t_a + (t_b - t_a) * (level_bar - p_a) / (p_b - p_a)


@dataclass(frozen=True, slots=True)
@range_checked(non_negative=("pressure_bar", "ramp_s", "start_s"))
class PanicStop:
    """A panic stop: no pressure until ``start_s``, a linear ramp to ``pressure_bar`` over
    ``ramp_s`` (0 gives a step), then held.

    The default, 150 bar within 0.1 s, is a hard emergency stop; any driver pressure above
    120 bar saturates the 1200 N m actuator at kb = 10 N m/bar, so the ECU (which never
    commands more than the driver asks) may use the paper's full torque.

    Parameters
    ----------
    pressure_bar : float
        Held pedal pressure [bar].
    ramp_s : float
        Rise time from 0 to ``pressure_bar`` [s]; 0 for a step.
    start_s : float
        Time the pedal is hit [s].
    """

    pressure_bar: float = 150.0
    ramp_s: float = 0.1
    start_s: float = 0.0

    def pressure_at(self, t_s: float) -> float:
        """Driver pressure at time ``t_s`` [bar]."""
        if t_s < self.start_s:
            return 0.0
        if self.ramp_s == 0.0 or t_s >= self.start_s + self.ramp_s:
            return self.pressure_bar
        return self.pressure_bar * (t_s - self.start_s) / self.ramp_s

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        """Instants where the profile changes slope; the node lands integration steps on them."""
        return (self.start_s, self.start_s + self.ramp_s)

    def is_constant(self, t0_s: float, t1_s: float) -> bool:
        """True if the pressure does not change inside (t0_s, t1_s)."""
        return t1_s <= self.start_s or t0_s >= self.start_s + self.ramp_s

    def level_crossings_s(self, level_bar: float, t0_s: float, t1_s: float) -> tuple[float, ...]:
        """Instants strictly inside (t0_s, t1_s) where the ramp passes ``level_bar``."""
        end_s = self.start_s + self.ramp_s
        t = _ramp_crossing_s(level_bar, self.start_s, 0.0, end_s, self.pressure_bar)
        return (t,) if t is not None and t0_s < t < t1_s else ()


@dataclass(frozen=True, slots=True)
@range_checked(non_negative=("pressure_bar", "ramp_s", "start_s", "hold_s", "release_s"))
class PressHoldRelease:
    """A driver who presses, holds and releases: 0 until ``start_s``, a linear ramp to
    ``pressure_bar`` over ``ramp_s``, held for ``hold_s``, a linear ramp back to 0 over
    ``release_s``, then 0 (the pedal released). A ramp of 0 s is a step.

    Parameters
    ----------
    pressure_bar : float
        Held pedal pressure [bar].
    ramp_s : float
        Rise time from 0 to ``pressure_bar`` [s].
    start_s : float
        Time the pedal is hit [s].
    hold_s : float
        Time the pressure is held at ``pressure_bar`` [s].
    release_s : float
        Fall time from ``pressure_bar`` back to 0 [s].
    """

    pressure_bar: float = 150.0
    ramp_s: float = 0.1
    start_s: float = 0.0
    hold_s: float = 1.0
    release_s: float = 0.1

    @property
    def breakpoints_s(self) -> tuple[float, ...]:
        """Pedal hit, top of the rise, start of the release, pedal fully released."""
        top = self.start_s + self.ramp_s
        release = top + self.hold_s
        return (self.start_s, top, release, release + self.release_s)

    def pressure_at(self, t_s: float) -> float:
        """Driver pressure at time ``t_s`` [bar]."""
        start, top, release, released = self.breakpoints_s
        if t_s < start or t_s >= released:
            return 0.0
        if t_s < top:
            return self.pressure_bar * (t_s - start) / self.ramp_s
        if t_s < release:
            return self.pressure_bar
        return self.pressure_bar * (released - t_s) / self.release_s

    def is_constant(self, t0_s: float, t1_s: float) -> bool:
        """True if the pressure does not change inside (t0_s, t1_s)."""
        start, top, release, released = self.breakpoints_s
        return t1_s <= start or t0_s >= released or (t0_s >= top and t1_s <= release)

    def level_crossings_s(self, level_bar: float, t0_s: float, t1_s: float) -> tuple[float, ...]:
        """Instants strictly inside (t0_s, t1_s) where a ramp passes ``level_bar``."""
        start, top, release, released = self.breakpoints_s
        p = self.pressure_bar
        found = (
            _ramp_crossing_s(level_bar, start, 0.0, top, p),
            _ramp_crossing_s(level_bar, release, p, released, 0.0),
        )
        return tuple(t for t in found if t is not None and t0_s < t < t1_s)
