"""Candump logs of simulated runs and the Frame <-> can.Message edge (vbus.log, vbus.convert)."""

import os
import subprocess
import sys
from pathlib import Path

import can
import pytest

from dbc import Frame
from tests.vbus.simnodes import Echo, Periodic
from vbus.convert import from_message, is_classic_data, to_message
from vbus.errors import FrameFormatError, VbusError
from vbus.log import read_log, read_messages, write_log
from vbus.sim import Simulation

MS = 1_000_000


def test_convert_round_trip() -> None:
    for frame in (Frame(0x123, b"\x01\x02"), Frame(0x1ABCDEF0, bytes(8), True), Frame(0, b"")):
        msg = to_message(frame, 1.5, channel="vcan0")
        assert msg.timestamp == 1.5 and msg.channel == "vcan0" and not msg.is_fd
        assert from_message(msg) == frame


@pytest.mark.parametrize(
    "msg",
    [
        can.Message(arbitration_id=1, is_remote_frame=True),
        can.Message(is_error_frame=True),
        can.Message(arbitration_id=1, data=bytes(12), is_fd=True),
    ],
)
def test_convert_refuses_non_classic(msg: can.Message) -> None:
    with pytest.raises(FrameFormatError):
        from_message(msg)


def test_candump_log_reads_back_with_simulated_timestamps(tmp_path: Path) -> None:
    sim = Simulation()
    sim.add_node("tx", Periodic(0x100, 10 * MS, phase_ns=3 * MS))
    sim.add_node("echo", Echo(0x100, 0x200), processing_ns=250_000)
    result = sim.run(until_ns=100 * MS)
    path = tmp_path / "run.log"
    assert write_log(result, path) == len(result.log) == 20
    with can.LogReader(str(path)) as reader:
        messages = list(reader)
    assert [round(m.timestamp * 1e9) for m in messages] == [r.time_ns for r in result.log]
    assert [from_message(m) for m in messages] == [r.frame for r in result.log]
    assert read_log(path) == [(r.time_ns, r.frame) for r in result.log]
    first = path.read_text().splitlines()[0]
    assert first.startswith(f"({result.log[0].time_ns / 1e9:.6f}) vcan0 100#")


def test_other_suffixes_by_python_can(tmp_path: Path) -> None:
    sim = Simulation()
    sim.add_node("tx", Periodic(0x100, 10 * MS))
    sim.add_node("rx", Echo(0x100, 0x200))
    result = sim.run(until_ns=50 * MS)
    for suffix in (".asc", ".blf"):
        path = tmp_path / f"run{suffix}"
        write_log(result, path)
        frames = [f for _, f in read_log(path)]
        assert frames == [r.frame for r in result.log]


def test_bad_log_paths_raise(tmp_path: Path) -> None:
    with pytest.raises(VbusError):
        write_log([], tmp_path / "run.unknownsuffix")
    with pytest.raises(VbusError):
        read_log(tmp_path / "missing.log")


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_a_log_the_disk_cannot_take_is_an_error_naming_it(tmp_path: Path, suffix: str) -> None:
    # /dev/full fails every write with ENOSPC, as a full disk: the error names the file (a
    # bare OSError of the writer's flush, "[Errno 28] No space left on device", names none).
    sim = Simulation()
    sim.add_node("tx", Periodic(0x100, 1 * MS))
    result = sim.run(until_ns=2_000 * MS)
    path = tmp_path / f"run{suffix}"
    path.symlink_to("/dev/full")
    with pytest.raises(VbusError, match=rf"^{path}: cannot write: No space left on device \("):
        write_log(result, path)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"data": b"\x01\x02"},
        {"data": bytes(8), "is_extended_id": True, "arbitration_id": 0x1ABCDEF},
        {"is_error_frame": True},
        {"is_remote_frame": True, "dlc": 2},
        {"is_fd": True, "data": bytes(12)},
        {"data": bytes(9)},
    ],
)
def test_is_classic_data_is_exactly_what_from_message_accepts(kwargs: dict[str, object]) -> None:
    msg = can.Message(**({"arbitration_id": 0x123, "is_extended_id": False} | kwargs))
    try:
        from_message(msg)
    except FrameFormatError:
        accepted = False
    else:
        accepted = True
    assert is_classic_data(msg) is accepted


#: Files that are no log of their suffix's format: (name, content, what the error says).
NOT_LOGS = {
    "a line that is not candump": (
        "bad.log",
        b"(1.0) vcan0 0B0#00\nnot candump at all\n",
        "not a candump -L log",
    ),
    "ASC of binary bytes": ("bad.asc", bytes(range(128, 256)) * 8, "not a Vector ASC log"),
    "BLF of garbage": ("bad.blf", b"LOGG" + bytes(200), "not a Vector BLF log"),
    "BLF cut in its header": ("cut.blf", b"LOGG" + bytes(40), "not a Vector BLF log"),
    "empty BLF": ("empty.blf", b"", "not a Vector BLF log"),
}


@pytest.mark.parametrize("case", sorted(NOT_LOGS))
def test_a_file_that_is_not_a_log_is_one_error_naming_it(tmp_path: Path, case: str) -> None:
    name, content, problem = NOT_LOGS[case]
    path = tmp_path / name
    path.write_bytes(content)
    for read in (read_messages, read_log):
        with pytest.raises(VbusError) as caught:
            read(path)
        assert str(caught.value).startswith(f"{path}: {problem}: "), caught.value


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_a_log_that_is_not_a_regular_file_is_refused_unread(tmp_path: Path, kind: str) -> None:
    # Reading a FIFO without a writer blocks for ever, a device never ends: in a subprocess,
    # its address space limited and a timeout as a guard against a hang.
    path = tmp_path / f"{kind}.log"
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.symlink_to("/dev/zero")
    code = (
        "import resource, sys\n"
        "resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))\n"
        "from vbus.errors import VbusError\nfrom vbus.log import read_log, read_messages\n"
        "for read in (read_messages, read_log):\n"
        "    try:\n        read(sys.argv[1])\n    except VbusError as exc:\n        print(exc)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(path)],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert done.stdout.splitlines() == [f"{path}: cannot read: not a regular file"] * 2, done
