"""Soak (many consecutive stops, stable memory, same seeds same results) and Dask = local."""

from __future__ import annotations

import gc
import json
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest

from tools.campaign.cases import Case, Perturbation, sample
from tools.campaign.criteria import Criteria
from tools.campaign.runner import run_case, run_local
from tools.common.stop import Stop

CRIT = Criteria()
SCENARIOS = [Stop(road="dry", speed_kmh=20.0), Stop(road="icy", speed_kmh=15.0)]


def _soak(n: int, seed: int) -> list[dict[str, object]]:
    # Nominal timing, a new seed per stop: short stops, the whole ECU/plant/bus stack each time.
    cases = [
        Case(f"soak{i}", SCENARIOS[i % 2], Perturbation(loss=0.01), seed + i) for i in range(n)
    ]
    return [run_case(c, CRIT)["metrics"] for c in cases]


def _held_bytes() -> int:
    # What is left after a collection is what the stops themselves keep.
    gc.collect()
    return tracemalloc.get_traced_memory()[0]


@pytest.mark.slow
def test_soak_memory_is_stable_and_results_repeat() -> None:
    # Reduced form of the 1000-stop soak (the full one is a reported measurement).
    _soak(5, 3)
    tracemalloc.start()
    try:
        first = _soak(20, 11)
        after_first = _held_bytes()
        _soak(20, 1000)
        after_second = _held_bytes()
    finally:
        tracemalloc.stop()
    assert after_second - after_first < 64 * 1024, (after_first, after_second)
    assert _soak(20, 11) == first


DASK_SCRIPT = """
import json, sys
import distributed
from tools.campaign.runner import run_dask
from tools.campaign.cases import Case, Perturbation, sample
from tools.common.stop import Stop
from tools.campaign.criteria import Criteria
cases = sample([Stop(road="dry", speed_kmh=30.0)], 4, seed=5)
with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
    with distributed.Client(cluster) as client:
        rows = run_dask(cases, Criteria(), client)
print(json.dumps(rows))
"""


def test_dask_local_cluster_gives_the_local_rows() -> None:
    pytest.importorskip("distributed", reason="Dask distributed is not installed")
    # In a child process: Dask's event-loop threads outlive the client, and the suite's leak
    # check (rightly) fails a test that leaves threads behind.
    proc = subprocess.run(
        [sys.executable, "-c", DASK_SCRIPT],
        capture_output=True,
        text=True,
        timeout=90,
        cwd=Path(__file__).resolve().parents[3],
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    remote = json.loads(proc.stdout.strip().splitlines()[-1])
    local = run_local(sample([Stop(road="dry", speed_kmh=30.0)], 4, seed=5), CRIT, workers=1)
    assert remote == json.loads(json.dumps(local))
