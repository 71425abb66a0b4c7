"""brake-plant's wait for a ready ECU: a forged ECU_STATUS alone does not start a stop.

Before, any ECU_STATUS that decoded with STANDBY or ACTIVE started the first stop: one frame
from anyone on the bus. Now the status must be an E2E-consistent run of
:data:`~tools.common.ecu_readiness.READY_STATUS_FRAMES` frames, and with SecOC an authenticated
BRAKE_PRESSURE_CMD must have come too (:mod:`tools.common.ecu_readiness`). The attacker here has
the DBC and the codec (so valid CRCs), not the key.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import cast

import can
import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import FreshnessReceiver, FreshnessTransmitter, SecOcContext, SecOcSpec
from ecu.config import EcuConfig
from ecu.node import EcuNode
from plant.config import PlantConfig
from plant.node import command_timeout_ns
from tests.nodes.nodekit import corrupt, out_of_range
from tools.common.ecu_readiness import (
    COMMAND_REJECTIONS,
    READY_STATUS_FRAMES,
    STATUS_REJECTIONS,
    EcuReadiness,
    status_timeout_ns,
)
from tools.nodes import plant_cli
from tools.nodes.stop_series import StopSeries
from vbus.presets import preset
from vbus.sim import Simulation

CODEC = Codec()
MS = 1_000_000
S = 1_000_000_000
KEY = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
OTHER_KEY = bytes(16)
STATUS_PERIOD_NS = CODEC.period_ns("ECU_STATUS") or 0
WAIT_NS = 5 * S
COUNTER_VALUES = range(15)  # Profile 1's alive counter, 0..14


def status(counter: int, state: str = "STANDBY", fault_since_last: bool = False) -> Frame:
    """An ECU_STATUS frame as anyone with the DBC can make it (valid CRC)."""
    signals: dict[str, float | int | str] = {
        "EcuState": state,
        "Controller": "FBLPID",
        "FaultRxTimeout": 0,
        "FaultCrc": 0,
        "FaultCounter": 0,
        "FaultRange": 0,
        "RejectedFrames": 0,
        "SlipEstimate": 0.0,
        "AuthFailures": 0,
        "FaultSinceLastStatus": int(fault_since_last or state == "FAULT"),
    }
    return CODEC.encode("ECU_STATUS", signals, counter)


def command(counter: int) -> Frame:
    signals = {"PressureCmd": 50.0, "AbsActive": 1, "PressureCmdInvalid": 0}
    return CODEC.encode("BRAKE_PRESSURE_CMD", signals, counter)


def series(secoc: SecOcContext | None = None, stops: int = 1, pause_ns: int = 0) -> StopSeries:
    return StopSeries(PlantConfig(), stops, pause_ns, WAIT_NS, CODEC, secoc=secoc)


def run_to(node: StopSeries, end_ns: int) -> None:
    """Tick the series alone at its deadlines up to ``end_ns``."""
    now = 0
    while now <= end_ns and not node.finished:
        node.on_tick(now)
        deadline = node.next_deadline_ns()
        if deadline is None:
            break
        now = max(deadline, now + 1)


# ------------------------------------------------------------------ forged and replayed status
def test_one_forged_status_frame_never_starts_the_stop() -> None:
    early = 0
    tried = 0
    for state in ("STANDBY", "ACTIVE"):
        for counter in COUNTER_VALUES:
            node = series()
            node.on_frame(status(counter, state), 50 * MS)
            tried += 1
            early += node.running is not None
    # No one-off frame starts the stop.
    assert (tried, early) == (30, 0)


def test_the_wait_still_ends_in_a_stop_after_a_forged_frame() -> None:
    """The --wait-ecu-s fallback: the stop starts anyway once the wait is over, not ready."""
    node = series()
    node.on_frame(status(0), 50 * MS)
    run_to(node, WAIT_NS - 1)
    assert node.running is None
    run_to(node, WAIT_NS)
    assert node.running is not None
    node.end("stopped")
    (result,) = node.results
    assert result.started_at_s == WAIT_NS / S and not result.ecu_ready_at_start


def test_a_standby_frame_injected_into_the_ecus_init_stream_does_not_start_it() -> None:
    """The ECU is up but not ready (INIT, counters 0, 1, ...); a STANDBY frame with any
    counter among them, and the ECU's own frames after, never make a run of three."""
    for forged_counter in COUNTER_VALUES:
        node = series()
        t = 0
        for counter in range(12):
            node.on_frame(status(counter, "INIT"), t)
            if counter == 5:
                node.on_frame(status(forged_counter), t + 1)
            t += STATUS_PERIOD_NS
        assert node.running is None, forged_counter


