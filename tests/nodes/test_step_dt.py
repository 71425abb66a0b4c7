"""``step_dt="counter"``: the event-triggered dt from the alive counter, not receive time."""

from __future__ import annotations

import random

import pytest

from ecu.config import EcuConfig
from ecu.errors import EcuError
from ecu.node import EcuNode
from tests.nodes.nodekit import MS, Recorder, brake_demand, wheel_speed

PERIOD_NS = 10 * MS
MODULUS = 15


def _steps(step_dt: str, arrivals: list[tuple[int, int]]) -> list[float]:
    """dt of each control step for WHEEL_SPEED (counter, receive time) in ``arrivals``."""
    rec = Recorder(active=True)
    node = EcuNode(EcuConfig(step_dt=step_dt), controller=rec)  # type: ignore[arg-type]
    for k, (counter, t) in enumerate(arrivals):
        node.on_frame(brake_demand(k % MODULUS), t - MS // 2)  # keeps BRAKE_DEMAND alive
        node.on_frame(wheel_speed(counter % MODULUS), t)
        node.settle()
    return [dt for _, dt in rec.calls]


def _jittered(n: int, jitter_ns: int, seed: int = 3) -> list[tuple[int, int]]:
    rng = random.Random(seed)
    return [(k, MS + k * PERIOD_NS + rng.randrange(jitter_ns + 1)) for k in range(n)]


def test_counter_dt_ignores_receive_jitter() -> None:
    # 2 ms uniform release jitter on a 10 ms period: receive-time dt spans 8..12 ms, the
    # counter's is the period on every step, the first one included.
    jittered = _jittered(200, 2 * MS)
    receive = _steps("receive", jittered)
    assert min(receive) < 0.0085 and max(receive) > 0.0115
    assert _steps("counter", jittered) == [0.01] * 200


def test_counter_dt_controller_output_is_the_unjittered_one() -> None:
    # The same frames (same measurements), once on time and once jittered: with the counter the
    # controller sees the same (measurement, dt) sequence, so its output is identical.
    on_time = [(k, MS + k * PERIOD_NS) for k in range(100)]
    assert _steps("counter", _jittered(100, 2 * MS)) == _steps("counter", on_time)
    assert _steps("receive", on_time) == [0.01] * 100


def test_lost_frames_count_their_periods() -> None:
    # Frames 3 and 4 lost: the next arrives with a counter delta of 3, dt = 3 periods, also
    # with its receive time early or late by 2 ms.
    arrivals = [(k, k * PERIOD_NS) for k in range(3)] + [(5, 5 * PERIOD_NS - 2 * MS),
                                                         (6, 6 * PERIOD_NS + 2 * MS)]  # fmt: skip
    assert _steps("counter", arrivals) == pytest.approx([0.01, 0.01, 0.01, 0.03, 0.01])


def test_counter_wraps_modulo_the_dbc_range() -> None:
    arrivals = [(k, k * PERIOD_NS) for k in range(40)]  # the counter wraps at 15 twice
    assert _steps("counter", arrivals) == [0.01] * 40


def test_bad_step_dt_raises() -> None:
    with pytest.raises(EcuError):
        EcuConfig(step_dt="clock")  # type: ignore[arg-type]
