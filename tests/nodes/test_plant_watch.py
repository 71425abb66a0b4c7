"""What the plant node counts besides its physics: frames on its own ids from another sender,
and held commands that timed out."""

from __future__ import annotations

from dbc.frame import Frame
from plant.config import PlantConfig
from plant.node import PlantNode, published_ids
from tests.nodes.nodekit import CODEC, MS, command


def _own_frames() -> list[Frame]:
    """One frame of each message a plant sends, as another plant (a spoofer) would send it."""
    return PlantNode().on_tick(0)


def test_frames_on_the_plants_own_ids_are_counted_as_another_senders() -> None:
    # The node never receives its own frames (its echoes are dropped before it, a simulated
    # bus does not deliver them): a frame on WHEEL_SPEED, BRAKE_DEMAND or PLANT_STATE is a
    # spoofer's or a conflicting sender's. Counted, and it still changes nothing.
    node = PlantNode()
    node.on_tick(0)
    spoofed = _own_frames()
    assert {f.arbitration_id for f in spoofed} == published_ids(node.config, CODEC)
    before = node.state
    for k in range(4):
        for frame in spoofed:
            assert node.on_frame(frame, k * MS) == []
    assert node.foreign_on_own_ids == 4 * 3
    assert node.state is before and node.commands_accepted == 0


def test_other_ids_and_extended_ids_are_not_counted() -> None:
    node = PlantNode()
    node.on_tick(0)
    (wheel_speed, *_) = _own_frames()
    node.on_frame(Frame(0x7FF, bytes(8)), 1 * MS)  # an id nobody in the DBC sends
    node.on_frame(Frame(wheel_speed.arbitration_id, wheel_speed.data, True), 2 * MS)  # 29-bit
    node.on_frame(command(0), 3 * MS)
    assert node.foreign_on_own_ids == 0 and node.commands_accepted == 1


def test_long_accel_is_an_own_id_only_when_the_plant_sends_it() -> None:
    long_accel = CODEC.frame_id("LONG_ACCEL")
    assert long_accel not in published_ids(PlantConfig(), CODEC)
    assert long_accel in published_ids(PlantConfig(vehicle_speed="estimated"), CODEC)


def test_held_commands_that_time_out_are_counted() -> None:
    node = PlantNode()
    timeout = node.command_timeout_ns  # 40 ms
    node.on_tick(0)
    assert node.command_timeouts == 0  # never commanded: nothing timed out
    node.on_frame(command(0), 1 * MS)
    node.on_frame(command(1), 1 * MS + timeout - 1)  # one ns before the timeout: held
    assert node.command_timeouts == 0
    node.on_frame(command(2), 1 * MS + 2 * timeout - 1)  # the timeout instant passed: one
    assert node.command_timeouts == 1
    node.on_tick(1 * MS + 3 * timeout - 2)  # one ns before the next one's timeout
    assert node.command_timeouts == 1
    node.on_tick(1 * MS + 3 * timeout - 1)  # the ECU went silent: threshold included
    assert node.command_timeouts == 2
