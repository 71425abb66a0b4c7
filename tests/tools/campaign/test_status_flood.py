"""A flood of E2E-consistent ``ECU_STATUS`` frames (anyone can make them: E2E is no
authentication and the message has no MAC) does not grow the injector's recording without
bound: past :data:`tools.campaign.inject.STATUS_RECORDS_MAX` a status is refused and counted,
which makes the case one judged on refused statuses (no pass), never a silent loss."""

from __future__ import annotations

from dbc.codec import Codec
from dbc.frame import Frame
from plant.config import PlantConfig
from plant.node import PlantNode
from tools.campaign.inject import STATUS_RECORDS_MAX, FaultInjector

CODEC = Codec()


def _status(counter: int) -> bytes:
    message = CODEC.database.get_message_by_name("ECU_STATUS")
    signals = {s.name: 0 for s in message.signals if not s.name.startswith("ECU_STATUS_")}
    signals["EcuState"] = 1  # STANDBY
    return CODEC.encode("ECU_STATUS", signals, counter % 15).data


def test_a_consistent_status_flood_is_recorded_up_to_a_bound_and_counted_beyond() -> None:
    injector = FaultInjector(PlantNode(PlantConfig(), codec=CODEC), CODEC)
    frames = STATUS_RECORDS_MAX + 1_000
    status_id = CODEC.frame_id("ECU_STATUS")
    payloads = [_status(k) for k in range(15)]
    for k in range(frames):  # 20 µs apart: a flood far above any ECU's status rate
        injector.on_frame(Frame(status_id, payloads[k % 15]), 1_000_000 + 20_000 * k)
    recording = injector.recording
    assert len(recording.status) == STATUS_RECORDS_MAX
    assert recording.status_beyond_limit == frames - STATUS_RECORDS_MAX
    assert recording.status_refused == frames - STATUS_RECORDS_MAX