def test_a_replayed_status_frame_is_rejected_and_does_not_start_it() -> None:
    node = series()
    recorded = status(7)
    for i in range(5):
        node.on_frame(recorded, i * STATUS_PERIOD_NS)
    assert node.running is None
    assert node.readiness.status_rejected["repeated"] == 4


def test_rejected_status_frames_are_counted_by_reason_and_restart_the_run() -> None:
    readiness = EcuReadiness(
        CODEC, max_delta_counter=3, command_timeout_ns=40 * MS, status_timeout_ns=400 * MS
    )
    # Raw values (cantools' encoding of the DBC's physical ones): STANDBY, FBLPID, slip 3.0.
    standby = {"EcuState": 1, "Controller": 2, "RejectedFrames": 0, "AuthFailures": 0}
    standby |= {"FaultSinceLastStatus": 0}
    standby |= {bit: 0 for bit in ("FaultRxTimeout", "FaultCrc", "FaultCounter", "FaultRange")}
    frames = [
        status(0),
        corrupt(status(1)),  # crc
        Frame(status(1).arbitration_id, status(1).data[:7]),  # length
        out_of_range("ECU_STATUS", {**standby, "SlipEstimate": 3.0}, 1),  # range
        status(1),  # the reference is still 0 (a rejected frame's counter is not taken)
        status(1),  # repeated
        status(6),  # counter: 5 ahead, above max_delta_counter 3
        status(7),
        status(8),
    ]
    for k, frame in enumerate(frames):
        readiness.on_status(frame, k * STATUS_PERIOD_NS)
    now = len(frames) * STATUS_PERIOD_NS
    assert not readiness.ready(now)  # status(7), status(8): two in a row after the break
    readiness.on_status(status(9), now)
    assert readiness.ready(now)
    expected = {"crc": 1, "length": 1, "range": 1, "repeated": 1, "counter": 1, "early": 0}
    assert readiness.status_rejected == expected


def test_without_secoc_a_consistent_forged_stream_does_start_it() -> None:
    """The stated limit: without SecOC the ECU's identity cannot be proven, and a forger that
    sends its own E2E-consistent stream is an ECU to the plant. The stop starts at the third
    frame, not before."""
    node = series()
    for counter in range(READY_STATUS_FRAMES):
        assert node.running is None
        node.on_frame(status(counter), (counter + 1) * STATUS_PERIOD_NS)
    assert node.running is not None
    node.end("stopped")
    assert node.results[0].ecu_ready_at_start


