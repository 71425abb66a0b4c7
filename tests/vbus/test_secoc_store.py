"""SecOC at the edge: key files, and freshness values that never repeat across restarts/crashes."""

from __future__ import annotations

import json
import multiprocessing
import os
import stat
from multiprocessing.connection import Connection
from pathlib import Path

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import FreshnessReceiver, FreshnessTransmitter, SecOcContext
from tools.nodes import secoc_keygen
from vbus.secoc_store import (
    RESERVATION_BLOCK,
    SecOcError,
    create_key_file,
    open_secoc,
    read_key,
    state_path,
)

CODEC = Codec()
ECU_ROLE = (["BRAKE_PRESSURE_CMD"], ["BRAKE_DEMAND"])
PLANT_ROLE = (["BRAKE_DEMAND"], ["BRAKE_PRESSURE_CMD"])


def cmd(counter: int) -> Frame:
    return CODEC.encode(
        "BRAKE_PRESSURE_CMD",
        {"PressureCmd": 10.0, "AbsActive": 1, "PressureCmdInvalid": 0},
        counter,
    )


def demand(counter: int) -> Frame:
    return CODEC.encode("BRAKE_DEMAND", {"DriverPressure": 10.0, "PedalPressed": 1}, counter)


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    path = tmp_path / "brake.key"
    create_key_file(path)
    return path


def used_value(frame: Frame | None) -> int:
    assert frame is not None
    return frame.data[4]


# ---------------------------------------------------------------------------- key files
def test_keygen_writes_0600_and_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "k"
    assert secoc_keygen.main([str(path)]) == 0
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    text = path.read_text()
    assert len(text.strip()) == 32 and int(text, 16) >= 0
    assert len(read_key(path)) == 16
    assert secoc_keygen.main([str(path)]) == 1
    assert path.read_text() == text  # untouched


def test_two_keys_differ(tmp_path: Path) -> None:
    assert create_key_file(tmp_path / "a") != create_key_file(tmp_path / "b")


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o660, 0o644, 0o601])
def test_a_key_others_can_access_is_refused_in_one_line(key_file: Path, mode: int) -> None:
    key_file.chmod(mode)
    with pytest.raises(SecOcError, match=f"permissions {mode:04o} are too open") as info:
        read_key(key_file)
    assert "\n" not in str(info.value) and "chmod 600" in str(info.value)


@pytest.mark.parametrize("content", ["", "abc", "zz" * 16, "00" * 17, "00" * 15 + "0"])
def test_a_malformed_key_is_refused(tmp_path: Path, content: str) -> None:
    path = tmp_path / "bad.key"
    path.write_text(content)
    path.chmod(0o600)
    with pytest.raises(SecOcError, match="32 hex digits"):
        read_key(path)


def test_a_missing_key_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(SecOcError, match="No such file"):
        read_key(tmp_path / "none.key")


# ---------------------------------------------------------------------------- freshness state
def test_a_new_key_starts_at_0_and_reserves_before_use(key_file: Path) -> None:
    context, _ = open_secoc(key_file, CODEC, *ECU_ROLE)
    stored = json.loads(state_path(key_file).read_text())["entries"]
    assert stored == {"BRAKE_PRESSURE_CMD/tx": RESERVATION_BLOCK}
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    tx = context.transmitter(spec)
    assert tx.latest == 0 and tx.limit == RESERVATION_BLOCK
    assert used_value(tx.secure(cmd(0))) == 1


def _send(context: SecOcContext, persistence: object, n: int) -> list[int]:
    """n commands as the runner would send them (persistence after each); the values used."""
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    tx = context.transmitter(spec)
    values = []
    for i in range(n):
        assert tx.secure(cmd(i)) is not None
        values.append(tx.latest)
        persistence.after_event()  # type: ignore[attr-defined]
    return values


def test_a_restarted_transmitter_resumes_above_its_reservation(key_file: Path) -> None:
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    first = _send(context, persistence, 500)  # several reservations
    persistence.close()
    assert first == list(range(1, 501))
    stored = json.loads(state_path(key_file).read_text())["entries"]["BRAKE_PRESSURE_CMD/tx"]
    assert stored >= 500
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    again = _send(context, persistence, 10)
    assert again[0] == stored + 1
    # The jump stays within what an 8-bit receiver bridges: a receiver that accepted the
    # first run's frames accepts the second's.
    assert again[0] - first[-1] <= RESERVATION_BLOCK + 1 < 256


