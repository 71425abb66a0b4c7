"""An unsynchronised SecOC receiver's resynchronisation is rationed in node time
(:class:`dbc.secoc.FreshnessReceiver`): frames anyone can send (CRC-valid, a guessed MAC) cost
it at most 2 1/8 MACs each plus 64 per 100 ms window, where every one of them cost 65; and the
genuine sender still resynchronises: at its first frame once the budget is whole (at most a
window and one period after the forged frames stop), and by its probes while they go on.

The MACs are counted where every MAC starts, the copy of the receiver's keyed CMAC context.
"""

from __future__ import annotations

import random
from typing import Any

from dbc.frame import Frame
from dbc.secoc import (
    RESYNC_ATTEMPTS,
    RESYNC_WINDOW_NS,
    FreshnessReceiver,
    FreshnessTransmitter,
    SecOcContext,
)
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.supervision import Reason
from plant.config import PlantConfig
from plant.node import PlantNode
from tests.nodes.nodekit import CODEC, MS, Recorder, brake_demand, command

KEY = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
FLOOD_FRAMES = 1000
FLOOD_GAP_NS = MS // 2  # 2000 forged frames a second: half a 500 kbit/s bus's capacity
PERIOD_NS = 10 * MS  # the genuine BRAKE_PRESSURE_CMD's
# Per forged frame at most: the reconstructed value, the probe, an eighth of the probes' CMAC.
MACS_PER_FRAME = 2 + 1 / 8


class _CountingCmac:
    """Stands in for a receiver's keyed CMAC context: counts the MACs computed on copies."""

    def __init__(self, keyed: Any) -> None:
        self.keyed = keyed
        self.macs = 0

    def copy(self) -> Any:
        self.macs += 1
        return self.keyed.copy()


def _counted(receiver: FreshnessReceiver) -> _CountingCmac:
    counting = _CountingCmac(receiver._keyed)
    receiver._keyed = counting  # type: ignore[assignment]
    return counting


def _forged(frame: Frame, rng: random.Random) -> Frame:
    """``frame`` (CRC valid over bytes 0..3) with a random truncated freshness and MAC."""
    return Frame(frame.arbitration_id, frame.data[:4] + rng.randbytes(4), frame.is_extended_id)


def _budget_bound(frames: int, gap_ns: int) -> float:
    """The most MACs per frame a flood of ``frames`` ``gap_ns`` apart may cost (class doc)."""
    searches = (frames - 1) * gap_ns // RESYNC_WINDOW_NS + 1
    return MACS_PER_FRAME + RESYNC_ATTEMPTS * searches / frames


def test_a_plant_with_no_ecu_pays_about_two_macs_per_forged_command() -> None:
    # While the plant waits for its ECU, a flood of forged commands costs at most the budget
    # (about two MACs a frame): one resync search a window, not one a frame.
    plant = PlantNode(PlantConfig(), secoc=SecOcContext(KEY))
    assert plant.secoc is not None
    counting = _counted(plant.secoc.receiver(CODEC.secoc_spec("BRAKE_PRESSURE_CMD")))  # type: ignore[arg-type]
    rng = random.Random(1)
    for i in range(FLOOD_FRAMES):
        plant.on_frame(_forged(command(i % 15, 100.0), rng), (i + 1) * FLOOD_GAP_NS)
    per_frame = counting.macs / FLOOD_FRAMES
    assert 1.0 <= per_frame <= _budget_bound(FLOOD_FRAMES, FLOOD_GAP_NS), per_frame
    rejected = plant.rejected
    assert rejected["auth"] + rejected["resync"] == FLOOD_FRAMES and plant.commands_accepted == 0
    # One search a window (0.5 s: 5 windows, the first at once), every other frame refused.
    assert rejected["auth"] == FLOOD_FRAMES * FLOOD_GAP_NS // RESYNC_WINDOW_NS


def test_an_ecu_with_no_plant_pays_about_two_macs_per_forged_demand() -> None:
    ecu = EcuNode(EcuConfig(), controller=Recorder(), secoc=SecOcContext(KEY))
    assert ecu.secoc is not None
    counting = _counted(ecu.secoc.receiver(CODEC.secoc_spec("BRAKE_DEMAND")))  # type: ignore[arg-type]
    rng = random.Random(2)
    for i in range(FLOOD_FRAMES):
        ecu.on_frame(_forged(brake_demand(i % 15), rng), (i + 1) * FLOOD_GAP_NS)
    per_frame = counting.macs / FLOOD_FRAMES
    assert 1.0 <= per_frame <= _budget_bound(FLOOD_FRAMES, FLOOD_GAP_NS), per_frame
    refused = ecu.rejected[Reason.RESYNC]
    assert ecu.rejected[Reason.AUTH] + refused == ecu.auth_failures == FLOOD_FRAMES
    assert refused == FLOOD_FRAMES - FLOOD_FRAMES * FLOOD_GAP_NS // RESYNC_WINDOW_NS


