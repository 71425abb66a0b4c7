"""Skipped send slots (the plant's late ticks) against frames lost on the bus, on a synthetic log.

The plant's absolute schedule never sends early; a tick more than a period late sends one frame
in place of all the slots due meanwhile and returns to the schedule (:mod:`plant.node`). Such a
slot has no frame of its own, but nothing was lost on the bus: the next frame carries the next
alive counter and the ECU sees a longer gap. A lost frame was sent and never received. The two
logs of a run tell them apart; the twin's bus loss must count only the second.

The log is written with python-can's candump writer and read back through
:func:`tools.study.realtime_timing.read_records`, as a real run's is. No bus is involved.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from tests.helpers.loop_logs import Entry, LoopDelays, add_sample, wheel_speed, write_log
from tools.study import realtime_twin, report_realtime
from tools.study.realtime_timing import (
    Record,
    WindowTiming,
    read_records,
    send_lateness,
    timing_of_window,
)
from tools.study.records import NotReproduced, TwinTiming

US, MS = 1_000, 1_000_000
T = 10 * MS
BASE_NS = 1_000 * 1_000_000_000  # 1000 s: a candump stamp keeps every microsecond exactly
N = 20  # grid slots 0 .. N-1
ON_TIME = 20 * US  # an on-time send: this long after its deadline
FIRST_LATE = 2 * MS  # the window's first send is late
STALL = (5, 6)  # slots due during a stall: the tick at 7.3 T sends one frame for 5, 6 and 7
STALL_SEND = 7 * T + 3 * MS
NEARLY_A_PERIOD = (10, 97 * T // 100)  # slot 10 sent 0.97 T late, just before slot 11's deadline
LOST = 15  # sent, never received by the ECU
WS_DELAY, ECU_LAT, CMD_DELAY = 300 * US, 200 * US, 100 * US
DELAYS = LoopDelays(WS_DELAY, ECU_LAT, CMD_DELAY)


def _send_offsets() -> dict[int, int]:
    """Slot -> send time after BASE_NS, for the slots that have a send of their own."""
    out = {}
    for k in range(N):
        if k in STALL:
            continue
        out[k] = k * T + ON_TIME
    out[0] = FIRST_LATE
    out[7] = STALL_SEND
    out[NEARLY_A_PERIOD[0]] = NEARLY_A_PERIOD[0] * T + NEARLY_A_PERIOD[1]
    return out


def _ws(codec: Codec, counter: int, speed: float = 20.0) -> Frame:
    return wheel_speed(codec, counter, speed / 0.3, speed)


@pytest.fixture
def logs(tmp_path: Path) -> tuple[list[Record], list[Record]]:
    codec = Codec()
    # The pause before the stop sends its last frame (standstill) at the stop's first instant,
    # just before the stop's own first frame; the ECU never got it.
    plant: list[Entry] = [(BASE_NS + FIRST_LATE, _ws(codec, 9, 0.0), False)]
    ecu: list[Entry] = []
    # One alive counter per frame sent, skipped slots or not (the plant counts frames).
    for counter, (k, offset) in enumerate(sorted(_send_offsets().items())):
        ws = _ws(codec, counter)
        add_sample(plant, ecu, codec, BASE_NS + offset, ws, counter, DELAYS, lost=k == LOST)
    write_log(tmp_path / "plant.log", plant)
    write_log(tmp_path / "ecu.log", ecu)
    return read_records(tmp_path / "plant.log", codec), read_records(tmp_path / "ecu.log", codec)


def _window(logs: tuple[list[Record], list[Record]]) -> WindowTiming:
    plant, ecu = logs
    return timing_of_window(plant, ecu, BASE_NS + FIRST_LATE, BASE_NS + (N - 1) * T + ON_TIME, T)


def test_a_stall_is_skipped_slots_and_a_lost_frame_is_a_loss(
    logs: tuple[list[Record], list[Record]],
) -> None:
    w = _window(logs).timing
    sends = len(_send_offsets())
    assert sends == N - len(STALL)
    # The pause's frame is not the stop's: counted neither as sent nor as lost.
    assert w.ws_sent_n == sends
    assert w.ws_skipped == len(STALL)
    assert w.ws_lost == 1
    assert (w.cmd_sent_n, w.cmd_lost) == (sends - 1, 0)
    # At the ECU the stall (3.3 T), the nearly-a-period-late frame (1.97 T) and the lost frame
    # (2 T) each make one gap above 1.5 T: the gap alone does not tell them apart.
    assert w.ws_received.late == 3


def test_lateness_is_measured_from_the_usual_phase_not_from_the_first_send(
    logs: tuple[list[Record], list[Record]],
) -> None:
    times = [BASE_NS + t for _, t in sorted(_send_offsets().items())]
    late, skipped = send_lateness(times, T)
    assert skipped == len(STALL)
    expected = {k: 0 for k in _send_offsets()}
    expected[0] = FIRST_LATE - ON_TIME
    expected[7] = STALL_SEND - 7 * T - ON_TIME  # slot 7's frame, 0.3 T late; 5 and 6 skipped
    expected[NEARLY_A_PERIOD[0]] = NEARLY_A_PERIOD[1] - ON_TIME  # late for 10, not early for 11
    assert late == [expected[k] for k in sorted(expected)]
    w = _window(logs)
    assert w.samples_ns["ws_lateness"] == late
    assert w.timing.ws_lateness.p50_s == 0.0


def test_the_twin_loses_only_what_the_bus_lost_and_says_what_it_leaves_out(
    logs: tuple[list[Record], list[Record]],
) -> None:
    w = _window(logs)
    pooled = realtime_twin.pool_timing([w, w], T)  # two identical stops
    assert (pooled["ws_sent_n"], pooled["ws_lost"], pooled["ws_skipped"]) == (36, 2, 4)
    data = realtime_twin.measured_profile(pooled, "sim-measured-x", seed=1)
    assert data["messages"]["WHEEL_SPEED"]["drop"] == pytest.approx(2 / 36)
    share = realtime_twin.skipped_share(pooled)
    assert (share.skipped, share.slots, share.fraction) == (4, 40, pytest.approx(0.1))
    timing = TwinTiming(
        name="sim-measured-x", period_s=0.01, latency_s=0.0, jitter_s=0.0, jitter_kind="none",
        drop_rate=2 / 36, bus_load=0.0, bus=True, quantize=True, quantized=True, profile=data,
        not_reproduced=NotReproduced(share),
    )  # fmt: skip
    line = report_realtime._profile_line("FBL+PID icy", timing)
    assert "WHEEL_SPEED every 10.000 ms" in line
    assert "bus loss 5.56%" in line
    assert "not reproduced: the 4 of 40 WHEEL_SPEED slots (10.00%) the real plant skipped" in line
