"""The SecOC resynchronisation window closes at the first authentic frame after a timeout.

While a receiver is unsynchronised (:class:`dbc.secoc.FreshnessReceiver`) it tries 65 upper
parts of the freshness value, so a forged frame has 65 times the 2**-24 chance it has against
a synchronised one. The nodes re-arm this once a secured message has timed out, so that a
sender that ran on for more than 256 frames is found again. The first genuine frame after the
gap verifies and synchronises the receiver, but the supervision's counter rule then rejects it
(a jump above ``max_delta_counter``), so the message stays timed out until the next genuine
frame. The nodes re-arm the window once per timeout: a frame of the id in that period (the
attacker's own, or garbage, before its CRC or MAC is looked at) must not reopen it, or every
forged frame there would get the 65-fold odds.

The "lucky forgery" below stands for the 1 in 2**24 / 65 guess an attacker needs: its MAC is
right only for the freshness value one upper part (256) above the rebuilt one, which only an
unsynchronised receiver tries. A synchronised receiver refuses it (the control tests, in steady
state); so must a receiver that synchronised on the first authentic frame of a gap (had the
window reopened, the plant would apply 250 bar, the ECU believe the pedal released).
"""

from __future__ import annotations

from dbc.frame import Frame
from dbc.secoc import FreshnessTransmitter, SecOcContext, authenticator, reconstruct_freshness
from ecu.config import EcuConfig
from ecu.node import EcuNode
from plant.config import PlantConfig
from plant.node import PlantNode
from tests.nodes.nodekit import CODEC, MS, Recorder, brake_demand, command, corrupt, wheel_speed

KEY = bytes.fromhex("000102030405060708090a0b0c0d0e0f")


def lucky_forgery(frame: Frame, name: str, latest: int) -> Frame:
    """`frame` (E2E-valid) with a MAC that verifies only one upper part above the rebuilt value."""
    spec = CODEC.secoc_spec(name)
    assert spec is not None
    truncated = (latest + 1) & 0xFF
    value = reconstruct_freshness(latest, truncated, spec.freshness_bits) + 256
    data = bytearray(frame.data)
    data[spec.authentic_length] = truncated
    mac = authenticator(spec, KEY, bytes(data), value)
    data[spec.mac_offset : spec.mac_offset + spec.mac_bytes] = mac
    return Frame(frame.arbitration_id, bytes(data), frame.is_extended_id)


def _plant_in_steady_state() -> tuple[PlantNode, FreshnessTransmitter]:
    """A secured plant that has taken 10 genuine commands, 10 ms apart, and their sender."""
    plant = PlantNode(PlantConfig(), secoc=SecOcContext(KEY))
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    ecu = FreshnessTransmitter(spec, KEY)
    for counter in range(10):
        frame = ecu.secure(command(counter, 40.0))
        assert frame is not None
        plant.on_frame(frame, (counter + 1) * 10 * MS)
    assert plant.commands_accepted == 10
    return plant, ecu


def _plant_after_a_gap() -> tuple[PlantNode, FreshnessTransmitter, int]:
    """A secured plant whose commands stopped for 100 ms (timed out) and whose ECU ran on 9
    frames; the first genuine command after the gap has arrived (verified, counter-rejected)."""
    plant, ecu = _plant_in_steady_state()
    for counter in range(10, 19):  # lost: the ECU ran on
        ecu.secure(command(counter, 40.0))
    first = ecu.secure(command(19, 40.0))
    assert first is not None
    plant.on_frame(first, 200 * MS)
    assert plant.rejected["counter"] == 1 and plant.rejected["auth"] == 0
    return plant, ecu, 19


def test_a_lucky_forgery_is_refused_by_a_plant_in_steady_state() -> None:
    plant, ecu = _plant_in_steady_state()
    forged = lucky_forgery(command(10, 250.0), "BRAKE_PRESSURE_CMD", ecu.latest)
    plant.on_frame(forged, 105 * MS)
    assert plant.commands_accepted == 10 and plant.rejected["auth"] == 1


