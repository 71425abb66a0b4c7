"""``--log PATH`` in a shared directory (sticky and world-writable, as ``/tmp``) never writes
through a symbolic link, or into a file, that another user planted at PATH: the kernel's
``fs.protected_symlinks`` / ``fs.protected_regular`` rule, kept whatever the host's settings
(this host has both off). A link of our own, or anything in a directory of our own, is as
before.

Another user's link is made by ``lchown``: root only (skipped otherwise).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import can
import pytest
from can.io.generic import MessageWriter

import vbus.log
from dbc.frame import Frame
from tools.nodes import ecu_cli, plant_cli
from vbus.convert import to_message
from vbus.errors import VbusError
from vbus.log import (
    CREATE_TRIES,
    LOG_SUFFIXES,
    check_log_path,
    create_log_file,
    open_log_writer,
    read_log,
    write_log,
)
from vbus.result import LoggedFrame

OTHER_UID = 4242  # a user who is not us
FRAMES = [LoggedFrame(1_000_000, "ecu", Frame(0x100, b"\x01\x02"), 900_000)]
PRECIOUS = "the victim's own file\n"
needs_root = pytest.mark.skipif(os.geteuid() != 0, reason="lchown to another user needs root")


def _shared(tmp_path: Path) -> Path:
    """A sticky world-writable directory, as /tmp."""
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o1777)
    return shared


def _victim(tmp_path: Path) -> Path:
    """A file of ours elsewhere that another user would like our node to overwrite."""
    victim = tmp_path / "victim.txt"
    victim.write_text(PRECIOUS, encoding="utf-8")
    return victim


def _planted_link(at: Path, to: Path, uid: int = OTHER_UID) -> Path:
    at.symlink_to(to)
    os.lchown(at, uid, uid)
    return at


@needs_root
def test_a_link_another_user_planted_in_a_shared_directory_is_not_written_through(
    tmp_path: Path,
) -> None:
    # write_log must not follow the link: the victim's content stays, the link stays a link.
    victim = _victim(tmp_path)
    link = _planted_link(_shared(tmp_path) / "brake.log", victim)
    with pytest.raises(VbusError) as raised:
        write_log(FRAMES, link)
    assert str(raised.value) == (
        f"--log {link}: a symbolic link of another user (uid {OTHER_UID}) in the shared "
        f"directory {link.parent}: not followed (it may point at any file we may write); "
        "remove it or log elsewhere"
    )
    assert victim.read_text(encoding="utf-8") == PRECIOUS and link.is_symlink()
    with pytest.raises(VbusError, match="a symbolic link of another user"):
        check_log_path(link)  # the command lines' check, before any work


@needs_root
def test_a_file_another_user_planted_in_a_shared_directory_is_not_written(
    tmp_path: Path,
) -> None:
    planted = _shared(tmp_path) / "brake.log"
    planted.write_text(PRECIOUS, encoding="utf-8")
    os.chown(planted, OTHER_UID, OTHER_UID)
    with pytest.raises(VbusError, match=rf"a file of another user \(uid {OTHER_UID}\)"):
        write_log(FRAMES, planted)
    assert planted.read_text(encoding="utf-8") == PRECIOUS


@needs_root
@pytest.mark.parametrize(
    "main,extra", [(plant_cli.main, ["--wait-ecu-s", "0"]), (ecu_cli.main, ["--duration-s", "5"])]
)
def test_the_node_commands_refuse_it_in_one_line_before_any_work(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    main: Callable[[list[str]], int],
    extra: list[str],
) -> None:
    victim = _victim(tmp_path)
    link = _planted_link(_shared(tmp_path) / "node.log", victim)
    assert main(["-i", "virtual", "-c", "log-links", "--log", str(link), *extra]) == 1
    captured = capsys.readouterr()
    (line,) = captured.err.strip().splitlines()
    assert line.endswith(
        f"error: --log {link}: a symbolic link of another user (uid {OTHER_UID}) in the "
        f"shared directory {link.parent}: not followed (it may point at any file we may "
        "write); remove it or log elsewhere"
    )
    assert captured.out == "" and victim.read_text(encoding="utf-8") == PRECIOUS


def test_our_own_link_in_a_shared_directory_is_followed(tmp_path: Path) -> None:
    target = tmp_path / "mine.log"
    link = _shared(tmp_path) / "brake.log"
    link.symlink_to(target)  # ours: the kernel's rule follows it too
    assert write_log(FRAMES, link) == 1
    assert [frame for _, frame in read_log(target)] == [FRAMES[0].frame]


@needs_root
def test_the_directory_owners_link_is_followed(tmp_path: Path) -> None:
    shared = _shared(tmp_path)
    os.chown(shared, OTHER_UID, OTHER_UID)  # their directory: their links are theirs to make
    target = tmp_path / "theirs.log"
    link = _planted_link(shared / "brake.log", target)
    assert write_log(FRAMES, link) == 1 and target.exists()


@needs_root
def test_a_directory_of_our_own_is_as_before(tmp_path: Path) -> None:
    # Not shared (no sticky bit, not world-writable): a link is followed, whoever made it.
    victim = _victim(tmp_path)
    link = _planted_link(tmp_path / "brake.log", victim)
    assert write_log(FRAMES, link) == 1
    assert [frame for _, frame in read_log(link)] == [FRAMES[0].frame]


def test_a_new_log_in_a_shared_directory_is_created_by_us_not_through_a_link(
    tmp_path: Path,
) -> None:
    path = _shared(tmp_path) / "new.log"
    create_log_file(path)
    status = os.lstat(path)
    assert path.is_file() and not path.is_symlink() and status.st_uid == os.geteuid()
    assert status.st_size == 0
    assert write_log(FRAMES, path) == 1  # then written by python-can, by name, as before


class _Racer:
    """Another user racing our creation of ``at``: a link to ``to`` is planted just before our
    ``O_EXCL`` create, and, the first ``hides`` times we look at the name, removed for that
    look and planted again right after (the reviewer's simulated race: os.open and os.lstat
    wrapped)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, at: Path, to: Path, hides: int) -> None:
        self.at, self.to, self.hides = at, to, hides
        self.real_open, self.real_lstat = os.open, os.lstat
        monkeypatch.setattr(os, "open", self.open)
        monkeypatch.setattr(os, "lstat", self.lstat)

    def _there(self) -> bool:
        try:
            self.real_lstat(self.at)
        except FileNotFoundError:
            return False
        return True

    def plant(self) -> None:
        if not self._there():
            self.at.symlink_to(self.to)
            if os.geteuid() == 0:
                os.lchown(self.at, OTHER_UID, OTHER_UID)

    def open(self, path: str | os.PathLike[str], flags: int, *args: int) -> int:
        if os.fspath(path) == os.fspath(self.at) and flags & os.O_EXCL:
            self.plant()
        return self.real_open(path, flags, *args)

    def lstat(
        self, path: str | os.PathLike[str], *args: object, **kwargs: object
    ) -> os.stat_result:
        if os.fspath(path) == os.fspath(self.at) and self.hides and self._there():
            self.hides -= 1
            self.at.unlink()
            try:
                return self.real_lstat(path)
            finally:
                self.plant()
        return self.real_lstat(path, *args, **kwargs)  # type: ignore[arg-type]


