"""A SIGKILL at a random moment costs ``brake-ecu`` at most 100 ms of its log (.log, .asc, .blf).

Measured against a third-party recorder (``python -m can.logger``) on the same udp_multicast bus
in a private network namespace (:mod:`tests.process.sigkill_tail`). What is asserted is the
figure the host cannot spoil: every frame the ECU sent up to 100 ms (the log's reorder horizon
plus its flush period, ``vbus.wall.LOG_HORIZON_S`` + ``LOG_FLUSH_PERIOD_NS``) before the last
frame it is known to have sent is in its log. The time from that last frame to the kill does
not count: a host stall there would hold up the flush as much as it holds up the ECU, and loses
nothing the ECU had handled. The tolerance covers a stall inside the last event's handling
(between the loop's flush check and the send) and the stamps' difference (the ECU stamps a
frame when it builds it, the recorder when it arrives).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.process.sigkill_tail import run_kills, summarise
from vbus.wall import LOG_FLUSH_PERIOD_NS, LOG_HORIZON_S

pytestmark = [pytest.mark.netns, pytest.mark.slow]

BOUND_MS = LOG_HORIZON_S * 1e3 + LOG_FLUSH_PERIOD_NS / 1e6
TOLERANCE_MS = 30.0


def test_a_sigkill_loses_at_most_100_ms_of_the_log(tmp_path: Path) -> None:
    assert BOUND_MS == 100.0
    results = run_kills(tmp_path, [".log", ".asc", ".blf"], kills=2, seed=3)
    print(summarise(results))
    for result in results:
        # The log read back (a torn candump line left out), with the ECU's traffic of the
        # 0.3-1.5 s it ran after STANDBY (some 300 frames a second) in it.
        assert result.logged > 30, result
        assert result.ecu_sent_before_kill > 10, result
        assert result.behind_alive_ms <= BOUND_MS + TOLERANCE_MS, result
