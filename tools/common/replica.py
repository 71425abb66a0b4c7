"""Replicas of a stop: the same stop run N times, from N instants of the bus schedule.

What a real car does not control about the start of a stop is when the pedal falls in the bus
schedule and the accelerometer's noise (:class:`StartShift`). A tool that replicates a stop
(the study's real-car cells, ``brake-jitter --replicas``) runs replica k of N by one rule
(:class:`StopReplica`): the plant's schedules k/N of the ``WHEEL_SPEED`` period after the
pedal, the accelerometer's noise seed and the bus's seed k further. Replica 0 is the unshifted
run (:data:`NO_SHIFT`).
"""

from __future__ import annotations

import dataclasses

from plant.config import PlantConfig

#: The most replicas of one run a tool asks for (each is one more run of every case or cell).
MAX_REPLICAS = 100


@dataclasses.dataclass(frozen=True, slots=True)
class StartShift:
    """What a real car does not control about the start of a stop: when the pedal falls in the
    bus schedule, and the accelerometer's noise.

    Parameters
    ----------
    schedule_offset_ns
        Every schedule of the plant (``PlantConfig``'s ``*_phase_ns``) starts this long after
        the pedal (the pedal stays at t = 0, where the distance is counted from), so the first
        frames come that much later after it [ns]; >= 0.
    noise_seed_offset
        Added to the accelerometer's default noise seed; >= 0.

    The default shifts nothing: the plant is the unshifted one, field for field.
    """

    schedule_offset_ns: int = 0
    noise_seed_offset: int = 0

    def __post_init__(self) -> None:
        for name in ("schedule_offset_ns", "noise_seed_offset"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {value!r}")

    def apply(self, plant_config: PlantConfig) -> PlantConfig:
        """``plant_config`` with the shift (itself when there is none)."""
        if self == NO_SHIFT:
            return plant_config
        phases = {
            f.name: getattr(plant_config, f.name) + self.schedule_offset_ns
            for f in dataclasses.fields(plant_config)
            if f.name.endswith("_phase_ns")
        }
        accelerometer = plant_config.accelerometer
        seeded = dataclasses.replace(
            accelerometer, seed=accelerometer.seed + self.noise_seed_offset
        )
        return dataclasses.replace(plant_config, accelerometer=seeded, **phases)


NO_SHIFT = StartShift()
"""The stop as every tool starts it: frames from the pedal on, the default noise seed."""


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class StopReplica:
    """Replica ``index`` of ``count`` of a stop, by the rule of every tool that replicates one
    (module docstring). A tool's replica record subclasses it with the run it replicates (its
    first field, given by position; ``index`` and ``count`` are given by name).

    Raises
    ------
    ValueError
        ``index`` not in ``[0, count)``.
    """

    index: int
    count: int

    def __post_init__(self) -> None:
        if not 0 <= self.index < self.count:
            raise ValueError(f"replica {self.index} of {self.count}: out of range")

    def replica_key(self, key: str) -> str:
        """``<key>_rep<index>of<count>``: the replica's key beside the run's ``key``."""
        return f"{key}_rep{self.index}of{self.count}"

    def start_shift(self, period_ns: int) -> StartShift:
        """The plant's start when ``WHEEL_SPEED`` comes every ``period_ns``: its schedules
        ``index``/``count`` of that period after the pedal (rounded down to the nanosecond),
        the accelerometer's seed ``index`` further (replica 0: :data:`NO_SHIFT`).

        Raises
        ------
        ValueError
            ``period_ns`` not positive.
        """
        if period_ns <= 0:
            raise ValueError(f"period_ns must be positive, got {period_ns}")
        return StartShift(
            schedule_offset_ns=self.index * period_ns // self.count, noise_seed_offset=self.index
        )

    def bus_seed(self, seed: int) -> int:
        """The seed of the replica's bus draws: the run's ``seed``, ``index`` further."""
        return seed + self.index
