"""SecOC at the edge: key files, and freshness values that never repeat across restarts/crashes."""

from __future__ import annotations

import errno
import json
import multiprocessing
import os
import stat
import tempfile
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import FRESHNESS_MAX, FreshnessReceiver, FreshnessTransmitter, SecOcContext
from tools.nodes import secoc_keygen
from vbus.secoc_store import (
    RESERVATION_BLOCK,
    SecOcError,
    create_key_file,
    fingerprint,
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


def _send(
    context: SecOcContext,
    persistence: object,
    n: int,
    each: Callable[[FreshnessTransmitter], None] | None = None,
) -> list[int]:
    """n commands as the runner would send them (persistence after each, then ``each`` given
    the transmitter); the values used."""
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    tx = context.transmitter(spec)
    values = []
    for i in range(n):
        assert tx.secure(cmd(i)) is not None
        values.append(tx.latest)
        persistence.after_event()  # type: ignore[attr-defined]
        if each is not None:
            each(tx)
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


def test_a_closed_transmitter_gives_back_what_it_did_not_use(key_file: Path) -> None:
    # Each run that ended normally left the rest of its reservation unused, and one that sent
    # nothing a whole block (128 values): after some 130 of those, its receiver (at 0 here)
    # was beyond its 16384-value resynchronisation and refused every genuine frame for good.
    starts = 200
    for _ in range(starts):
        _, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
        persistence.close()
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    assert _send(context, persistence, 5) == [1, 2, 3, 4, 5]
    persistence.close()
    assert json.loads(state_path(key_file).read_text())["entries"] == {"BRAKE_PRESSURE_CMD/tx": 5}
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    tx = context.transmitter(spec)
    plant = FreshnessReceiver(spec, read_key(key_file))
    accepted = []
    for i in range(10):
        frame = tx.secure(cmd(i))
        assert frame is not None
        accepted.append(plant.accept(frame.data, i * 10_000_000))
    assert accepted == [True] * 10 and tx.latest == 15
    persistence.release()  # a crash now keeps the reservation: the values above 15 stay taken
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    assert _send(context, persistence, 1) == [5 + RESERVATION_BLOCK + 1]
    persistence.close()


@pytest.mark.parametrize("sent", [0, 70])
def test_close_writes_the_state_once(
    key_file: Path, sent: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The last save (a receiver's value not saved yet; 70 values sent: a reservation running
    # low, which it extended, durably) and the give-back were two writes, the first one of
    # them fsync-ed for nothing when the reservation ran low: the give-back lowers it again.
    spec = CODEC.secoc_spec("BRAKE_DEMAND")
    assert spec is not None
    plant = FreshnessTransmitter(spec, read_key(key_file))
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    _send(context, persistence, 0)  # the node's transmitter, made
    tx = next(iter(context.transmitters.values()))
    for i in range(sent):
        assert tx.secure(cmd(i)) is not None  # not persisted since
    frame = plant.secure(demand(0))
    assert frame is not None and context.receiver(spec).accept(frame.data, 0)
    replaced: list[str] = []
    replace = os.replace

    def counted(src: str, dst: str) -> None:
        replaced.append(os.fspath(dst))
        replace(src, dst)

    monkeypatch.setattr(os, "replace", counted)
    persistence.close()
    assert replaced == [str(state_path(key_file))]
    entries = json.loads(state_path(key_file).read_text())["entries"]
    assert entries == {"BRAKE_PRESSURE_CMD/tx": sent, "BRAKE_DEMAND/rx": 1}
    assert tx.limit == sent  # what the file now allows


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
        assert frame is not None and rx.accept(frame.data, 0)
        persistence.after_event()
    # A crash (no close): the value of the last accepted frame was already written; the
    # kernel drops the process's locks.
    persistence.release()
    context, _ = open_secoc(key_file, CODEC, *ECU_ROLE)
    rx = context.receiver(spec)
    assert rx.latest == 40
    assert all(not rx.accept(f.data, 0) for f in frames if f is not None)


def test_a_new_key_ignores_the_old_state(tmp_path: Path, key_file: Path) -> None:
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    _send(context, persistence, 100)
    persistence.release()  # that run ended (a crash: nothing more saved)
    # The key is replaced in place; the state file beside it is the old key's.
    key_file.unlink()
    create_key_file(key_file)
    context, _ = open_secoc(key_file, CODEC, *ECU_ROLE)
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    assert context.transmitter(spec).latest == 0


@pytest.mark.parametrize(
    "text",
    ["{not json", "[" * 100_000 + "]" * 100_000, '{"fingerprint": 1' + "0" * 5000 + "}"],
    ids=["not json", "nested", "5001 digits"],
)
def test_a_corrupt_state_is_one_line_not_a_restart_from_0(key_file: Path, text: str) -> None:
    # (Nested too deeply, json raises RecursionError, not a ValueError; a number of more
    # digits than Python converts raised a ValueError whose message was Python's own.)
    state_path(key_file).write_text(text)
    with pytest.raises(SecOcError, match="not JSON"):
        open_secoc(key_file, CODEC, *ECU_ROLE)


@pytest.mark.parametrize("mode", [0o620, 0o602, 0o666])
def test_a_state_others_can_write_is_refused_in_one_line(key_file: Path, mode: int) -> None:
    # Whoever can lower a receiver's entry makes it accept every frame recorded since; the
    # state was read whatever its permissions.
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    _send(context, persistence, 3)
    persistence.close()
    state_path(key_file).chmod(mode)
    with pytest.raises(SecOcError, match=f"permissions {mode:04o} let group or others") as info:
        open_secoc(key_file, CODEC, *ECU_ROLE)
    assert "\n" not in str(info.value) and "chmod 600" in str(info.value)


def _key_in(directory: Path, mode: int) -> Path:
    """A new key file in `directory` (made), the directory then given `mode`."""
    directory.mkdir()
    key = directory / "brake.key"
    create_key_file(key)
    directory.chmod(mode)
    return key


@pytest.mark.parametrize("where", ["directory", "parent"])
@pytest.mark.parametrize("mode", [0o775, 0o777, 0o730, 0o703])
def test_a_directory_on_the_state_path_others_can_write_is_refused_in_one_line(
    tmp_path: Path, mode: int, where: str
) -> None:
    # Whoever can write the state's directory can rename the state away and back, or delete
    # it; whoever can write a directory above it can rename the whole key directory away and
    # back (a copy of an older state in it): a receiver rolled back to an older value or to 0,
    # its recorded frames replayed. As OpenSSH's StrictModes, every directory up to / counts;
    # only the state's own directory was checked.
    parent = tmp_path / "shared"
    parent.mkdir()
    key = _key_in(parent / "keys", 0o700)
    culprit = key.parent if where == "directory" else parent
    culprit.chmod(mode)
    try:
        with pytest.raises(
            SecOcError, match=f"directory {culprit}: permissions {mode:04o}"
        ) as info:
            open_secoc(key, CODEC, *ECU_ROLE)
    finally:
        culprit.chmod(0o700)
    message = str(info.value)
    assert "\n" not in message and message.endswith(f"chmod go-w {culprit}")
    assert message.startswith(f"freshness state directory {key.parent}")
    assert not state_path(key).exists()  # refused before anything was written


@pytest.mark.parametrize("mode", [0o700, 0o755, 0o1777, 0o1770])
def test_a_state_directory_only_its_owner_can_rename_in_is_accepted(
    tmp_path: Path, mode: int
) -> None:
    # The sticky bit (as /tmp): others may write the directory but not rename or delete the
    # files they do not own.
    key = _key_in(tmp_path / "keys", mode)
    context, persistence = open_secoc(key, CODEC, *ECU_ROLE)
    assert _send(context, persistence, 2) == [1, 2]
    persistence.close()


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a directory to another user needs root")
def test_a_state_directory_of_another_user_is_refused(tmp_path: Path) -> None:
    directory = tmp_path / "keys"
    key = _key_in(directory, 0o755)
    os.chown(directory, 4321, -1)  # not this process's user, nor root
    with pytest.raises(SecOcError, match=f"directory {directory}: owned by uid 4321"):
        open_secoc(key, CODEC, *ECU_ROLE)


def _key_under(parent: Path, mode: int) -> Path:
    """A new key file in ``parent/keys`` (0700, of this user), ``parent`` then given ``mode``."""
    parent.mkdir()
    key = _key_in(parent / "keys", 0o700)
    parent.chmod(mode)
    return key


def test_a_sticky_parent_others_can_write_is_accepted(tmp_path: Path) -> None:
    key = _key_under(tmp_path / "shared", 0o1777)  # as /tmp
    context, persistence = open_secoc(key, CODEC, *ECU_ROLE)
    assert _send(context, persistence, 1) == [1]
    persistence.close()


def test_a_link_in_a_directory_others_can_write_is_refused(tmp_path: Path) -> None:
    # The key directory itself is safe, but the link naming it lies in a directory anyone can
    # write: the link can be pointed at an older copy of the state.
    key = _key_in(tmp_path / "keys", 0o700)
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "link").symlink_to(key.parent)
    _refused_while_open_to_all(shared, shared / "link" / key.name)


def test_a_link_in_the_middle_of_a_chain_in_a_directory_others_can_write_is_refused(
    tmp_path: Path,
) -> None:
    # first/link1 -> middle/link2 -> keys: the path as given and the path it resolves to
    # pass through neither middle, whose writer can repoint link2 at an older state.
    key = _key_in(tmp_path / "keys", 0o700)
    first, middle = tmp_path / "first", tmp_path / "middle"
    first.mkdir()
    middle.mkdir()
    (middle / "link2").symlink_to(key.parent)
    (first / "link1").symlink_to(middle / "link2")
    _refused_while_open_to_all(middle, first / "link1" / key.name)


def _refused_while_open_to_all(directory: Path, key: Path) -> None:
    """``key`` is refused, naming ``directory``, while ``directory`` is 0777 (then 0700)."""
    directory.chmod(0o777)
    try:
        with pytest.raises(SecOcError, match=f"directory {directory}: permissions 0777"):
            open_secoc(key, CODEC, *ECU_ROLE)
    finally:
        directory.chmod(0o700)


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a directory to another user needs root")
def test_a_parent_directory_of_another_user_is_refused(tmp_path: Path) -> None:
    parent = tmp_path / "theirs"
    key = _key_under(parent, 0o755)
    os.chown(parent, 4321, -1)
    with pytest.raises(SecOcError, match=f"directory {parent}: owned by uid 4321"):
        open_secoc(key, CODEC, *ECU_ROLE)


@pytest.mark.parametrize("name", [".", "/", ""])
def test_keygen_of_a_path_that_names_no_file_is_one_error_line(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # Path(".").with_name raised ValueError: a traceback instead of the error line.
    assert secoc_keygen.main([name]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"brake-keygen: error: key file {name!r}: names a directory, not a file"]


@pytest.mark.parametrize("where", ["directory", "parent"])
def test_keygen_refuses_a_directory_others_could_rename_the_state_in(
    tmp_path: Path, where: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # Told at keygen time, not at the first use of the key by brake-ecu or brake-plant.
    parent = tmp_path / "shared"
    directory = parent / "keys"
    directory.mkdir(parents=True)
    culprit = directory if where == "directory" else parent
    culprit.chmod(0o777)
    path = directory / "brake.key"
    try:
        assert secoc_keygen.main([str(path)]) == 1
    finally:
        culprit.chmod(0o700)
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("brake-keygen: error: "), err
    assert err[0].endswith(f"chmod go-w {culprit}"), err
    assert not path.exists()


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
        assert frame is not None and rx.accept(frame.data, 0)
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


# ---------------------------------------------------------------------------- one transmitter
def test_two_live_transmitters_of_one_message_never_share_a_value(key_file: Path) -> None:
    # Two ECUs started with one key file (a restart while the old process still runs, two
    # benches): each resumed above the same stored reservation, so both sent 1, 2, 3...: a
    # frame recorded from one is a fresh frame for the other's receiver. The second one must
    # be refused while the first runs; once the first has ended it resumes above it.
    first, first_persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    used_first = _send(first, first_persistence, 50)
    with pytest.raises(SecOcError, match=r"BRAKE_PRESSURE_CMD.*another process"):
        open_secoc(key_file, CODEC, *ECU_ROLE)
    # The other role (different entries) shares the file with it as before.
    _, plant_persistence = open_secoc(key_file, CODEC, *PLANT_ROLE)
    plant_persistence.close()
    first_persistence.close()
    second, second_persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    used_second = _send(second, second_persistence, 50)
    second_persistence.close()
    assert min(used_second) > max(used_first)


def test_a_second_name_of_the_key_file_is_refused_not_a_second_state(key_file: Path) -> None:
    # The state and the senders' ownership locks are found by the key file's name: through a
    # second name of the same key (a link beside it) a second ECU got a state and a lock of
    # its own, was not refused while the first ran, and both sent freshness 1, 2, 3...: the
    # same frames byte for byte, each a replay of the other's.
    link = key_file.with_name("ecu.key")
    link.symlink_to(key_file.name)
    first, first_persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    assert _send(first, first_persistence, 3) == [1, 2, 3]
    try:
        with pytest.raises(SecOcError, match="is a symbolic link") as info:
            open_secoc(link, CODEC, *ECU_ROLE)
        assert "\n" not in str(info.value)
    finally:
        first_persistence.close()
    assert not state_path(link).exists()
    # A hard link is a second name too: neither name can tell which state is the key's.
    link.unlink()
    os.link(key_file, link)
    for name in (key_file, link):
        with pytest.raises(SecOcError, match="has 2 names"):
            open_secoc(name, CODEC, *ECU_ROLE)


def _hold_transmitter(key: str, ready: Connection, done: Connection) -> None:
    open_secoc(key, CODEC, *ECU_ROLE)
    ready.send(True)
    done.poll(30)
    os._exit(0)


def test_a_transmitter_in_another_process_is_refused_until_it_dies(key_file: Path) -> None:
    ctx = multiprocessing.get_context("fork")
    ready_rx, ready_tx = ctx.Pipe(duplex=False)
    done_rx, done_tx = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_hold_transmitter, args=(str(key_file), ready_tx, done_rx))
    proc.start()
    assert ready_rx.poll(30)
    with pytest.raises(SecOcError, match="another process"):
        open_secoc(key_file, CODEC, *ECU_ROLE)
    done_tx.send(True)
    proc.join(timeout=30)
    _, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)  # its lock went with it
    persistence.close()


# ---------------------------------------------------------------------------- a damaged state
@pytest.mark.parametrize(
    "entries",
    [
        {"BRAKE_PRESSURE_CMD/tx": "500"},  # hand-edited: a string
        {"BRAKE_PRESSURE_CMD/tx": 500.0},
        {"BRAKE_PRESSURE_CMD/tx": -1},
        {"BRAKE_PRESSURE_CMD/tx": True},
        {"BRAKE_PRESSURE_CMD/tx": 1 << 64},
        [["BRAKE_PRESSURE_CMD/tx", 500]],  # entries not an object
    ],
)
def test_a_damaged_entry_of_this_key_is_one_line_not_a_restart_from_0(
    key_file: Path, entries: object
) -> None:
    # Read as 0, a damaged reservation restarts the transmitter at 1 with a key that has sent
    # values up to it already: every recorded frame above 1 becomes fresh again.
    state = {"fingerprint": fingerprint(read_key(key_file)), "entries": entries}
    state_path(key_file).write_text(json.dumps(state))
    with pytest.raises(SecOcError, match=r"freshness state .*(entry|entries)"):
        open_secoc(key_file, CODEC, *ECU_ROLE)


def test_an_empty_state_file_is_one_line_not_a_restart_from_0(key_file: Path) -> None:
    # What a power loss between the write and the rename can leave on some file systems.
    state_path(key_file).write_text("")
    with pytest.raises(SecOcError, match="not JSON"):
        open_secoc(key_file, CODEC, *ECU_ROLE)


def test_a_durable_reservation_also_syncs_the_directory(
    key_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # os.replace is durable only once the directory is: after a power loss the old file (an
    # older reservation, whose values were sent since) would be back without it.
    synced: list[str] = []
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        synced.append("dir" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file")
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    _, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    persistence.close()
    assert synced[:2] == ["file", "dir"], synced


def test_a_full_disk_stops_the_sender_at_its_reservation_not_the_process(
    key_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A state write that fails (disk full, directory gone read-only) in the middle of a run
    # raised out of the runner and ended the ECU. The safe outcome needs no exception: the
    # reservation is not extended, so the transmitter stops at its limit (never a reused
    # value), and a later write that succeeds extends it again.
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    tx = context.transmitter(spec)
    real_mkstemp = tempfile.mkstemp

    def full(*args: object, **kwargs: object) -> tuple[int, str]:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(tempfile, "mkstemp", full)
    sent = 0
    for i in range(3 * RESERVATION_BLOCK):
        if tx.secure(cmd(i)) is not None:
            sent += 1
        persistence.after_event()  # must not raise
    assert sent == RESERVATION_BLOCK and tx.exhausted == 2 * RESERVATION_BLOCK
    assert persistence.write_failures > 0
    monkeypatch.setattr(tempfile, "mkstemp", real_mkstemp)
    persistence.after_event()
    assert tx.secure(cmd(0)) is not None
    persistence.close()
    stored = json.loads(state_path(key_file).read_text())["entries"]["BRAKE_PRESSURE_CMD/tx"]
    assert stored >= tx.latest  # (the close gives back the values above the last one used)


def test_a_key_replaced_under_a_running_process_keeps_the_new_keys_state(
    key_file: Path,
) -> None:
    # The key file is replaced while a plant with the old key runs on; an ECU started with the
    # new key reserves its values. The old plant's saves must not overwrite the new key's
    # state (that would erase the new ECU's reservation, and after a crash that ECU would
    # resume at 0 and reuse values it had sent): they are refused (counted, its senders stop
    # at their reservation).
    old_context, old_plant = open_secoc(key_file, CODEC, *PLANT_ROLE)
    old_plant.after_event()
    key_file.unlink()
    create_key_file(key_file)
    new_context, new_ecu = open_secoc(key_file, CODEC, *ECU_ROLE)
    _send(new_context, new_ecu, 100)
    reserved = json.loads(state_path(key_file).read_text())["entries"]["BRAKE_PRESSURE_CMD/tx"]
    assert reserved >= 100
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    old_context.receiver(spec).commit(42)  # the old plant moves on and saves
    old_plant.after_event()
    assert old_plant.write_failures == 1
    new_ecu.release()  # the new ECU crashes and restarts
    restarted, _ = open_secoc(key_file, CODEC, *ECU_ROLE)
    assert restarted.transmitter(spec).latest >= reserved > 100
    data = json.loads(state_path(key_file).read_text())
    assert data["fingerprint"] == fingerprint(read_key(key_file))


def test_a_stale_state_of_an_old_key_is_replaced_once(tmp_path: Path, key_file: Path) -> None:
    # The ordinary key change (nothing running): the new key's first save replaces the old
    # key's state and every later save goes on.
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    _send(context, persistence, 10)
    persistence.close()
    key_file.unlink()
    create_key_file(key_file)
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    _send(context, persistence, 3 * RESERVATION_BLOCK)
    persistence.close()
    assert persistence.write_failures == 0
    assert json.loads(state_path(key_file).read_text())["fingerprint"] == fingerprint(
        read_key(key_file)
    )


# ---------------------------------------------------------------------------- the end of a key
def _stored_tx(key_file: Path, value: int) -> None:
    state = {"fingerprint": fingerprint(read_key(key_file)), "entries": {TX_ENTRY: value}}
    state_path(key_file).write_text(json.dumps(state))
    state_path(key_file).chmod(0o600)


TX_ENTRY = "BRAKE_PRESSURE_CMD/tx"


@pytest.mark.parametrize("left", [0, 1, 116, RESERVATION_BLOCK - 1])
def test_a_key_with_fewer_values_left_than_a_run_reserves_is_refused_at_the_start(
    key_file: Path, left: int
) -> None:
    # The reservation above the stored entry would pass 2**64-1, a state every later start
    # must refuse as damaged: refused at the start instead, the state as it was.
    _stored_tx(key_file, FRESHNESS_MAX - left)
    before = state_path(key_file).read_text()
    with pytest.raises(
        SecOcError,
        match=rf"freshness of BRAKE_PRESSURE_CMD exhausted: {left} values? left, fewer than "
        rf"the {RESERVATION_BLOCK} a run reserves; create a new key with brake-keygen",
    ):
        open_secoc(key_file, CODEC, *ECU_ROLE)
    assert state_path(key_file).read_text() == before


def test_the_last_values_of_a_key_are_used_and_never_reserved_beyond_the_maximum(
    key_file: Path,
) -> None:
    # Started with a block and some left, a run uses every value up to 2**64-1, its
    # reservations capped there; then its sender stops (counted), and the next start is refused.
    left = RESERVATION_BLOCK + 72
    _stored_tx(key_file, FRESHNESS_MAX - left)
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    writes = []

    def reserved_within_the_maximum(tx: FreshnessTransmitter) -> None:
        writes.append(persistence.store.writes)
        stored = json.loads(state_path(key_file).read_text())["entries"][TX_ENTRY]
        assert tx.limit is not None and tx.latest <= tx.limit <= stored <= FRESHNESS_MAX

    values = _send(context, persistence, left, reserved_within_the_maximum)
    assert values[-1] == FRESHNESS_MAX
    assert writes[-1] - writes[0] <= 2  # capped at the maximum: not one write per frame
    (tx,) = context.transmitters.values()
    assert tx.secure(cmd(0)) is None and tx.exhausted == 1
    persistence.close()
    assert json.loads(state_path(key_file).read_text())["entries"] == {TX_ENTRY: FRESHNESS_MAX}
    with pytest.raises(SecOcError, match="exhausted: 0 values left"):
        open_secoc(key_file, CODEC, *ECU_ROLE)


def test_a_key_with_a_block_left_still_runs(key_file: Path) -> None:
    _stored_tx(key_file, FRESHNESS_MAX - RESERVATION_BLOCK)
    context, persistence = open_secoc(key_file, CODEC, *ECU_ROLE)
    assert json.loads(state_path(key_file).read_text())["entries"][TX_ENTRY] == FRESHNESS_MAX
    assert _send(context, persistence, 3) == [
        FRESHNESS_MAX - RESERVATION_BLOCK + k for k in (1, 2, 3)
    ]
    persistence.close()
