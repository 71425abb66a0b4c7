"""SecOC at the edge: the key file, and the freshness values kept across runs and crashes.

The nodes' SecOC state (:class:`dbc.secoc.SecOcContext`) is pure and in memory; here it is
given a key from a file and a life longer than one process.

Key file: 32 hex digits (one AES-128 key; whitespace around them ignored), readable by its
owner only. A file that group or others may access is refused, as ssh refuses a private key
(:func:`read_key`); :func:`create_key_file` writes a new one with mode 0600 and never
overwrites. A key file has one name: a symbolic link to one, or one with a hard link, is
refused too (the freshness state and the senders' locks below go by the name, so a second name
would be a second state, and two senders of one message, one per name, would send the same
values).

Freshness state: ``KEYFILE.freshness`` beside the key, JSON
``{"fingerprint": ..., "entries": {"BRAKE_PRESSURE_CMD/tx": n, ...}}``. The fingerprint is a
hash of the key, so a new key (or a state file of another key) starts every value at 0; a
state of this key that is not JSON (an empty file after a power loss) or holds an entry that is
not a value 0..2**64-1 (a hand edit) is refused, never read as 0, and so is a state file that
group or others can write (whoever lowers a receiver's entry has recorded frames replayed).
Its directory, and every directory above it up to ``/``, is checked as OpenSSH's StrictModes
does (:func:`check_state_directory`, from :func:`open_secoc`, and by ``brake-keygen`` before
it writes a key): each must be owned by the process's effective user or root, and not
writable by group or others unless it has the sticky bit (as ``/tmp``); whoever could rename
or delete the state, or rename its directory (or one above) away and back, would roll a
receiver back to an older value or to 0, which no process can tell from a first run. One
entry per message and direction, each written only by the process that owns it (the ECU owns
``BRAKE_PRESSURE_CMD/tx`` and ``BRAKE_DEMAND/rx``, the plant the other two), so an ECU and a
plant that share one key file never touch each other's entries: every update locks
``KEYFILE.freshness.lock`` (``fcntl.flock``), reads the file, merges its own entries (never
lowering a value but for the give-back below), writes a temporary file and ``os.replace``-s
it. Each transmitted message has one owner: a process that transmits it holds
``KEYFILE.freshness.MESSAGE.tx.lock`` (``flock``, dropped by the kernel at any exit) for its
whole run, and a second transmitter of it with the same key is refused (both would resume
above the same reservation and send the same values).

- Transmitter (``/tx``): the entry is a *reservation*, an upper bound of the values the
  process may use. It is written (the file and its directory fsync-ed, so that a power loss
  cannot bring back an older reservation) before any value under it goes out; a new one
  is written :data:`RESERVATION_BLOCK` ahead once half of the current block is used. After a
  restart or a crash the transmitter resumes above the stored reservation: no value is ever
  used twice, whatever moment the process died at. The jump it makes (at most one block, 128)
  stays under the 256 values a receiver's 8-bit reconstruction bridges, with room for frames
  lost around the restart; the fsync (a few ms) comes once per half block. A process that
  ends (:meth:`SecOcPersistence.close`, also after an error) lowers its entry to the last
  value it used, durably and while it still owns it: the jumps of failed starts would
  otherwise add up beyond any receiver's resynchronisation. Values end at 2**64-1
  (:data:`dbc.secoc.FRESHNESS_MAX`): no reservation is ever written above it, a transmitter
  with fewer than a block left there is refused at the start (``freshness of MESSAGE
  exhausted``: a new key is needed), and one that started with a block or more uses every
  value up to it, its last reservations capped there, then stops sending (counted in its
  ``exhausted``).
- Receiver (``/rx``): the latest accepted value, written after each event that moved it, in
  the runner's after-send phase (:class:`SecOcHost` calls it from ``settle``), never between a
  frame and its answer. A crash loses at most the frame accepted just before it (its replay
  would be accepted once after the restart).

A key file replaced while a process with the old key runs: the new key's processes own the
state from their first save; the old process's later saves are refused (a warning, counted as
write failures: its senders stop at their reservation) rather than written over the new key's
reservations.

Both ends must start from the same history: a receiver whose state was lost while its
transmitter went on (or the reverse) rejects everything; a new key resets both.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import json
import logging
import os
import secrets
import stat
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from dbc.codec import Codec
from dbc.secoc import FRESHNESS_MAX, KEY_BYTES, RX, TX, SecOcContext
from vbus.errors import VbusError
from vbus.input_file import NotTextError, open_regular_file, read_bounded, utf8_text
from vbus.node import Node

__all__ = [
    "RESERVATION_BLOCK",
    "FreshnessStore",
    "SecOcError",
    "SecOcHost",
    "SecOcPersistence",
    "add_secoc_key_argument",
    "check_state_directory",
    "create_key_file",
    "fingerprint",
    "open_secoc",
    "read_key",
    "run_key",
    "secoc_from_args",
    "state_path",
    "warn_unauthenticated",
]

#: Freshness values reserved ahead by a transmitter per persisted write (module docstring).
RESERVATION_BLOCK = 128

#: The largest freshness state read (bytes); one holds a few values, a few hundred bytes.
STATE_MAX_BYTES = 1 << 20

#: The largest key file read (bytes); one holds 32 hex digits and a newline.
KEY_MAX_BYTES = 4096

#: The whitespace around a key's digits: ASCII's (``bytes.strip``'s), as ``bytes.fromhex``.
_ASCII_SPACE = " \t\n\r\x0b\x0c"

_STATE_SUFFIX = ".freshness"
_LOCK_SUFFIX = ".lock"
_FINGERPRINT_LABEL = b"brake-ecu-emulator SecOC freshness state v1\x00"
_START_OVER = (
    "move it away to start over (and create a new key: a restart from 0 with the old key "
    "could reuse values)"
)


log = logging.getLogger(__name__)


class SecOcError(VbusError):
    """A key file or freshness state that cannot be used (one line for the user)."""


# ---------------------------------------------------------------------------- keys
def read_key(path: str | os.PathLike[str]) -> bytes:
    """The 16-byte key of a key file.

    Raises
    ------
    SecOcError
        Missing or unreadable file, not a regular file (a FIFO would block), a symbolic link
        or a file of more than one name (each name would have its own freshness state),
        permissions that let group or others access it, more than :data:`KEY_MAX_BYTES`, not
        UTF-8 text (:class:`vbus.input_file.NotTextError`'s words), or content other than 32
        hex digits.
    """
    name = os.fspath(path)
    try:
        named = os.lstat(name)
        if stat.S_ISLNK(named.st_mode):
            raise SecOcError(_second_name(name, "is a symbolic link"))
        with open_regular_file(name) as handle:
            status = os.fstat(handle.fileno())
            mode = status.st_mode
            if (status.st_dev, status.st_ino) != (named.st_dev, named.st_ino):
                # Replaced by something else (a link) between the two looks: look again.
                raise SecOcError(f"key file {name}: replaced while it was read; try again")
            if status.st_nlink != 1:
                raise SecOcError(_second_name(name, f"has {status.st_nlink} names (hard links)"))
            if mode & (stat.S_IRWXG | stat.S_IRWXO):
                raise SecOcError(
                    f"key file {name}: permissions {stat.S_IMODE(mode):04o} are too open "
                    f"(group or others can access it); chmod 600 {name}"
                )
            text = utf8_text(read_bounded(handle, KEY_MAX_BYTES), name)
    except OSError as exc:  # (NotTextError too: not UTF-8)
        raise SecOcError(f"key file {name}: {exc.strerror or exc}") from None
    digits = text.strip(_ASCII_SPACE)
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES or len(digits) != 2 * KEY_BYTES:
        raise SecOcError(f"key file {name}: expected {2 * KEY_BYTES} hex digits (AES-128)")
    return key


def _second_name(name: str, what: str) -> str:
    """The one line refusing a key file reached by, or having, a second name."""
    # The freshness state and the senders' ownership locks are found by the key file's name
    # (:func:`state_path`): under a second name the same key has a second state and a second
    # lock, and two senders of one message, one per name, would send the same values.
    return (
        f"key file {name}: {what}; its freshness state and sender lock go by its name, so a "
        "second name would let two senders reuse freshness values: give the file itself"
    )


def create_key_file(path: str | os.PathLike[str]) -> bytes:
    """Write a new random key to `path` (mode 0600); refuse an existing file. Returns the key."""
    name = os.fspath(path)
    key = secrets.token_bytes(KEY_BYTES)
    try:
        fd = os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise SecOcError(f"{name} exists: refusing to overwrite a key") from None
    except OSError as exc:
        raise SecOcError(f"{name}: {exc.strerror or exc}") from None
    with os.fdopen(fd, "w", encoding="ascii") as handle:
        handle.write(key.hex() + "\n")
        handle.flush()
        os.fsync(handle.fileno())
    return key


def fingerprint(key: bytes) -> str:
    """A hash of the key naming its freshness state (it reveals nothing usable of the key)."""
    return hashlib.sha256(_FINGERPRINT_LABEL + key).hexdigest()[:32]


def run_key(seed: int | str) -> bytes:
    """The per-run key of a simulated run: derived from its seed (reproducible, in memory)."""
    return hashlib.sha256(b"brake-ecu-emulator SecOC run key\x00" + str(seed).encode()).digest()[
        :KEY_BYTES
    ]


def state_path(key_path: str | os.PathLike[str]) -> Path:
    """Where the freshness state of a key file lives: beside it.

    Raises
    ------
    SecOcError
        ``key_path`` names no file (``.``, ``/``, empty): there is no "beside" it.
    """
    key = Path(key_path)
    if not key.name:
        raise SecOcError(f"key file {os.fspath(key_path)!r}: names a directory, not a file")
    return key.with_name(key.name + _STATE_SUFFIX)


def entry_name(message: str, direction: str) -> str:
    """``MESSAGE/tx`` or ``MESSAGE/rx``: the state file's entry of one counter."""
    return f"{message}/{direction}"


# ---------------------------------------------------------------------------- state file
class FreshnessStore:
    """The freshness state file of one key (module docstring).

    Parameters
    ----------
    path
        The state file (:func:`state_path` of the key file).
    key
        The key: only a state with its fingerprint is read.
    """

    def __init__(self, path: str | os.PathLike[str], key: bytes) -> None:
        self.path = Path(path)
        self._lock_path = self.path.with_name(self.path.name + _LOCK_SUFFIX)
        self._fingerprint = fingerprint(key)
        #: The other key's state found at the first read, which this key may replace; None
        #: until then (or when there was none). Any other foreign state met later means the
        #: key file was replaced while this process ran (see :meth:`update`).
        self._replaceable: str | None = None
        self._first_read = True
        #: Writes made (for the tests and the summary).
        self.writes = 0

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # releases the lock

    def _read(self) -> dict[str, int]:
        try:
            with open_regular_file(self.path) as handle:
                mode = stat.S_IMODE(os.fstat(handle.fileno()).st_mode)
                raw = read_bounded(handle, STATE_MAX_BYTES)
        except FileNotFoundError:
            self._first_read = False
            return {}
        except OSError as exc:
            raise SecOcError(f"freshness state {self.path}: {exc.strerror or exc}") from None
        if mode & (stat.S_IWGRP | stat.S_IWOTH):
            # Not secret (the values travel on the bus), but whoever can lower a receiver's
            # entry makes it accept the replay of every frame recorded since.
            raise SecOcError(
                f"freshness state {self.path}: permissions {mode:04o} let group or others "
                f"write it (a lowered value would let recorded frames be replayed); "
                f"chmod 600 {self.path}"
            )
        try:
            data = json.loads(utf8_text(raw, self.path))
        except NotTextError as exc:
            raise SecOcError(
                f"freshness state {self.path}: {exc.strerror}: {_START_OVER}"
            ) from None
        except (ValueError, RecursionError):
            # ValueError: json.JSONDecodeError, and an integer of more digits than Python
            # converts (sys.get_int_max_str_digits()), which is no freshness value either.
            raise SecOcError(f"freshness state {self.path} is not JSON: {_START_OVER}") from None
        found = data.get("fingerprint") if isinstance(data, dict) else None
        first, self._first_read = self._first_read, False
        if not isinstance(data, dict) or found != self._fingerprint:
            # Another key's state: this key starts at 0 and may replace the state it found
            # first. A different one appearing later is a newer key's, written by a process
            # started after the key file was replaced under this one: writing over it would
            # erase that key's reservations, and its transmitter would reuse values after a
            # restart.
            if first:
                self._replaceable = found if isinstance(found, str) else None
            elif found is not None and found != self._replaceable:
                raise SecOcError(
                    f"freshness state {self.path} now belongs to another key (the key file "
                    "was replaced while this process ran): this process's values are no "
                    "longer saved"
                )
            return {}
        # This key's state: anything damaged in it is refused, never read as 0 (a reservation
        # read as 0 would restart a transmitter at 1 with values it has sent already).
        entries = data.get("entries")
        if not isinstance(entries, dict):
            raise SecOcError(
                f"freshness state {self.path}: 'entries' is not an object: {_START_OVER}"
            )
        for name, value in entries.items():
            is_int = isinstance(value, int) and not isinstance(value, bool)
            if not (is_int and 0 <= value <= FRESHNESS_MAX):
                raise SecOcError(
                    f"freshness state {self.path}: entry {name!r} is {value!r}, not a value "
                    f"0..2**64-1: {_START_OVER}"
                )
        return dict(entries)

    def load(self) -> dict[str, int]:
        """Every entry stored for this key (empty for a new key)."""
        with self._locked():
            return self._read()

    def update(
        self, entries: dict[str, int], sync: bool = False, given_back: Iterable[str] = ()
    ) -> None:
        """Merge `entries` into the file (read, raise each to at least its value, replace).

        Only the given entries change: the other processes' are written back as read under
        the lock. `sync` makes the new file durable before it replaces the old one. The entries
        named in `given_back` are written as given even when that lowers them: a transmitter
        that owns its entry returning the part of its reservation it never used
        (:meth:`SecOcPersistence.close`).
        """
        lowered = set(given_back)
        with self._locked():
            merged = self._read()
            for name, value in entries.items():
                merged[name] = value if name in lowered else max(value, merged.get(name, 0))
            text = json.dumps(
                {"fingerprint": self._fingerprint, "entries": dict(sorted(merged.items()))},
                indent=1,
            )
            fd, tmp = tempfile.mkstemp(prefix=self.path.name + ".", dir=self.path.parent)
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as handle:
                    handle.write(text + "\n")
                    if sync:
                        handle.flush()
                        os.fsync(handle.fileno())
                os.replace(tmp, self.path)
            except BaseException:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
                raise
            if sync:
                # The rename is durable only once the directory is: without this, a power
                # loss could bring back the old file (an older reservation, values sent since).
                _fsync_directory(self.path.parent)
            self.writes += 1


#: The most symbolic links followed on the way to a state directory (the kernel's own limit).
_MAX_LINKS = 40


def check_state_directory(directory: str | os.PathLike[str]) -> None:
    """Refuse a directory in which another user could rename or delete the freshness state,
    or rename the directory itself (or one above it) away and back.

    As OpenSSH's StrictModes: the directory and every one above it up to ``/`` must be owned
    by this process's effective user or root, and not writable by group or others unless it
    has the sticky bit (as ``/tmp``: there only an entry's owner may rename or delete it). The
    directories checked are those of the path as given (made absolute; a symbolic link on it
    can be pointed elsewhere by whoever writes the directory it is in), those of each link's
    target in turn (a chain of links), and those of the path they all resolve to.

    Raises
    ------
    SecOcError
        A directory that cannot be looked at, or one that fails the rule above: one line naming
        the state's directory and the directory that fails.
    """
    name = os.fspath(directory)
    checked: set[Path] = set()
    # Each link on the way is followed one hop at a time, so that the directories of every
    # path in a chain of links are checked, not only those of the first and the last.
    pending = [Path(os.path.abspath(name)), Path(os.path.realpath(name))]
    links = 0
    while pending:
        start = pending.pop()
        for each in (start, *start.parents):
            if each in checked:
                continue
            checked.add(each)
            _check_one_directory(name, os.fspath(each))
            if each.is_symlink():
                links += 1
                if links > _MAX_LINKS:
                    raise SecOcError(f"freshness state directory {name}: too many symbolic links")
                try:
                    target = os.readlink(each)
                except OSError as exc:  # replaced meanwhile
                    raise SecOcError(f"freshness state directory {name}: {exc}") from None
                pending.append(Path(os.path.abspath(each.parent / target)))


def _check_one_directory(state_directory: str, name: str) -> None:
    """The StrictModes rule (:func:`check_state_directory`) for ``name``, one directory on
    the way to ``state_directory``."""
    where = (
        f"freshness state directory {name}"
        if os.path.abspath(state_directory) == name
        else f"freshness state directory {state_directory}: on its path, directory {name}"
    )
    try:
        status = os.stat(name)
    except OSError as exc:
        raise SecOcError(f"{where}: {exc.strerror or exc}") from None
    mode = status.st_mode
    # Whoever renames the state (or its directory) away and back, or deletes it, rolls a
    # receiver back to an older value or to 0 (no process can tell that from a first run):
    # replayed frames.
    rolls_back = "could rename or delete the state and have recorded frames replayed"
    if mode & (stat.S_IWGRP | stat.S_IWOTH) and not mode & stat.S_ISVTX:
        raise SecOcError(
            f"{where}: permissions {stat.S_IMODE(mode):04o} let group or others write it "
            f"(they {rolls_back}); chmod go-w {name}"
        )
    if status.st_uid not in (os.geteuid(), 0):
        raise SecOcError(
            f"{where}: owned by uid {status.st_uid}, neither this user nor root (its owner "
            f"{rolls_back}); keep the key in a directory of your own"
        )


def _fsync_directory(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# ---------------------------------------------------------------------------- persistence
class SecOcPersistence:
    """Keeps one node's :class:`SecOcContext` in its key's state file (module docstring).

    Use :func:`open_secoc` to make one with its context; call :meth:`after_event` after each
    event (off the reaction path) and :meth:`close` at the end.
    """

    def __init__(
        self,
        context: SecOcContext,
        store: FreshnessStore,
        saved_rx: dict[str, int],
        block: int = RESERVATION_BLOCK,
        owner_locks: Iterable[int] = (),
        resumed_tx: dict[str, int] | None = None,
    ) -> None:
        self.context = context
        self.store = store
        self._block = block
        self._saved_rx = dict(saved_rx)
        self._owner_locks = list(owner_locks)
        #: Each owned transmitted message's value at the start (the stored reservation it
        #: resumed above): its last used value until the node makes its transmitter.
        self._resumed_tx = dict(resumed_tx or {})
        #: State writes that failed (:meth:`after_event`).
        self.write_failures = 0

    def after_event(self) -> None:
        """Persist what moved: a reservation running low, a receiver's new latest value.

        A write that fails (``OSError``) is warned about once and counted in
        :attr:`write_failures`, and changes nothing: a reservation that cannot be extended
        stops its transmitter at its limit.
        """
        changes = self._receiver_changes()
        limits: dict[str, int] = {}
        for name, tx in self.context.transmitters.items():
            limit = tx.limit
            if limit is not None and limit - tx.latest < self._block // 2:
                # Never beyond the last value of the key: its last block is used up, then
                # the transmitter stops there (counted in its ``exhausted``).
                extended = min(tx.latest + self._block, FRESHNESS_MAX)
                if extended > limit:
                    limits[name] = extended
                    changes[entry_name(name, TX)] = extended
        # A reservation must be durable before a value under it is used.
        if not changes or not self._write(changes, sync=bool(limits)):
            return
        for name, limit in limits.items():
            self.context.transmitters[name].limit = limit
        self._receivers_saved()

    def close(self) -> None:
        """The last save, then :meth:`release`: the receivers' values, and each transmitter's
        reservation lowered to the last value it used (durably, while this process still owns
        it), so that the next run resumes right above that value; one write for both.

        Without the give-back every run would leave its unused values behind, up to a block
        each, and a run that ended before it sent anything (a bus that would not open, a log
        another run holds) a whole block: some 130 such starts put the transmitter beyond the
        16384 values a receiver resynchronises over, and every genuine frame after that would
        be refused. A process that dies (no close) keeps its reservation, as it must. A failed
        write keeps the reservation (safe: values above the stored entry only are used next).
        """
        try:
            used = self._used_tx()
            if not used:
                self.after_event()
                return
            if not self._write(self._receiver_changes() | used, sync=True, given_back=used):
                return
            transmitters = self.context.transmitters
            for name in self._resumed_tx:
                if name in transmitters:
                    transmitters[name].limit = transmitters[name].latest  # what the file allows
            self._receivers_saved()
        finally:
            self.release()

    def _receiver_changes(self) -> dict[str, int]:
        """The receivers' entries whose value moved since it was last saved."""
        return {
            entry_name(name, RX): rx.latest
            for name, rx in self.context.receivers.items()
            if rx.latest != self._saved_rx.get(name)
        }

    def _receivers_saved(self) -> None:
        for name, rx in self.context.receivers.items():
            self._saved_rx[name] = rx.latest

    def _used_tx(self) -> dict[str, int]:
        """Each owned transmitter's entry at the last value it used (:meth:`close`); empty
        once released: another process may own the entries then."""
        if not self._owner_locks:
            return {}
        transmitters = self.context.transmitters
        return {
            entry_name(name, TX): start if name not in transmitters else transmitters[name].latest
            for name, start in self._resumed_tx.items()
        }

    def _write(self, changes: dict[str, int], sync: bool, given_back: Iterable[str] = ()) -> bool:
        """:meth:`FreshnessStore.update`; False (warned about at the first failure, counted in
        :attr:`write_failures`) when it failed."""
        try:
            self.store.update(changes, sync=sync, given_back=given_back)
        except (OSError, SecOcError) as exc:
            # Disk full, directory gone read-only, the key replaced under this process:
            # nothing moves. The transmitters stop at their limits (no value is ever used
            # unreserved), a receiver's value is saved at the next write that succeeds; the
            # run goes on.
            if not self.write_failures:
                reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
                log.warning(
                    "freshness state %s not written (%s): senders stop at their reservation, "
                    "further failures only counted",
                    self.store.path,
                    reason,
                )
            self.write_failures += 1
            return False
        return True

    def release(self) -> None:
        """Give up the transmitters' ownership locks (:func:`open_secoc`) without saving: what
        the kernel does for a process that dies."""
        locks, self._owner_locks = self._owner_locks, []
        for fd in locks:
            os.close(fd)


def _own_transmitter(store: FreshnessStore, key_path: str, message: str) -> int:
    """Take the exclusive ownership lock of `message`'s transmit entry; its file descriptor.

    Held for the process's life (the kernel drops it at any exit): a second transmitter of the
    same message with the same key would resume above the same reservation and send the same
    values, so it is refused while this one runs.
    """
    path = store.path.with_name(f"{store.path.name}.{entry_name(message, TX).replace('/', '.')}")
    lock_path = path.with_name(path.name + _LOCK_SUFFIX)
    try:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o600)
    except OSError as exc:
        raise SecOcError(f"freshness state lock {lock_path}: {exc.strerror or exc}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise SecOcError(
            f"key file {key_path}: {message} is already sent with this key by another process "
            "(two senders would reuse freshness values); stop it first"
        ) from None
    return fd


def open_secoc(
    key_path: str | os.PathLike[str],
    codec: Codec,
    transmits: Iterable[str],
    receives: Iterable[str],
    block: int = RESERVATION_BLOCK,
) -> tuple[SecOcContext, SecOcPersistence]:
    """The SecOC context of a process from its key file, resumed from the state beside it.

    Each transmitted message resumes above its stored reservation (0 for a new key) and a
    first reservation is written (durably) before this returns; each received one resumes at
    its stored latest value. Each transmitted message is owned by this process until
    :meth:`SecOcPersistence.close` (or its exit): another transmitter of it with the same key
    file is refused meanwhile.

    Raises
    ------
    SecOcError
        A bad key file or state, a directory others could rename the state in (module
        docstring), a transmitted message another process already sends with this key, or
        one with fewer than ``block`` values left below :data:`dbc.secoc.FRESHNESS_MAX`.
    """
    key = read_key(key_path)
    store = FreshnessStore(state_path(key_path), key)
    check_state_directory(store.path.parent)
    transmits = list(transmits)
    owner_locks: list[int] = []
    try:
        for name in transmits:
            owner_locks.append(_own_transmitter(store, os.fspath(key_path), name))
        return _open_owned(key, store, codec, transmits, receives, block, owner_locks)
    except BaseException:
        for fd in owner_locks:
            os.close(fd)
        raise


def _open_owned(
    key: bytes,
    store: FreshnessStore,
    codec: Codec,
    transmits: list[str],
    receives: Iterable[str],
    block: int,
    owner_locks: list[int],
) -> tuple[SecOcContext, SecOcPersistence]:
    """:func:`open_secoc` once its transmitters are owned."""
    stored = store.load()
    initial: dict[tuple[str, str], int] = {}
    limits: dict[str, int] = {}
    reserve: dict[str, int] = {}
    saved_rx: dict[str, int] = {}
    for name in transmits:
        if codec.secoc_spec(name) is None:
            raise SecOcError(f"{name} is not SecOC-secured in the DBC")
        resume = stored.get(entry_name(name, TX), 0)
        left = FRESHNESS_MAX - resume
        if left < block:
            # A reservation past 2**64-1 could not be stored (every later start would refuse
            # the state), and a run on the last few values would stop sending at once.
            raise SecOcError(
                f"freshness state {store.path}: freshness of {name} exhausted: {left} "
                f"value{'' if left == 1 else 's'} left, fewer than the {block} a run "
                "reserves; create a new key with brake-keygen (for both ends)"
            )
        initial[(name, TX)] = resume
        limits[name] = resume + block
        reserve[entry_name(name, TX)] = limits[name]
    for name in receives:
        if codec.secoc_spec(name) is None:
            raise SecOcError(f"{name} is not SecOC-secured in the DBC")
        saved_rx[name] = initial[(name, RX)] = stored.get(entry_name(name, RX), 0)
    if reserve:
        store.update(reserve, sync=True)
    context = SecOcContext(key, initial, limits)
    resumed_tx = {name: initial[(name, TX)] for name in transmits}
    return context, SecOcPersistence(context, store, saved_rx, block, owner_locks, resumed_tx)


def add_secoc_key_argument(parser: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """Add ``--secoc-key FILE`` (module docstring)."""
    parser.add_argument(
        "--secoc-key",
        metavar="FILE",
        help="AUTOSAR SecOC on BRAKE_PRESSURE_CMD and BRAKE_DEMAND with this key file (32 hex "
        "digits, mode 0600; create one with brake-keygen FILE); its freshness state is kept "
        "beside it in FILE.freshness. Without it commands are unauthenticated",
    )


@contextlib.contextmanager
def secoc_from_args(
    args: argparse.Namespace,
    codec: Codec,
    prog: str,
    transmits: Iterable[str],
    receives: Iterable[str],
) -> Iterator[tuple[SecOcContext, SecOcPersistence] | None]:
    """:func:`open_secoc` for ``--secoc-key`` as a context: None without it (the tool then
    says so once with :func:`warn_unauthenticated`, after its bus opened).

    :meth:`SecOcPersistence.close` runs when the ``with`` block ends, however it ends: the
    block reserved at the start is given back and the senders' locks let go even when
    what follows the open (the node, its bus) fails, so that failed starts leave no values
    behind.
    """
    key_path = getattr(args, "secoc_key", None)
    if key_path is None:
        yield None
        return
    context, persistence = open_secoc(key_path, codec, transmits, receives)
    try:
        yield context, persistence
    finally:
        persistence.close()


def warn_unauthenticated(prog: str) -> None:
    """The one line a tool prints when it runs without a key."""
    print(
        f"{prog}: warning: no --secoc-key: SecOC is off, commands are unauthenticated "
        "(anyone on the bus with the DBC can forge them)",
        file=sys.stderr,
    )


class SecOcHost:
    """A node with its SecOC persistence: :meth:`SecOcPersistence.after_event` in ``settle``.

    Hosted by :class:`vbus.wall.WallRunner` instead of the node: the runner calls ``settle``
    after each event, once the node's answer is on the bus, so the state file is written off
    the reaction path. Every other attribute (``prepare``, ``expected_frame_ns``,
    ``finished``...) is the node's own.
    """

    def __init__(self, node: Node, persistence: SecOcPersistence) -> None:
        self.node = node
        self.persistence = persistence
        inner = getattr(node, "settle", None)
        self._inner_settle: Callable[[], object] | None = inner if callable(inner) else None

    def on_frame(self, frame: Any, now_ns: int) -> Any:
        """The node's."""
        return self.node.on_frame(frame, now_ns)

    def on_tick(self, now_ns: int) -> Any:
        """The node's."""
        return self.node.on_tick(now_ns)

    def next_deadline_ns(self) -> int | None:
        """The node's."""
        return self.node.next_deadline_ns()

    def settle(self) -> None:
        """The node's deferred work, then the freshness state."""
        if self._inner_settle is not None:
            self._inner_settle()
        self.persistence.after_event()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.node, name)
