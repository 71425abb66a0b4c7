"""The real-car options on a real bus: brake-plant and brake-ecu over udp_multicast in a
private network namespace, recorded by ``python -m can.logger`` (:mod:`tests.process.real_car`
says what the run must show)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.process.real_car import run_over_udp_multicast

pytestmark = [pytest.mark.netns, pytest.mark.slow]


def test_real_car_stop_over_udp_multicast(tmp_path: Path) -> None:
    print(run_over_udp_multicast(tmp_path))
