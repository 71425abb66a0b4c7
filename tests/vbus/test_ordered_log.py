"""WallRunner's log is in timestamp order although frames are logged as they are handled."""

from __future__ import annotations

from pathlib import Path

import can

from vbus.log import TimeOrderedLog


def _msg(stamp_s: float, ident: int) -> can.Message:
    return can.Message(timestamp=stamp_s, arbitration_id=ident, data=b"\x01", is_extended_id=False)


class _Collect(can.Listener):
    def __init__(self) -> None:
        self.written: list[can.Message] = []
        self.stopped = False

    def on_message_received(self, msg: can.Message) -> None:
        self.written.append(msg)

    def stop(self) -> None:
        self.stopped = True


def test_records_come_out_in_stamp_order_and_all_of_them_at_stop() -> None:
    sink = _Collect()
    log = TimeOrderedLog(sink, horizon_s=0.01)
    # As a node logs them: its answer (T) before a frame that reached the socket earlier.
    fed = [(1.000000, 0x0B0), (1.000080, 0x0A0), (1.000014, 0x500), (1.005, 0x0B0)]
    for stamp, ident in fed:
        log(_msg(stamp, ident))
    assert sink.written == []  # nothing is 10 ms behind the newest yet
    log(_msg(1.0200, 0x0B0))  # 20 ms on: everything up to 1.010 is written
    assert [m.timestamp for m in sink.written] == [1.000000, 1.000014, 1.000080, 1.005]
    log.stop()
    assert [m.timestamp for m in sink.written][-1] == 1.0200 and len(sink.written) == 5
    assert sink.stopped


def test_equal_stamps_keep_their_feeding_order() -> None:
    sink = _Collect()
    log = TimeOrderedLog(sink)
    for ident in (0x0A0, 0x200, 0x0B0):
        log(_msg(2.0, ident))
    log.stop()
    assert [m.arbitration_id for m in sink.written] == [0x0A0, 0x200, 0x0B0]


def test_a_candump_file_written_out_of_order_reads_back_monotonic(tmp_path: Path) -> None:
    path = tmp_path / "ecu.log"
    log = TimeOrderedLog(can.Logger(str(path)))
    for stamp, ident in [(3.0, 1), (3.0002, 2), (3.0001, 3), (3.5, 4), (3.4999, 5)]:
        log(_msg(stamp, ident))
    log.stop()
    stamps = [m.timestamp for m in can.LogReader(str(path))]
    assert stamps == sorted(stamps) and len(stamps) == 5
