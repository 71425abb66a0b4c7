"""vbus.convert.copy_message: a message on another channel, the original left as it was."""

from __future__ import annotations

import can
import pytest

from vbus.convert import copy_message


@pytest.mark.parametrize("is_rx", [True, False])
def test_a_copy_differs_only_by_channel_and_direction(is_rx: bool) -> None:
    original = can.Message(
        timestamp=12.5, arbitration_id=0x1ABCDE, is_extended_id=True, data=bytes(range(12)),
        channel="peer-marker", is_fd=True, bitrate_switch=True, error_state_indicator=True,
        is_rx=not is_rx,
    )  # fmt: skip
    copy = copy_message(original, "vcan0", is_rx=is_rx)
    assert copy is not original and copy.channel == "vcan0" and copy.is_rx is is_rx
    fields = ("timestamp", "arbitration_id", "is_extended_id", "is_remote_frame",
              "is_error_frame", "dlc", "data", "is_fd", "bitrate_switch",
              "error_state_indicator")  # fmt: skip
    assert {f: getattr(copy, f) for f in fields} == {f: getattr(original, f) for f in fields}
    assert original.channel == "peer-marker" and original.is_rx is not is_rx


def test_a_remote_frame_stays_remote() -> None:
    original = can.Message(arbitration_id=0x10, is_extended_id=False, is_remote_frame=True, dlc=4)
    copy = copy_message(original, None)
    assert copy.is_remote_frame and copy.dlc == 4 and copy.is_rx