def _raced_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, hides: int
) -> tuple[VbusError, _Racer, Path]:
    """``write_log`` to ``name`` in a shared directory while a :class:`_Racer` (``hides``)
    plants a link there to the victim: the error it must raise, the racer and the path, once
    the victim is checked untouched."""
    victim = _victim(tmp_path)
    path = _shared(tmp_path) / name
    racer = _Racer(monkeypatch, path, victim, hides=hides)
    with pytest.raises(VbusError) as raised:
        write_log(FRAMES, path)
    monkeypatch.undo()
    assert victim.read_text(encoding="utf-8") == PRECIOUS
    return raised.value, racer, path


@needs_root
def test_a_link_removed_and_planted_again_while_we_look_is_still_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The link vanishes between the failed create and the look that follows, then is planted
    # again: the look is retried until it sees the link, and the victim is never opened.
    error, racer, _ = _raced_write(tmp_path, monkeypatch, "brake.asc", hides=1)
    assert f"a symbolic link of another user (uid {OTHER_UID})" in str(error)
    assert racer.hides == 0  # the race did happen


def test_a_name_emptied_at_every_look_ends_in_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    error, _, link = _raced_write(tmp_path, monkeypatch, "brake.log", hides=CREATE_TRIES)
    assert str(error) == (
        f"--log {link}: something at that name in the shared directory {link.parent} "
        f"vanished each time, {CREATE_TRIES} times (another user racing us?); log elsewhere"
    )