def _crashing_sender(key: str, n: int, out: Connection) -> None:
    context, persistence = open_secoc(key, CODEC, *ECU_ROLE)
    out.send(_send(context, persistence, n))  # a pipe's send is done when it returns
    os._exit(0)  # a crash: no close, no cleanup


@pytest.mark.parametrize("n", [1, 31, 32, 33, 100, 257])
def test_a_crash_never_reuses_a_value(key_file: Path, n: int) -> None:
    ctx = multiprocessing.get_context("fork")
    receiving, sending = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_crashing_sender, args=(str(key_file), n, sending))
    proc.start()
    assert receiving.poll(30)
    used: list[int] = receiving.recv()
    proc.join(timeout=30)
    assert len(used) == n
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    after = _send(context, persistence, 5)
    assert min(after) > max(used)
    assert len(set(used + after)) == n + 5


def test_a_restarted_receiver_keeps_its_latest_and_refuses_the_replay(key_file: Path) -> None:
    spec = CODEC.secoc_spec("BRAKE_DEMAND")
    assert spec is not None
    plant = FreshnessTransmitter(spec, read_key(key_file))
    frames = [plant.secure(demand(i)) for i in range(40)]
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    rx = context.receiver(spec)
    for frame in frames:
        assert frame is not None and rx.accept(frame.data)
        persistence.after_event()
    # A crash (no close): the value of the last accepted frame was already written.
    context, _ = open_secoc(key_file, CODEC, *ECU_ROLE)
    rx = context.receiver(spec)
    assert rx.latest == 40
    assert all(not rx.accept(f.data) for f in frames if f is not None)


def test_a_new_key_ignores_the_old_state(tmp_path: Path, key_file: Path) -> None:
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    _send(context, persistence, 100)
    # The key is replaced in place; the state file beside it is the old key's.
    key_file.unlink()
    create_key_file(key_file)
    context, _ = open_secoc(key_file, CODEC, *ECU_ROLE)
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    assert context.transmitter(spec).latest == 0


def test_a_corrupt_state_is_one_line_not_a_restart_from_0(key_file: Path) -> None:
    state_path(key_file).write_text("{not json")
    with pytest.raises(SecOcError, match="not JSON"):
        open_secoc(key_file, CODEC, *ECU_ROLE)


def _role(key: str, ecu: bool, rounds: int, out: multiprocessing.Queue[dict[str, int]]) -> None:
    """One node's traffic: its transmitter and receiver move, persisted after every event."""
    transmits, receives = ECU_ROLE if ecu else PLANT_ROLE
    context, persistence = open_secoc(key, CODEC, transmits, receives)
    tx_spec = CODEC.secoc_spec(transmits[0])
    rx_spec = CODEC.secoc_spec(receives[0])
    assert tx_spec is not None and rx_spec is not None
    tx = context.transmitter(tx_spec)
    rx = context.receiver(rx_spec)
    peer = FreshnessTransmitter(rx_spec, context.key)  # the other side's frames
    make = cmd if ecu else demand
    peer_make = demand if ecu else cmd
    for i in range(rounds):
        assert tx.secure(make(i)) is not None
        frame = peer.secure(peer_make(i))
        assert frame is not None and rx.accept(frame.data)
        persistence.after_event()
    persistence.close()
    assert tx.limit is not None
    out.put({f"{transmits[0]}/tx": tx.limit, f"{receives[0]}/rx": rx.latest})


def test_two_processes_sharing_a_key_file_keep_each_others_entries(key_file: Path) -> None:
    queue: multiprocessing.Queue[dict[str, int]] = multiprocessing.Queue()
    ctx = multiprocessing.get_context("fork")
    procs = [
        ctx.Process(target=_role, args=(str(key_file), ecu, 400, queue)) for ecu in (True, False)
    ]
    for proc in procs:
        proc.start()
    finals = [queue.get(timeout=60), queue.get(timeout=60)]
    for proc in procs:
        proc.join(timeout=30)
        assert proc.exitcode == 0
    expected = finals[0] | finals[1]
    assert len(expected) == 4
    stored = json.loads(state_path(key_file).read_text())["entries"]
    assert stored == expected
    assert stored["BRAKE_DEMAND/rx"] == stored["BRAKE_PRESSURE_CMD/rx"] == 400


def test_receiver_values_from_a_file_match_a_fresh_context(key_file: Path) -> None:
    # The context open_secoc builds is an ordinary one: same key, same receivers.
    context, _ = open_secoc(key_file, CODEC, *PLANT_ROLE)
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    assert isinstance(context.receiver(spec), FreshnessReceiver)
    assert context.key == read_key(key_file)
