"""A results file is replaced whole or not at all: a writer killed or failing mid-write (here a
file size limit, ``RLIMIT_FSIZE``, cuts the write at a known byte) leaves the previous file as
it was. Before, ``write_json`` truncated the file first: a crash left the first bytes of the new
one and the old results were gone."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tools.common import output
from tools.common.output import STALE_TEMP_S, write_text_atomic

#: Bytes a child may write to one file: far less than the new document, more than the old one.
LIMIT_BYTES = 4096

# The child writes a large record with write_json (the study's, the jitter suite's and the
# benchmarks' results files) under the limit. With SIGXFSZ at the kernel's default it is killed
# at the write that crosses the limit (a crash mid-write); ignored, that write raises EFBIG (as
# a full disk raises ENOSPC).
CHILD = textwrap.dedent(
    """
    import resource, signal, sys
    from dataclasses import dataclass
    from tools.common.records import Record, write_json

    @dataclass(frozen=True, slots=True)
    class Rows(Record):
        values: list[int]

    # (Python starts with SIGXFSZ ignored.)
    signal.signal(signal.SIGXFSZ, signal.SIG_DFL if sys.argv[2] == "kill" else signal.SIG_IGN)
    limit = int(sys.argv[3])
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    write_json(sys.argv[1], Rows(list(range(20_000))))
    """
)


def _write_in_child(target: Path, mode: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", CHILD, str(target), mode, str(LIMIT_BYTES)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=Path(__file__).resolve().parents[3],
    )


def _old_results(tmp_path: Path) -> tuple[Path, bytes]:
    target = tmp_path / "results.json"
    old = (json.dumps({"values": [1, 2, 3]}, indent=1) + "\n").encode()
    target.write_bytes(old)
    return target, old


def test_a_writer_killed_mid_write_leaves_the_previous_results_whole(tmp_path: Path) -> None:
    target, old = _old_results(tmp_path)
    done = _write_in_child(target, "kill")
    assert done.returncode == -signal.SIGXFSZ, done.stderr
    assert target.read_bytes() == old  # not the new file's first bytes


def test_a_write_that_fails_leaves_the_previous_results_and_no_temporary_file(
    tmp_path: Path,
) -> None:
    target, old = _old_results(tmp_path)
    done = _write_in_child(target, "error")
    assert done.returncode == 1
    assert "File too large" in done.stderr
    assert target.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


def test_the_file_is_replaced_whole_with_the_users_mode(tmp_path: Path) -> None:
    target = tmp_path / "out.json"
    write_text_atomic(target, "one\n")
    write_text_atomic(target, "two\n", durable=False)
    assert target.read_text(encoding="utf-8") == "two\n"
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_a_symlink_planted_at_the_path_is_replaced_and_its_target_never_written(
    tmp_path: Path,
) -> None:
    victim = tmp_path / "victim"
    victim.write_text("precious\n", encoding="utf-8")
    link = tmp_path / "results.json"
    link.symlink_to(victim)
    write_text_atomic(link, "{}\n")
    assert victim.read_text(encoding="utf-8") == "precious\n"
    assert not link.is_symlink()
    assert link.read_text(encoding="utf-8") == "{}\n"


def test_a_missing_directory_is_an_os_error_and_creates_nothing(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        write_text_atomic(tmp_path / "gone" / "results.json", "{}\n")
    assert list(tmp_path.iterdir()) == []


def test_a_read_only_results_file_is_refused_as_open_refused_it(tmp_path: Path) -> None:
    # ``chmod 444 results.json`` protects a good result: before the atomic write, open() raised
    # PermissionError; os.replace needs only a writable directory and replaced it. The mode
    # bits decide even for root (these tests run as root, for whom os.access is always True).
    target, old = _old_results(tmp_path)
    target.chmod(0o444)
    with pytest.raises(PermissionError) as raised:
        write_text_atomic(target, "{}\n")
    assert raised.value.errno == errno.EACCES
    assert raised.value.filename == str(target)
    assert target.read_bytes() == old
    assert target.stat().st_mode & 0o777 == 0o444
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


def test_a_file_the_user_may_not_write_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Another user's 0o644 file in a directory we may write: os.access says no (simulated: the
    # tests run as root), and the file is left as it is.
    target, old = _old_results(tmp_path)
    asked: list[tuple[str, int]] = []

    def access(path: object, mode: int, **kwargs: object) -> bool:
        asked.append((os.fspath(path), mode))  # type: ignore[arg-type]
        return False

    monkeypatch.setattr(os, "access", access)
    with pytest.raises(PermissionError):
        write_text_atomic(target, "{}\n")
    assert asked == [(str(target), os.W_OK)]
    assert target.read_bytes() == old


@pytest.mark.parametrize("mode", [0o600, 0o640, 0o664, 0o604], ids=oct)
def test_an_existing_files_mode_is_kept(tmp_path: Path, mode: int) -> None:
    # The replacement keeps the file's mode, not the umask's (0o644 here): a private 0o600
    # file stays private.
    target, _ = _old_results(tmp_path)
    target.chmod(mode)
    umask = os.umask(0o022)
    try:
        write_text_atomic(target, "{}\n")
    finally:
        os.umask(umask)
    assert target.read_text(encoding="utf-8") == "{}\n"
    assert target.stat().st_mode & 0o7777 == mode


def _open_fds() -> set[str]:
    return set(os.listdir("/proc/self/fd"))


def test_a_failing_fdopen_leaks_no_descriptor(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target, old = _old_results(tmp_path)

    def fdopen(*_args: object, **_kwargs: object) -> object:
        raise MemoryError

    before = _open_fds()
    monkeypatch.setattr(os, "fdopen", fdopen)
    with pytest.raises(MemoryError):
        write_text_atomic(target, "{}\n")
    monkeypatch.undo()
    assert _open_fds() == before  # the temporary file's descriptor is closed too
    assert target.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


@pytest.mark.skipif(os.geteuid() != 0, reason="giving the file to another user needs root")
def test_set_id_bits_of_another_users_file_are_not_given_to_ours(tmp_path: Path) -> None:
    # The new file is owned by the writer: a set-user-ID bit kept from another user's file
    # would make it set-user-ID to the writer (root here).
    target, _ = _old_results(tmp_path)
    os.chown(target, 65534, 65534)
    target.chmod(0o6644)
    write_text_atomic(target, "{}\n")
    status = target.stat()
    assert (status.st_uid, status.st_mode & 0o7777) == (os.geteuid(), 0o644)


TEMP_NAME = re.compile(r"\.results\.json\.[0-9]+\.[0-9a-f]{8}\.tmp")


def _age(path: Path, seconds: float) -> None:
    """Set ``path``'s modification time ``seconds`` in the past (not following a link)."""
    then = time.time() - seconds
    os.utime(path, (then, then), follow_symlinks=False)