@pytest.mark.parametrize("secoc", [False, True], ids=["e2e", "secoc"])
def test_a_burst_of_forged_ready_frames_after_a_fault_status_is_not_ready(secoc: bool) -> None:
    """The ECU says FAULT; a forger sends the next three counters as STANDBY, 10 us apart,
    before the ECU's next frame. Before, the burst made the ECU ready, with SecOC too (a FAULT
    ECU still sends authenticated hand-back commands, so the command test passes)."""
    receiver = SecOcContext(KEY).receiver(_cmd_spec()) if secoc else None
    readiness = EcuReadiness(CODEC, 3, 40 * MS, 400 * MS, receiver)
    readiness.on_status(status(5, "FAULT"), 0)
    if secoc:
        readiness.authenticated(0)  # the faulted ECU's authentic hand-back command
    for counter in (6, 7, 8):
        readiness.on_status(status(counter), (counter - 5) * 10_000)
        assert not readiness.ready((counter - 5) * 10_000)
    assert readiness.status_rejected["early"] == 1
    # The ECU's own next frame is out of sequence after the burst: still not ready.
    readiness.on_status(status(6, "FAULT"), STATUS_PERIOD_NS)
    assert not readiness.ready(STATUS_PERIOD_NS)
    # A real ECU's pace is not early: 100 ms apart, with 20 ms of jitter either way. (Three
    # frames at least half a period apart span a whole one: a burst must straddle an ECU frame.)
    paced = EcuReadiness(CODEC, 3, 40 * MS, 400 * MS)
    for counter, jitter_ms in enumerate((0, 20, -20)):
        paced.on_status(status(counter), counter * STATUS_PERIOD_NS + jitter_ms * MS)
    assert paced.ready(2 * STATUS_PERIOD_NS) and paced.status_rejected["early"] == 0


def test_a_standby_status_after_a_short_fault_restarts_the_run() -> None:
    """STANDBY with FaultSinceLastStatus 1: the ECU was in FAULT since its previous frame (a
    FAULT that ended in between). Not a ready frame: the run starts again after it."""
    readiness = EcuReadiness(CODEC, 3, 40 * MS, 400 * MS)
    readiness.on_status(status(0), 0)
    readiness.on_status(status(1), STATUS_PERIOD_NS)
    readiness.on_status(status(2, fault_since_last=True), 2 * STATUS_PERIOD_NS)
    assert not readiness.ready(2 * STATUS_PERIOD_NS)
    for counter in (3, 4):
        readiness.on_status(status(counter), counter * STATUS_PERIOD_NS)
        assert not readiness.ready(counter * STATUS_PERIOD_NS)
    readiness.on_status(status(5), 5 * STATUS_PERIOD_NS)
    assert readiness.ready(5 * STATUS_PERIOD_NS)
    assert sum(readiness.status_rejected.values()) == 0  # consistent frames, not rejections


def test_an_ecu_gone_silent_is_no_longer_ready() -> None:
    """A ready run holds for the status timeout after its last frame (the plant's
    command_timeout_factor times ECU_STATUS's DBC period) and not after: before, an ECU that
    stopped sending during a pause was still reported ready at the next stop's start."""
    timeout_ns = status_timeout_ns(PlantConfig(), CODEC)
    assert timeout_ns == PlantConfig().command_timeout_factor * STATUS_PERIOD_NS
    readiness = EcuReadiness(CODEC, 3, 40 * MS, timeout_ns)
    for counter in range(READY_STATUS_FRAMES):
        readiness.on_status(status(counter), counter * STATUS_PERIOD_NS)
    last_ns = (READY_STATUS_FRAMES - 1) * STATUS_PERIOD_NS
    assert readiness.ready(last_ns + timeout_ns - 1)
    assert not readiness.ready(last_ns + timeout_ns)
    # After the silence a new run starts: the next frames of the same stream make it ready
    # again only once there are READY_STATUS_FRAMES of them.
    back_ns = last_ns + timeout_ns + STATUS_PERIOD_NS
    for k in range(READY_STATUS_FRAMES):
        assert not readiness.ready(back_ns + k * STATUS_PERIOD_NS)
        readiness.on_status(status(READY_STATUS_FRAMES + k), back_ns + k * STATUS_PERIOD_NS)
    assert readiness.ready(back_ns + (READY_STATUS_FRAMES - 1) * STATUS_PERIOD_NS)


