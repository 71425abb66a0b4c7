"""The one replica rule every tool that replicates a stop shares: replica k of N starts k/N of
the period after the pedal (rounded down), its noise seed and its bus seed k further, and is
named ``<key>_rep<k>of<N>``; an index outside ``[0, N)`` is refused."""

from __future__ import annotations

import pickle
from dataclasses import dataclass

import pytest

from tools.common.replica import NO_SHIFT, StartShift, StopReplica


@dataclass(frozen=True, slots=True)
class _Named(StopReplica):
    """A tool's replica record: the run it replicates first, by position."""

    name: str


def test_replica_k_of_n_is_shifted_k_over_n_of_the_period_and_seeded_k_further() -> None:
    for k in range(3):
        replica = _Named("run", index=k, count=3)
        shift = replica.start_shift(10_000_000)
        assert shift == StartShift(k * 10_000_000 // 3, k)
        assert replica.bus_seed(7) == 7 + k
        assert replica.replica_key("run") == f"run_rep{k}of3"
    assert _Named("run", index=0, count=3).start_shift(10_000_000) == NO_SHIFT
    assert _Named("run", index=2, count=3).start_shift(10_000_000).schedule_offset_ns == 6_666_666


def test_an_index_out_of_range_or_a_period_not_positive_is_refused() -> None:
    for index, count in ((-1, 2), (2, 2), (0, 0)):
        with pytest.raises(ValueError, match=f"replica {index} of {count}: out of range"):
            _Named("run", index=index, count=count)
    with pytest.raises(ValueError, match="period_ns must be positive, got 0"):
        _Named("run", index=0, count=1).start_shift(0)


def test_a_replica_record_crosses_to_a_worker_whole() -> None:
    replica = _Named("run", index=1, count=2)
    assert pickle.loads(pickle.dumps(replica)) == replica