def _receiver_and_sender(key: bytes = KEY) -> tuple[FreshnessReceiver, FreshnessTransmitter]:
    """A new receiver and a sender that ran on 5000 values (beyond the 256 bridged)."""
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    return FreshnessReceiver(spec, key), FreshnessTransmitter(spec, key, latest=5000)


def _genuine(tx: FreshnessTransmitter, counter: int) -> bytes:
    frame = tx.secure(command(counter % 15, 80.0))
    assert frame is not None
    return frame.data


def _first_accepted_ns(
    rx: FreshnessReceiver, tx: FreshnessTransmitter, start_ns: int, forged_at: set[int]
) -> int:
    """Genuine frames every :data:`PERIOD_NS` from ``start_ns``, a forged one at each time of
    ``forged_at`` (before the genuine one of that instant); the genuine one's time that first
    verified."""
    rng = random.Random(3)
    plain = command(0, 0.0)
    for k in range(10_000):
        t = start_ns + k * PERIOD_NS
        for forged in sorted(f for f in forged_at if t - PERIOD_NS < f <= t):
            assert not rx.accept(_forged(plain, rng).data, forged)
        if rx.accept(_genuine(tx, k), t):
            return t
    raise AssertionError("never resynchronised")


def test_the_genuine_sender_resynchronises_within_a_window_and_a_period_after_a_burst() -> None:
    # A burst of 401 forged frames, 1 ms apart, the last at 400 ms, takes a search at 0, 100,
    # ..., 400 ms: the budget is whole again at 500 ms. Every phase of the genuine sender.
    burst_end_ns = 400 * MS
    burst = set(range(0, burst_end_ns + 1, MS))
    delays_ns = []
    for phase_ns in range(MS, PERIOD_NS + 1, 3 * MS):
        rx, tx = _receiver_and_sender()
        accepted_ns = _first_accepted_ns(rx, tx, burst_end_ns + phase_ns, burst)
        delays_ns.append(accepted_ns - burst_end_ns)
        assert rx.synchronised and rx.latest > 5000
    # Before the first genuine frame finds the budget whole, only a probe (1/64) can hit.
    assert max(delays_ns) <= RESYNC_WINDOW_NS + PERIOD_NS, delays_ns
    # Without the burst: the first genuine frame, at once (the search of the old receiver).
    rx, tx = _receiver_and_sender()
    assert _first_accepted_ns(rx, tx, 0, set()) == 0


def test_forged_frames_timed_to_take_every_search_delay_the_sender_only_by_its_probes() -> None:
    # One forged frame at each instant the budget is whole again (every 100 ms: 10 a second)
    # takes every search; each genuine frame in between tries one drawn upper part, so the
    # frames to resynchronise are geometric, p = 1/64: mean 64 (standard error 64/sqrt(30) =
    # 11.7 over the 30 keys below; tolerance 4 of them), P(more than 600) = 7.6e-5 each.
    frames = []
    for seed in range(30):
        key = random.Random(seed).randbytes(16)
        rx, tx = _receiver_and_sender(key)
        forged = set(range(0, 10_000 * PERIOD_NS, RESYNC_WINDOW_NS))
        accepted_ns = _first_accepted_ns(rx, tx, MS, forged)
        frames.append((accepted_ns - MS) // PERIOD_NS + 1)
        assert rx.searches_refused == frames[-1] - 1  # every genuine frame before it: probed
    mean = sum(frames) / len(frames)
    assert abs(mean - RESYNC_ATTEMPTS) <= 4 * RESYNC_ATTEMPTS / len(frames) ** 0.5, frames
    assert max(frames) <= 600, frames


def test_node_time_that_goes_back_makes_the_budget_whole() -> None:
    # A stop series gives each stop's node its own time base from 0, with one receiver: a
    # search spent at series time 50 s must not refuse the first stop's frames for 50 s.
    rx, tx = _receiver_and_sender()
    rng = random.Random(4)
    assert not rx.accept(_forged(command(0), rng).data, 50_000 * MS)  # the search, spent
    assert not rx.accept(_forged(command(1), rng).data, 50_001 * MS) and rx.search_refused
    assert rx.accept(_genuine(tx, 2), 0) and not rx.search_refused  # a new time base: searched
