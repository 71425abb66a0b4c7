"""An input file the user names at start-up that is not a regular file (a FIFO with no writer,
a directory), or is far larger than its kind ever is: one clear ``error:`` line and a prompt
exit, never a hang, nor a file read whole into memory.

Opening a FIFO for reading blocks until a writer comes, so each tool runs in a subprocess; a
tool that blocks is killed at the timeout and the test fails (the timeout is a guard against a
hang, not a measured duration). The subprocess's address space is limited, so that a tool
reading a huge file whole fails (MemoryError) rather than taking the machine's memory.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from tools.common.config_file import CONFIG_MAX_BYTES
from tools.nodes.config import DBC_MAX_BYTES
from vbus.busconfig import BUS_CONFIG_MAX_BYTES
from vbus.input_file import NOT_REGULAR, NotRegularFileError, open_regular_file
from vbus.secoc_store import STATE_MAX_BYTES, create_key_file, state_path

HANG_GUARD_S = 120
#: The subprocess's address space (bytes): the tools need a few hundred MB.
ADDRESS_SPACE_BYTES = 2 << 30
#: A huge input: a sparse file, nothing on disk.
HUGE_BYTES = 200 << 20
VIRTUAL = ["-i", "virtual", "-c", "not-regular"]
MAINS = {
    "brake-ecu": "tools.nodes.ecu_cli",
    "brake-plant": "tools.nodes.plant_cli",
    "brake-jitter": "tools.jitter.cli",
    "brake-study": "tools.study.cli",
}


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE_BYTES, ADDRESS_SPACE_BYTES))


def _run(prog: str, argv: list[str]) -> subprocess.CompletedProcess[str]:
    code = f"import sys; from {MAINS[prog]} import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run(
        [sys.executable, "-c", code, *argv],
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
        stdin=subprocess.DEVNULL,
        check=False,
        preexec_fn=_limit_memory,
    )


def _huge(path: Path) -> Path:
    with path.open("wb") as handle:
        handle.truncate(HUGE_BYTES)
    return path


def _fifo(tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    os.mkfifo(path)
    return path


def _error_lines(result: subprocess.CompletedProcess[str]) -> list[str]:
    return [line for line in result.stderr.splitlines() if "error:" in line]


@pytest.mark.parametrize("prog", ["brake-ecu", "brake-plant"])
def test_a_fifo_as_secoc_key_is_one_error(tmp_path: Path, prog: str) -> None:
    key = _fifo(tmp_path, "key")
    result = _run(prog, [*VIRTUAL, "--secoc-key", str(key)])
    assert result.returncode == 1, result.stderr
    assert _error_lines(result) == [f"{prog}: error: key file {key}: {NOT_REGULAR}"]


def test_a_fifo_as_the_keys_freshness_state_is_one_error(tmp_path: Path) -> None:
    key = tmp_path / "key"
    create_key_file(key)
    os.mkfifo(state_path(key))
    result = _run("brake-ecu", [*VIRTUAL, "--secoc-key", str(key)])
    assert result.returncode == 1, result.stderr
    assert _error_lines(result) == [
        f"brake-ecu: error: freshness state {state_path(key)}: {NOT_REGULAR}"
    ]


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_a_fifo_as_a_timing_profile_is_a_profile_error(tmp_path: Path, suffix: str) -> None:
    profile = _fifo(tmp_path, f"profile{suffix}")
    code = (
        "import sys; from vbus.errors import ProfileError; from vbus.presets import load_profile\n"
        "try:\n    load_profile(sys.argv[1])\nexcept ProfileError as exc:\n    sys.exit(str(exc))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code, str(profile)],
        capture_output=True, text=True, timeout=HANG_GUARD_S, check=False,
    )  # fmt: skip
    assert (result.returncode, result.stderr) == (1, f"{profile}: cannot read: {NOT_REGULAR}\n")


def test_a_fifo_as_dbc_is_one_error(tmp_path: Path) -> None:
    dbc = _fifo(tmp_path, "brake.dbc")
    result = _run("brake-ecu", [*VIRTUAL, "--dbc", str(dbc)])
    assert result.returncode == 1, result.stderr
    assert _error_lines(result) == [
        f"brake-ecu: error: cannot read DBC {str(dbc)!r}: {NOT_REGULAR}"
    ]


def test_a_fifo_as_bus_config_is_one_error(tmp_path: Path) -> None:
    ini = _fifo(tmp_path, "can.ini")
    result = _run("brake-ecu", ["--bus-config", str(ini)])
    assert result.returncode == 1, result.stderr
    assert _error_lines(result) == [
        f"brake-ecu: error: cannot read bus config file {str(ini)!r}: {NOT_REGULAR}"
    ]


def test_a_fifo_as_jitter_criteria_is_one_error(tmp_path: Path) -> None:
    criteria = _fifo(tmp_path, "criteria.toml")
    result = _run("brake-jitter", ["--criteria", str(criteria), "--out", str(tmp_path / "out")])
    assert result.returncode == 1, result.stderr
    assert _error_lines(result) == [f"brake-jitter: error: {criteria}: cannot read: {NOT_REGULAR}"]


def test_a_directory_or_a_device_is_refused_and_a_regular_file_read(tmp_path: Path) -> None:
    for path in (tmp_path, Path(os.devnull)):
        with pytest.raises(NotRegularFileError) as caught:
            open_regular_file(path)
        assert caught.value.strerror == NOT_REGULAR and caught.value.filename == str(path)
    regular = tmp_path / "file"
    regular.write_bytes(b"abc\n")
    with open_regular_file(regular) as handle:
        assert handle.read() == b"abc\n"
    with pytest.raises(FileNotFoundError):
        open_regular_file(tmp_path / "missing")


def _mib(limit_bytes: int) -> str:
    return f"larger than {limit_bytes >> 20} MiB"


@pytest.mark.parametrize("suffix", [".json", ".toml"])
@pytest.mark.parametrize(
    ("prog", "flag"), [("brake-jitter", "--criteria"), ("brake-study", "--config")]
)
def test_a_huge_config_is_refused_by_its_size(
    tmp_path: Path, prog: str, flag: str, suffix: str
) -> None:
    config = _huge(tmp_path / f"config{suffix}")
    result = _run(prog, [flag, str(config), "--out", str(tmp_path / "out")])
    assert result.returncode == 1, result.stderr
    assert _error_lines(result) == [
        f"{prog}: error: {config}: cannot read: {_mib(CONFIG_MAX_BYTES)}"
    ]


@pytest.mark.parametrize("prog", ["brake-ecu", "brake-plant"])
def test_a_huge_dbc_is_refused_by_its_size(tmp_path: Path, prog: str) -> None:
    dbc = _huge(tmp_path / "brake.dbc")
    result = _run(prog, [*VIRTUAL, "--dbc", str(dbc)])
    assert result.returncode == 1, result.stderr
    assert _error_lines(result) == [
        f"{prog}: error: cannot read DBC {str(dbc)!r}: {_mib(DBC_MAX_BYTES)}"
    ]


def test_a_huge_bus_config_is_refused_by_its_size(tmp_path: Path) -> None:
    ini = _huge(tmp_path / "can.ini")
    result = _run("brake-ecu", ["--bus-config", str(ini)])
    assert result.returncode == 1, result.stderr
    assert _error_lines(result) == [
        f"brake-ecu: error: cannot read bus config file {str(ini)!r}: {_mib(BUS_CONFIG_MAX_BYTES)}"
    ]


def test_a_huge_freshness_state_is_refused_by_its_size(tmp_path: Path) -> None:
    key = tmp_path / "key"
    create_key_file(key)
    state = _huge(state_path(key))
    state.chmod(0o600)
    result = _run("brake-ecu", [*VIRTUAL, "--secoc-key", str(key)])
    assert result.returncode == 1, result.stderr
    assert _error_lines(result) == [
        f"brake-ecu: error: freshness state {state}: {_mib(STATE_MAX_BYTES)}"
    ]