def test_a_writer_killed_mid_save_leaves_a_named_temporary_the_next_save_removes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A killed writer's temporary file does not stay beside the results for ever.
    target, _ = _old_results(tmp_path)
    assert _write_in_child(target, "kill").returncode == -signal.SIGXFSZ
    (leftover,) = [p for p in tmp_path.iterdir() if p != target]
    assert TEMP_NAME.fullmatch(leftover.name), leftover.name  # the documented name
    write_text_atomic(target, "new\n")  # while it is recent it may be a live writer's: kept
    assert leftover.exists()
    _age(leftover, STALE_TEMP_S + 60)
    write_text_atomic(tmp_path / "other.json", "x\n")  # another file's save: not its leftover
    assert leftover.exists()
    monkeypatch.setattr(output, "_swept", set())  # a later process (each sweeps a path once)
    write_text_atomic(target, "newer\n")
    assert not leftover.exists() and target.read_text(encoding="utf-8") == "newer\n"


def test_only_our_own_stale_temporaries_of_the_file_are_removed(tmp_path: Path) -> None:
    target = tmp_path / "results.json"
    stale = tmp_path / ".results.json.4242.9f3ac1d2.tmp"
    kept = {
        "fresh": tmp_path / ".results.json.4243.00000000.tmp",  # a live writer's, perhaps
        "another file's": tmp_path / ".report.md.4242.9f3ac1d2.tmp",
        "not our pattern": tmp_path / ".results.json.4242.NOTHEX00.tmp",
        "no dot": tmp_path / "results.json.4242.9f3ac1d2.tmp",
    }
    for path in [stale, *kept.values()]:
        path.write_text("partial", encoding="utf-8")
    link = tmp_path / ".results.json.4244.9f3ac1d2.tmp"
    link.symlink_to(tmp_path / "elsewhere")  # a link of the pattern: never removed
    for path in [stale, link, *(p for name, p in kept.items() if name != "fresh")]:
        _age(path, STALE_TEMP_S + 60)
    write_text_atomic(target, "new\n")
    assert not stale.exists()
    assert all(path.exists() for path in kept.values()) and link.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [target.name, link.name, *(p.name for p in kept.values())]
    )


def test_a_save_that_fails_still_removes_the_stale_temporaries(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The sweep runs whether the save succeeds or not: on a full disk (which a leftover helps
    # fill) every save fails, and the leftover must still go.
    target, old = _old_results(tmp_path)
    stale = tmp_path / ".results.json.4242.9f3ac1d2.tmp"
    stale.write_text("partial", encoding="utf-8")
    _age(stale, STALE_TEMP_S + 60)

    def disk_full(_fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(output.os, "fsync", disk_full)
    with pytest.raises(OSError, match="No space left"):
        write_text_atomic(target, "new\n")
    assert not stale.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]
    assert target.read_bytes() == old


@pytest.mark.parametrize("through_link", [False, True])
def test_a_fifo_at_the_path_or_behind_a_link_is_refused_and_left_as_it_is(
    tmp_path: Path, through_link: bool
) -> None:
    # The rename would replace it by a regular file: as root, ``/dev/null`` would go for the
    # whole host (``/dev/stdout``, a link, likewise). Refused, nothing written, nothing left.
    fifo = tmp_path / "results.json"
    os.mkfifo(fifo)
    target = fifo
    if through_link:
        target = tmp_path / "link.json"
        target.symlink_to(fifo)
    with pytest.raises(OSError, match="not a regular file \\(a FIFO\\)") as caught:
        write_text_atomic(target, "{}\n")
    assert caught.value.errno == errno.EINVAL
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert not through_link or os.readlink(target) == str(fifo)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({fifo.name, target.name})


def test_a_link_to_a_character_device_is_refused_and_left_as_it_is(tmp_path: Path) -> None:
    # /dev/null itself is never at risk here: the link beside us is what the rename would take.
    link = tmp_path / "results.json"
    link.symlink_to(os.devnull)
    with pytest.raises(OSError, match="a character device"):
        write_text_atomic(link, "{}\n")
    assert os.readlink(link) == os.devnull
    assert stat.S_ISCHR(os.stat(os.devnull).st_mode)