def test_the_readiness_of_a_plant_config_applies_its_counter_step_and_both_timeouts() -> None:
    """EcuReadiness.of_plant: the alive-counter step and the command timeout of the plant of
    ``config`` (plant.node.command_timeout_ns), the status timeout of the same rule."""
    config = PlantConfig(command_timeout_factor=2, max_delta_counter=1)
    status_timeout = status_timeout_ns(config, CODEC)
    command_timeout = command_timeout_ns(config, CODEC)
    readiness = EcuReadiness.of_plant(config, CODEC, SecOcContext(KEY).receiver(_cmd_spec()))
    readiness.on_status(status(0), 0)
    readiness.on_status(status(2), STATUS_PERIOD_NS)  # a step of 2: more than 1
    assert readiness.status_rejected["counter"] == 1
    for k in range(READY_STATUS_FRAMES):
        readiness.on_status(status(3 + k), (2 + k) * STATUS_PERIOD_NS)
    last_ns = (1 + READY_STATUS_FRAMES) * STATUS_PERIOD_NS
    assert not readiness.ready(last_ns)  # SecOC on: no authenticated command yet
    readiness.authenticated(last_ns)
    assert command_timeout < status_timeout
    assert readiness.ready(last_ns + command_timeout - 1)
    assert not readiness.ready(last_ns + command_timeout)
    readiness.authenticated(last_ns + status_timeout - 1)
    assert readiness.ready(last_ns + status_timeout - 1)
    assert not readiness.ready(last_ns + status_timeout)


# ------------------------------------------------------------------ SecOC
def test_with_secoc_a_forged_status_stream_with_valid_e2e_does_not_start_it() -> None:
    node = series(SecOcContext(KEY))
    forger = FreshnessTransmitter(_cmd_spec(), OTHER_KEY)
    t = 0
    for counter in range(30):  # 3 s of a perfect status stream
        t += STATUS_PERIOD_NS
        node.on_frame(status(counter), t)
        # ... and commands, secured with a key that is not the plant's
        node.on_frame(_secured(forger, command(counter)), t)
    assert node.running is None
    assert node.readiness.commands_rejected == {"crc": 0, "length": 0, "auth": 30, "resync": 0}
    assert sum(node.readiness.status_rejected.values()) == 0
    run_to(node, WAIT_NS)  # the wait ends: started anyway, and said so
    node.end("stopped")
    assert not node.results[0].ecu_ready_at_start


class _CountingReceiver:
    """The plant's receiver, counting the frames it is asked to verify (MAC checks)."""

    def __init__(self, inner: FreshnessReceiver) -> None:
        self.inner = inner
        self.verified = 0

    def accept(self, data: bytes, now_ns: int) -> bool:
        self.verified += 1
        return self.inner.accept(data, now_ns)

    @property
    def search_refused(self) -> bool:
        return self.inner.search_refused

    def resynchronise(self) -> None:
        self.inner.resynchronise()


def test_between_stops_a_command_failing_its_crc_or_length_costs_no_mac() -> None:
    """Checked as the plant's node checks a command: length and CRC before the MAC. Before,
    every frame on the command's id was given to the receiver, which, unsynchronised, tries
    up to 65 MACs per frame: a flood of junk starved the loop."""
    receiver = _CountingReceiver(SecOcContext(KEY).receiver(_cmd_spec()))
    readiness = EcuReadiness(CODEC, 3, 40 * MS, 400 * MS, cast(FreshnessReceiver, receiver))
    genuine = _secured(FreshnessTransmitter(_cmd_spec(), KEY), command(0))
    short = Frame(genuine.arbitration_id, genuine.data[:5])
    for t, frame in enumerate((corrupt(genuine), short, corrupt(genuine))):
        readiness.on_idle_command(frame, t)
    assert receiver.verified == 0
    assert readiness.commands_rejected == {"crc": 2, "length": 1, "auth": 0, "resync": 0}
    readiness.on_idle_command(genuine, 10)
    assert receiver.verified == 1 and readiness.commands_rejected["auth"] == 0
    assert readiness.ready(10) is False  # no status yet: the command alone is not enough


