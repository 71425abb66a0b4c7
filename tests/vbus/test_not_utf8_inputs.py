"""A user's file that is not UTF-8 text is said one way by every reader, the shared
:func:`vbus.input_file.read_regular_text`'s: ``not UTF-8 text (byte 0xfd at offset 10)``, the
file named, in one line, never Python's codec message ("'utf-8' codec can't decode byte 0xfd in
position 10: invalid start byte"), nor another complaint that hides it ("expected 32 hex
digits", "is not JSON"), nor a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from dbc.codec import Codec
from tools.common.config_file import read_table
from tools.common.records import RecordError, load
from tools.study.records import StudyResults
from vbus.presets import ProfileError, load_profile
from vbus.secoc_store import SecOcError, create_key_file, open_secoc, read_key, state_path

ROOT = Path(__file__).resolve().parents[2]
#: Ten bytes of text, then one that starts no UTF-8 sequence.
PREFIX = b'{"x": "caf'
BAD = b"\xfd"
NOT_TEXT = "not UTF-8 text (byte 0xfd at offset 10)"


def _not_text(path: Path) -> Path:
    path.write_bytes(PREFIX + BAD + b'"}\n')
    path.chmod(0o600)
    return path


def _one_line(message: str, *parts: str) -> None:
    assert "\n" not in message and "codec" not in message, message
    for part in parts:
        assert part in message, message


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_a_timing_profile(tmp_path: Path, suffix: str) -> None:
    path = _not_text(tmp_path / f"profile{suffix}")
    with pytest.raises(ProfileError) as caught:
        load_profile(path)
    assert str(caught.value) == f"{path}: cannot read: {NOT_TEXT}"


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_a_config_or_criteria_table(tmp_path: Path, suffix: str) -> None:
    path = _not_text(tmp_path / f"config{suffix}")
    with pytest.raises(ValueError) as caught:
        read_table(path, "a config", ValueError)
    assert str(caught.value) == f"{path}: cannot read: {NOT_TEXT}"


def test_a_results_file(tmp_path: Path) -> None:
    path = _not_text(tmp_path / "results.json")
    with pytest.raises(RecordError) as caught:
        load(StudyResults, path)
    assert str(caught.value) == f"{path}: cannot read it ({NOT_TEXT})"


#: A key file of 32 hex digits but for one byte that is not UTF-8.
NOT_TEXT_KEY = b"00" * 5 + BAD + b"0" * 21 + b"\n"


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (NOT_TEXT_KEY, NOT_TEXT),
        # Its size limit: a file larger is refused whole, never read in part (a key followed
        # by anything must not pass).
        (b"00" * 16 + b"\n" + b" " * 5000, "larger than 4096 bytes"),
    ],
    ids=["not text", "too large"],
)
def test_a_secoc_key_file(tmp_path: Path, content: bytes, problem: str) -> None:
    path = tmp_path / "brake.key"
    path.write_bytes(content)
    path.chmod(0o600)
    with pytest.raises(SecOcError) as caught:
        read_key(path)
    assert str(caught.value) == f"key file {path}: {problem}"


def test_a_secoc_freshness_state(tmp_path: Path) -> None:
    key = tmp_path / "brake.key"
    create_key_file(key)
    state = _not_text(state_path(key))
    with pytest.raises(SecOcError) as caught:
        open_secoc(key, Codec(), ["BRAKE_PRESSURE_CMD"], ["BRAKE_DEMAND"])
    message = str(caught.value)
    assert message.startswith(f"freshness state {state}: {NOT_TEXT}: move it away"), message
    _one_line(message)


@pytest.mark.parametrize(
    ("module", "argv"),
    [
        ("tools.study.cli", ["--config", "{path}.json", "--out", "{tmp}/out"]),
        ("tools.jitter.cli", ["--criteria", "{path}.toml", "--out", "{tmp}/out"]),
        ("ecu", ["-i", "virtual", "--secoc-key", "{path}", "--duration-s", "0.1"]),
    ],
)
def test_each_tool_says_it_in_one_error_line(tmp_path: Path, module: str, argv: list[str]) -> None:
    path = tmp_path / "input"
    args = [a.format(path=path, tmp=tmp_path) for a in argv]
    named = next(Path(a) for a in args if a.startswith(str(path)))
    if named.suffix:
        _not_text(named)
    else:
        named.write_bytes(NOT_TEXT_KEY)
        named.chmod(0o600)
    command = [sys.executable, "-m", module, *args]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1, done.stderr
    lines = [x for x in done.stderr.splitlines() if ": warning: " not in x]
    assert len(lines) == 1, done.stderr
    _one_line(lines[0], str(named), "error: ", "not UTF-8 text (byte 0xfd at offset 10)")
