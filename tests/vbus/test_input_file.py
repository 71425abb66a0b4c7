"""Reading a user's input file whole: a regular file of at most its kind's size, or an error."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from vbus.input_file import (
    NOT_REGULAR,
    FileTooLargeError,
    NotRegularFileError,
    open_regular_file,
    read_bounded,
    read_regular_file,
)


def test_a_file_of_the_limit_is_read_and_one_byte_more_refused(tmp_path: Path) -> None:
    path = tmp_path / "config.toml"
    path.write_bytes(b"a = 1\n")
    assert read_regular_file(path, 6) == b"a = 1\n"
    with pytest.raises(FileTooLargeError) as caught:
        read_regular_file(path, 5)
    assert (caught.value.errno, caught.value.strerror, caught.value.filename) == (
        errno.EFBIG,
        "larger than 5 bytes",
        str(path),
    )


def test_a_huge_sparse_file_is_refused_by_its_size_unread(tmp_path: Path) -> None:
    # 200 MB of nothing on disk: read whole it would take 200 MB of memory first.
    path = tmp_path / "huge.json"
    with path.open("wb") as handle:
        handle.truncate(200 << 20)
    with pytest.raises(FileTooLargeError, match="larger than 4 MiB"):
        read_regular_file(path, 4 << 20)


def test_the_rest_of_an_open_file_is_bounded_as_well(tmp_path: Path) -> None:
    path = tmp_path / "state"
    path.write_bytes(b"x" * 10)
    with open_regular_file(path) as handle:
        assert handle.name == str(path)
        with pytest.raises(FileTooLargeError):
            read_bounded(handle, 9)


@pytest.mark.parametrize("kind", ["directory", "device"])
def test_what_is_not_a_regular_file_is_refused_before_any_read(tmp_path: Path, kind: str) -> None:
    path = tmp_path if kind == "directory" else Path(os.devnull)
    with pytest.raises(NotRegularFileError) as caught:
        read_regular_file(path, 1 << 20)
    assert caught.value.strerror == NOT_REGULAR