def test_with_secoc_an_authenticated_command_makes_the_status_stream_count() -> None:
    """The authenticated command must be recent: older than the command timeout it does not
    count (the plant's hydraulics would no longer follow it either)."""
    context = SecOcContext(KEY)
    node = series(context)
    ecu_tx = FreshnessTransmitter(_cmd_spec(), KEY)
    node.on_frame(_secured(ecu_tx, command(0)), 0)
    for counter in range(READY_STATUS_FRAMES):
        node.on_frame(status(counter), (counter + 1) * STATUS_PERIOD_NS)
    assert node.running is None  # the command came 300 ms ago, beyond the 40 ms timeout
    t = READY_STATUS_FRAMES * STATUS_PERIOD_NS + 5 * MS
    node.on_frame(_secured(ecu_tx, command(1)), t)
    assert node.running is not None  # status run complete, a command just verified
    # The freshness values moved on as the stop's node would have moved them.
    assert context.receiver(_cmd_spec()).latest == ecu_tx.latest == 2


def _cmd_spec() -> SecOcSpec:
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    return spec


def _secured(tx: FreshnessTransmitter, frame: Frame) -> Frame:
    out = tx.secure(frame)
    assert out is not None
    return out


# ------------------------------------------------------------------ a real ECU
def _with_ecu(secoc: bool, stops: int = 1, pause_ns: int = 0) -> StopSeries:
    node = series(SecOcContext(KEY) if secoc else None, stops, pause_ns)
    sim = Simulation(preset("ideal"), message_name=CODEC.message_name)
    sim.add_node("plant", node)
    sim.add_node(
        "ecu",
        EcuNode(
            EcuConfig(controller="fblpid"), codec=CODEC, secoc=SecOcContext(KEY) if secoc else None
        ),
    )
    sim.run(until_ns=60 * S, stop=lambda: node.finished)
    return node


@pytest.mark.parametrize("secoc", [False, True], ids=["e2e", "secoc"])
def test_a_real_ecu_still_starts_the_stop(secoc: bool) -> None:
    node = _with_ecu(secoc)
    (result,) = node.results
    assert result.completed and result.ecu_ready_at_start
    # Its third STANDBY status (100 ms apart), well before the wait ends.
    assert (READY_STATUS_FRAMES - 1) * STATUS_PERIOD_NS <= result.started_at_s * S < WAIT_NS
    # The first stop's commands verified as ever: the wait's did not use their freshness up.
    assert result.commands_accepted > 100
    assert result.rejected_commands == dict.fromkeys(result.rejected_commands, 0)
    assert result.rejected_status == dict.fromkeys(STATUS_REJECTIONS, 0)
    assert node.readiness.commands_rejected == dict.fromkeys(COMMAND_REJECTIONS, 0)


class _SilentAfter(EcuNode):
    """A real ECU that sends nothing from ``silent_ns`` on (powered off, unplugged)."""

    def __init__(self, silent_ns: int) -> None:
        super().__init__(EcuConfig(controller="fblpid"), codec=CODEC)
        self.silent_ns = silent_ns

    def on_tick(self, now_ns: int) -> list[Frame]:
        out = super().on_tick(now_ns)
        return out if now_ns < self.silent_ns else []

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        out = super().on_frame(frame, now_ns)
        return out if now_ns < self.silent_ns else []