def test_a_file_replaced_after_our_creation_is_refused_before_it_is_truncated(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Only the directory's owner (here: us) or root can replace our name in a sticky directory;
    # if it is replaced anyway (here by a link to the victim), the file opened is not the one
    # created: refused before it is truncated, so the victim is neither truncated nor written.
    victim = _victim(tmp_path)
    path = _shared(tmp_path) / "brake.log"
    real_create = vbus.log.create_log_file

    def create_then_replace(
        at: str | os.PathLike[str], option: str = "--log"
    ) -> tuple[int, int] | None:
        found = real_create(at, option)
        os.rename(at, f"{os.fspath(at)}.ours")  # (kept: its inode is not reused)
        Path(at).symlink_to(victim)
        return found

    monkeypatch.setattr(vbus.log, "create_log_file", create_then_replace)
    with pytest.raises(VbusError) as raised:
        write_log(FRAMES, path)
    assert str(raised.value) == (
        f"--log {path}: the file opened is not the one created there (replaced in between); "
        "log elsewhere"
    )
    assert victim.read_text(encoding="utf-8") == PRECIOUS


def test_a_file_a_writer_opened_by_name_is_checked_after(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A writer that only takes a name (gzip-compressed logs): the file it opened is compared.
    path = _shared(tmp_path) / "brake.log.gz"
    real_logger = can.Logger

    def replacing_logger(filename: str) -> MessageWriter:
        os.rename(filename, f"{filename}.ours")  # (kept: its inode is not reused)
        Path(filename).write_text("", encoding="utf-8")  # another file at the name
        return real_logger(filename)

    monkeypatch.setattr(can, "Logger", replacing_logger)
    with pytest.raises(VbusError, match="the file opened is not the one created there"):
        write_log(FRAMES, path)
    monkeypatch.undo()
    assert write_log(FRAMES, tmp_path / "shared" / "other.log.gz") == 1  # unreplaced: written


@needs_root
def test_a_directory_link_another_user_planted_on_the_way_is_not_followed(
    tmp_path: Path,
) -> None:
    # Every directory on the way is checked, not only the last name: /tmp/logs links to their
    # own directory, where brake.asc links to the victim, and the log must not reach it.
    victim = _victim(tmp_path)
    theirs = tmp_path / "their_dir"
    theirs.mkdir()
    os.chown(theirs, OTHER_UID, OTHER_UID)
    _planted_link(theirs / "brake.asc", victim)
    logs = _planted_link(_shared(tmp_path) / "logs", theirs)
    path = logs / "brake.asc"
    expected = (
        f"--log {path}: {logs} is a symbolic link of another user (uid {OTHER_UID}) in the "
        f"shared directory {logs.parent}: not followed (it may lead to any directory); remove "
        "it or log elsewhere"
    )
    for attempt in (check_log_path, lambda p: write_log(FRAMES, p)):
        with pytest.raises(VbusError) as raised:
            attempt(path)
        assert str(raised.value) == expected
    assert victim.read_text(encoding="utf-8") == PRECIOUS


def test_our_own_directory_link_in_a_shared_directory_is_followed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Ours: followed, also through a relative path; the directory it leads to (shared as
    # well here) is where the rule applies: the new log is created there by us.
    (tmp_path / "elsewhere").mkdir()
    inner = _shared(tmp_path / "elsewhere")
    link = _shared(tmp_path) / "logs"
    link.symlink_to(inner)
    monkeypatch.chdir(tmp_path)
    relative = Path("shared") / "logs" / "." / "brake.log"
    assert write_log(FRAMES, relative) == 1
    assert (inner / "brake.log").is_file() and not (inner / "brake.log").is_symlink()
    assert [frame for _, frame in read_log(inner / "brake.log")] == [FRAMES[0].frame]


def test_a_hard_link_to_a_file_of_ours_in_a_shared_directory_is_not_written(
    tmp_path: Path,
) -> None:
    # Another user may hard-link a file of ours into /tmp (fs.protected_hardlinks off): it has
    # our owner, so only its link count tells; refused on it, the victim is not truncated.
    victim = _victim(tmp_path)
    planted = _shared(tmp_path) / "brake.log"
    os.link(victim, planted)
    with pytest.raises(VbusError) as raised:
        write_log(FRAMES, planted)
    assert str(raised.value) == (
        f"--log {planted}: a file with 2 hard links in the shared directory {planted.parent}: "
        "not written (another user may have linked a file of ours there); remove it or log "
        "elsewhere"
    )
    with pytest.raises(VbusError, match="a file with 2 hard links"):
        check_log_path(planted)
    assert victim.read_text(encoding="utf-8") == PRECIOUS


@needs_root
def test_where_our_own_link_leads_the_rule_applies_again(tmp_path: Path) -> None:
    # Our link /tmp/brake.log -> /var/tmp/logs/brake.log, /var/tmp/logs another user's link to
    # their directory: the kernel refuses to follow it there, and so must the log's opening.
    victim = _victim(tmp_path)
    theirs = tmp_path / "their_dir"
    theirs.mkdir()
    os.chown(theirs, OTHER_UID, OTHER_UID)
    _planted_link(theirs / "brake.log", victim)
    (tmp_path / "other").mkdir()
    logs = _planted_link(_shared(tmp_path / "other") / "logs", theirs)
    ours = _shared(tmp_path) / "brake.log"
    ours.symlink_to(logs / "brake.log")
    for attempt in (check_log_path, lambda p: write_log(FRAMES, p)):
        with pytest.raises(VbusError, match=rf"{logs} is a symbolic link of another user"):
            attempt(ours)
    assert victim.read_text(encoding="utf-8") == PRECIOUS


def test_our_own_link_to_a_new_name_in_a_shared_directory_creates_it_there(
    tmp_path: Path,
) -> None:
    (tmp_path / "other").mkdir()
    there = _shared(tmp_path / "other") / "brake.log"
    ours = _shared(tmp_path) / "brake.log"
    ours.symlink_to(there)
    found = create_log_file(ours)
    status = os.lstat(there)
    assert found == (status.st_dev, status.st_ino) and not there.is_symlink()
    assert write_log(FRAMES, ours) == 1
    assert [frame for _, frame in read_log(there)] == [FRAMES[0].frame]


@pytest.mark.parametrize("suffix", sorted(LOG_SUFFIXES))
def test_every_log_format_written_in_a_shared_directory_reads_back(
    tmp_path: Path, suffix: str
) -> None:
    # There the writer is handed the file we opened, not its name.
    path = _shared(tmp_path) / f"brake{suffix}"
    path.write_bytes(b"stale content longer than nothing\\n" * 100)  # ours: truncated, reused
    assert write_log(FRAMES, path) == 1
    assert [frame for _, frame in read_log(path)] == [FRAMES[0].frame]  # (ASC/BLF: times from 0)


@pytest.mark.parametrize("suffix", [".csv", ".trc", ".txt"])
def test_every_writer_handed_our_file_writes_in_a_shared_directory(
    tmp_path: Path, suffix: str
) -> None:
    # The library's other python-can formats go through the same open file; the file's name
    # stays the path (the TRC writer reads it: an os.fdopen'ed file, named by its fd, crashed
    # it with a TypeError).
    path = _shared(tmp_path) / f"brake{suffix}"
    writer = open_log_writer(path)
    try:
        writer.on_message_received(to_message(FRAMES[0].frame, 0.001))
    finally:
        writer.stop()
    assert path.stat().st_size > 0


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_a_node_logs_into_a_shared_directory_through_the_file_it_opened(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str
) -> None:
    # The wall-clock runner's log: handed the file checked there, flushed and closed as usual.
    path = _shared(tmp_path) / f"ecu{suffix}"
    argv = ["-i", "virtual", "-c", "log-shared", "--log", str(path), "--duration-s", "0.3"]
    assert ecu_cli.main(argv) == 0, capsys.readouterr().err
    assert not path.is_symlink() and os.lstat(path).st_uid == os.geteuid()
    assert len(read_log(path)) > 0  # the ECU's periodic frames


def test_a_fifo_of_ours_in_a_shared_directory_is_written_into(tmp_path: Path) -> None:
    # Ours, not a regular file: neither truncated nor counted as hard-linked; a reader gets it.
    fifo = _shared(tmp_path) / "brake.log"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # so that the writer's open returns
    try:
        assert write_log(FRAMES, fifo) == 1
        assert os.read(reader, 4096).decode().startswith("(0.001000) vcan0 100#0102")
    finally:
        os.close(reader)


def test_a_directory_at_the_name_is_not_taken_for_hard_links(tmp_path: Path) -> None:
    (_shared(tmp_path) / "brake.log").mkdir()  # st_nlink 2, as every directory
    with pytest.raises(VbusError, match="is a directory"):
        check_log_path(tmp_path / "shared" / "brake.log")
    with pytest.raises(VbusError, match="cannot write: Is a directory"):
        write_log(FRAMES, tmp_path / "shared" / "brake.log")
