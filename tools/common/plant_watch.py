r"""What a plant on a real bus watches besides the physics, shared by ``brake-plant``
(:mod:`tools.nodes.stop_series`, :mod:`tools.nodes.plant_cli`) and ``brake-jitter --target
bus`` (:mod:`tools.campaign.bus`): who held the brake, whether the plant kept its own schedule,
and whether another sender used the plant's ids.

- :class:`ControlTimes`: a trace sink that splits a stop's time into the time the ECU's
  command set the pressure and the time the hydraulics followed the driver because no valid
  command held (the ECU absent, silent, restarting or late).
- :func:`schedule_late`: the rule by which the plant's own sending was too late for a run to be
  a measurement at the timing it describes: the :data:`LATE_PERCENTILE`\ th percentile of its
  tick lateness above :data:`LATE_SHARE_OF_PERIOD` of the ``WHEEL_SPEED`` period (2.5 ms at the
  DBC's 10 ms). A host or a flood that delays the plant's own frames adds a jitter of that size
  to the ECU's inputs: a case injecting 0 ms of jitter is then no 0 ms measurement. The 90th,
  not the 99th: a stop of a few hundred ticks has a p99 of its two or three worst, which a
  host's lone stalls set; a tenth of the ticks late is the schedule itself late.
"""

from __future__ import annotations

from plant.node import PlantNode, TraceSample

#: The share of the ``WHEEL_SPEED`` period the plant's tick lateness at
#: :data:`LATE_PERCENTILE` may reach (:func:`schedule_late`).
LATE_SHARE_OF_PERIOD = 0.25
#: The percentile of the plant's tick lateness judged (:func:`schedule_late`).
LATE_PERCENTILE = 90


def schedule_late(lateness_p90_ns: int, wheel_speed_period_ns: int) -> bool:
    """True if the plant's sends were too late for its schedule: the :data:`LATE_PERCENTILE`
    of its tick lateness above :data:`LATE_SHARE_OF_PERIOD` of the ``WHEEL_SPEED`` period
    (module docstring)."""
    return lateness_p90_ns > LATE_SHARE_OF_PERIOD * wheel_speed_period_ns


def schedule_late_detail(lateness_p90_ns: int, wheel_speed_period_ns: int) -> str:
    """The words of a late schedule: the p90 against the bound it passed."""
    bound_ms = LATE_SHARE_OF_PERIOD * wheel_speed_period_ns / 1e6
    return (
        f"the plant's own tick lateness p{LATE_PERCENTILE} {lateness_p90_ns / 1e6:.2f} ms, above "
        f"{bound_ms:g} ms (a quarter of its {wheel_speed_period_ns / 1e6:g} ms WHEEL_SPEED "
        "period): its frames went out late"
    )


def foreign_frames_detail(count: int, echoes_forgotten: int = 0) -> str:
    """The words of ``count`` frames received on the ids the plant sends; ``echoes_forgotten``:
    the echoes the runner's echo filter forgot (``vbus.wall.WallStats.echoes_forgotten``, a
    flood), after which an own echo that still comes is delivered as a stranger's frame."""
    if not echoes_forgotten:
        return (
            f"{count} frames on the ids the plant sends came from another sender (a bus "
            "conflict or a spoofer): the ECU did not see the plant's frames alone"
        )
    return (
        f"{count} frames on the ids the plant sends were no echo awaited: another sender's (a "
        "bus conflict or a spoofer), or some of them the plant's own echoes that came back "
        f"after the runner forgot {echoes_forgotten} (a flood)"
    )


class ControlTimes:
    """A stop's time split by who set the wheel pressure, fed the plant's trace.

    Each integration step is judged at its midpoint (where the plant's segments cut it): no
    valid command held there (:meth:`plant.node.PlantNode.command_active` false) adds to
    :attr:`driver_fallback_s`, the ECU controlling (:meth:`plant.node.PlantNode.ecu_controls`)
    adds to :attr:`ecu_control_s`; the rest the ECU handed the brake back to the driver.
    :meth:`bind` the node before its first step.
    """

    def __init__(self) -> None:
        #: Time the hydraulics followed the driver because no valid command held [s].
        self.driver_fallback_s = 0.0
        #: Time the ECU's command set the pressure [s].
        self.ecu_control_s = 0.0
        self._node: PlantNode | None = None
        self._last_t_s = 0.0

    def bind(self, node: PlantNode) -> None:
        """Judge the steps against ``node``'s commands."""
        self._node = node

    def __call__(self, sample: TraceSample) -> None:
        node = self._node
        assert node is not None, "ControlTimes fed before bind()"
        mid_ns = round(0.5 * (self._last_t_s + sample.t_s) * 1e9)
        step_s = sample.t_s - self._last_t_s
        if not node.command_active(mid_ns):
            self.driver_fallback_s += step_s
        elif node.ecu_controls(mid_ns):
            self.ecu_control_s += step_s
        self._last_t_s = sample.t_s