def test_the_stop_after_a_pause_in_which_the_ecu_went_silent_is_not_ready_at_start() -> None:
    """Before, the first stop's ready status held for good: the second stop, 2 s after the ECU
    went silent, was reported ``ecu_ready_at_start``."""
    pause_ns = 3 * S
    node = series(stops=2, pause_ns=pause_ns)
    # Silent 1 s into the pause: well past the status timeout when the second stop starts.
    first_end_s = _with_ecu(False).results[0]
    silent_ns = round((first_end_s.started_at_s + (first_end_s.stop_time_s or 0.0)) * S) + S
    sim = Simulation(preset("ideal"), message_name=CODEC.message_name)
    sim.add_node("plant", node)
    sim.add_node("ecu", _SilentAfter(silent_ns))
    sim.run(until_ns=60 * S, stop=lambda: node.finished)
    first, second = node.results
    assert first.ecu_ready_at_start and not second.ecu_ready_at_start
    assert second.started_at_s * S - silent_ns > status_timeout_ns(PlantConfig(), CODEC)


def test_with_secoc_the_stop_after_a_long_pause_verifies_its_commands() -> None:
    """A pause longer than the 256 commands an 8-bit freshness value bridges (10 ms each):
    the commands of the pause are verified between stops, so the receiver keeps up. Before,
    nothing verified them and every command of the second stop failed authentication."""
    node = _with_ecu(True, stops=2, pause_ns=3 * S)
    first, second = node.results
    assert first.completed and second.completed and second.ecu_ready_at_start
    assert second.commands_accepted > 100 and second.rejected_commands["auth"] == 0


# ------------------------------------------------------------------ brake-plant on a bus
def test_brake_plant_starts_anyway_after_the_wait_when_only_forged_status_came(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A forger on the virtual bus sends a STANDBY ECU_STATUS and one with a bad CRC as soon as
    the plant is on the bus; the plant waits --wait-ecu-s out, starts anyway and says so, and
    reports the rejected frame."""
    channel = "ecu-readiness-forged"
    results = tmp_path / "plant.json"
    sent = threading.Event()

    def forge() -> None:
        with can.Bus(interface="virtual", channel=channel, receive_own_messages=False) as bus:
            if bus.recv(timeout=10.0) is None:  # the parked plant's first frame
                return
            for frame in (status(0), corrupt(status(1))):
                standard = can.Message(
                    arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False
                )
                bus.send(standard)
            sent.set()

    forger = threading.Thread(target=forge)
    forger.start()
    wait_s = 0.5
    argv = ["-i", "virtual", "-c", channel, "--wait-ecu-s", str(wait_s), "--max-stop-s", "0.1"]
    rc = plant_cli.main([*argv, "--results", str(results)])
    forger.join()
    assert sent.is_set()
    err = capsys.readouterr().err.splitlines()
    assert rc == plant_cli.EXIT_INCOMPLETE  # no ECU: 0.1 s of braking does not stop the car
    doc = json.loads(results.read_text())
    (stop,) = doc["stops"]
    assert not stop["ecu_ready_at_start"] and stop["started_at_s"] >= wait_s
    assert (
        f"brake-plant: warning: no ECU ready within {wait_s:g} s; the first stop started anyway"
        in err
    )
    crc_only = dict.fromkeys(STATUS_REJECTIONS, 0) | {"crc": 1}
    assert (stop["rejected_status"], doc["rejected_status"]) == (crc_only, crc_only)
    assert doc["rejected_commands_between_stops"] == {"crc": 0, "length": 0, "auth": 0, "resync": 0}
    assert "brake-plant: ECU_STATUS rejected: crc 1" in err


def test_the_readiness_line_names_every_rejection() -> None:
    readiness = EcuReadiness(CODEC, 3, 40 * MS, 400 * MS, SecOcContext(KEY).receiver(_cmd_spec()))
    assert readiness.rejections() is None
    readiness.on_status(status(0), 0)
    readiness.on_status(status(0), 0)
    readiness.on_idle_command(_secured(FreshnessTransmitter(_cmd_spec(), OTHER_KEY), command(0)), 0)
    assert readiness.rejections() == (
        "ECU_STATUS rejected: repeated 1; BRAKE_PRESSURE_CMD between stops rejected: auth 1"
    )
