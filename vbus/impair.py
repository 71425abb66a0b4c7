"""What the simulated bus does to one message's frames: loss, duplicates, delay.

One `Impairment` per message, each with its own random stream seeded from the run's seed and
the message name, so adding traffic on one message never changes the draws of another.
"""

import random
from statistics import NormalDist

from .timing import MessageProfile

__all__ = ["Impairment", "message_rng"]


def message_rng(seed: int, name: str) -> random.Random:
    """A random stream for ``name`` in a run with ``seed``.

    Seeding `random.Random` from a str hashes it with SHA-512, so the stream does not depend on
    ``PYTHONHASHSEED`` (unlike ``hash(name)``).
    """
    return random.Random(f"vbus:{seed}:{name}")


class Impairment:
    """Loss (independent and Gilbert–Elliott), duplicates and release delay of one message.

    Parameters
    ----------
    profile : MessageProfile
        The message's timing.
    rng : random.Random
        Its own random stream.
    """

    __slots__ = ("_bad", "_cdf_hi", "_cdf_lo", "_empirical", "_normal", "profile", "rng")

    def __init__(self, profile: MessageProfile, rng: random.Random) -> None:
        self.profile = profile
        self.rng = rng
        self._bad = False
        jitter = profile.jitter
        self._normal: NormalDist | None = None
        self._cdf_lo = self._cdf_hi = 0.0
        if jitter.active and jitter.kind == "normal":
            self._normal = NormalDist(jitter.bound_ns / 2, jitter.sigma_ns)
            self._cdf_lo = self._normal.cdf(0.0)
            self._cdf_hi = self._normal.cdf(float(jitter.bound_ns))
        # Empirical: its inverse CDF (Jitter.quantile_ns), or None for the other kinds.
        self._empirical = (
            jitter.quantile_ns if jitter.active and jitter.kind == "empirical" else None
        )

    @property
    def in_burst(self) -> bool:
        """True while the Gilbert–Elliott chain is in its bad state."""
        return self._bad

    def lost(self) -> bool:
        """Step the loss model once for one frame; True if that frame is lost."""
        profile = self.profile
        burst = profile.burst
        lost = False
        if burst is not None:
            # Transition first, then loss in the new state: a bad sojourn (burst) then lasts a
            # geometric number of frames with mean 1 / p_exit.
            if self._bad:
                self._bad = self.rng.random() >= burst.p_exit
            else:
                self._bad = self.rng.random() < burst.p_enter
            lost = self._bad and self.rng.random() < burst.loss
        if profile.drop and self.rng.random() < profile.drop:
            lost = True
        return lost

    def copies(self) -> int:
        """How many times a frame that was not lost goes on the bus: 1, or 2 when duplicated."""
        dup = self.profile.duplicate
        return 2 if dup and self.rng.random() < dup else 1

    def delay_ns(self) -> int:
        """Latency plus one jitter draw, in ns (never below the latency, never above + bound)."""
        profile = self.profile
        jitter = profile.jitter
        if not jitter.active:
            return profile.latency_ns
        empirical = self._empirical
        if empirical is not None:
            # The table's inverse CDF at one draw u in [0, 1) per frame; every value lies
            # between two table values, so 0 <= J <= table[-1] = bound.
            extra = empirical(self.rng.random())
        elif self._normal is None:
            extra = self.rng.randint(0, jitter.bound_ns)
        else:
            # Inverse-CDF sampling of the truncated normal: exact, and one draw per frame
            # whatever sigma is (rejection sampling would loop for a wide sigma).
            u = self._cdf_lo + (self._cdf_hi - self._cdf_lo) * self.rng.random()
            u = min(max(u, 1e-300), 1.0 - 1e-16)
            extra = min(max(round(self._normal.inv_cdf(u)), 0), jitter.bound_ns)
        return profile.latency_ns + extra