def test_after_the_first_authentic_command_of_a_gap_a_lucky_forgery_is_refused() -> None:
    plant, ecu, counter = _plant_after_a_gap()
    accepted = plant.commands_accepted
    forged = lucky_forgery(command(counter + 1, 250.0), "BRAKE_PRESSURE_CMD", ecu.latest)
    plant.on_frame(forged, 202 * MS)
    assert plant.commands_accepted == accepted, "the forged 250 bar command was taken"


def test_a_garbage_frame_does_not_reopen_the_plants_resync_window() -> None:
    plant, _, counter = _plant_after_a_gap()
    receiver = plant.secoc.receivers["BRAKE_PRESSURE_CMD"] if plant.secoc else None
    assert receiver is not None and receiver.synchronised
    plant.on_frame(corrupt(command(counter + 1, 0.0)), 201 * MS)  # bad CRC: anyone can send it
    assert receiver.synchronised


def _ecu_after_a_gap() -> tuple[EcuNode, FreshnessTransmitter, int]:
    """A secured ECU whose BRAKE_DEMAND stopped for 200 ms (timed out, FAULT) while the plant
    ran on 9 frames; the first genuine one after the gap has arrived (verified, rejected)."""
    ecu = EcuNode(EcuConfig(), controller=Recorder(), secoc=SecOcContext(KEY))
    spec = CODEC.secoc_spec("BRAKE_DEMAND")
    assert spec is not None
    plant = FreshnessTransmitter(spec, KEY)
    demand = 0
    for step in range(1, 41):  # 10 ms steps to 400 ms; BRAKE_DEMAND every 20 ms until 200 ms
        t = step * 10 * MS
        ecu.on_frame(wheel_speed(step), t)
        if step % 2 == 0:
            frame = plant.secure(brake_demand(demand, 150.0))
            assert frame is not None
            if t <= 200 * MS:
                ecu.on_frame(frame, t + MS)
            demand += 1
        ecu.on_tick(t + 2 * MS)
    first = plant.secure(brake_demand(demand, 150.0))
    assert first is not None
    ecu.on_frame(first, 402 * MS)
    assert ecu.rejected_by_message["BRAKE_DEMAND"][_reason("counter")] == 1
    return ecu, plant, demand


def _reason(value: str) -> object:
    from ecu.supervision import Reason

    return Reason(value)


def test_a_lucky_forgery_is_refused_by_an_ecu_in_steady_state() -> None:
    ecu = EcuNode(EcuConfig(), controller=Recorder(), secoc=SecOcContext(KEY))
    spec = CODEC.secoc_spec("BRAKE_DEMAND")
    assert spec is not None
    plant = FreshnessTransmitter(spec, KEY)
    for step in range(1, 21):
        ecu.on_frame(wheel_speed(step), step * 10 * MS)
        if step % 2 == 0:
            frame = plant.secure(brake_demand(step // 2 - 1, 150.0))
            assert frame is not None
            ecu.on_frame(frame, step * 10 * MS + MS)
    forged = lucky_forgery(brake_demand(10, 0.0), "BRAKE_DEMAND", plant.latest)
    ecu.on_frame(forged, 205 * MS)
    assert ecu.rejected_by_message["BRAKE_DEMAND"][_reason("auth")] == 1
    assert ecu.secoc is not None and ecu.secoc.receivers["BRAKE_DEMAND"].latest == plant.latest


def test_after_the_first_authentic_demand_of_a_gap_a_lucky_forgery_is_refused() -> None:
    ecu, plant, demand = _ecu_after_a_gap()
    forged = lucky_forgery(brake_demand(demand + 1, 0.0), "BRAKE_DEMAND", plant.latest)
    ecu.on_frame(forged, 404 * MS)
    assert ecu.secoc is not None
    assert ecu.secoc.receivers["BRAKE_DEMAND"].latest == plant.latest, "the forgery was taken"
