"""Frame codec benchmark (row 3): one ``WHEEL_SPEED`` encode + E2E + decode per frame.

Three ways of doing the same round trip, timed alternately in one run:

- ``codec``: :class:`dbc.Codec` (strict checks, E2E Profile 1 CRC and counter, decode with
  CRC, range and value-table checks) — what every node does per frame.
- ``cantools``: cantools alone, default (strict) encode and decode, no E2E.
- ``struct``: ``struct.pack``/``unpack`` of the same byte layout with the scaling and a dict,
  no checks, no CRC: the lower bound. The layout is written out here for the benchmark only
  and checked against the codec's bytes first (a benchmark of the wrong layout is worthless).
"""

from __future__ import annotations

import struct
import timeit
from collections.abc import Callable
from typing import Any

from dbc.codec import Codec
from tools.bench.records import CodecBench
from tools.bench.stats import ratio_summary, summary

SIGNALS = {"WheelSpeed": 61.23, "VehicleSpeed": 20.5, "WheelSpeedValid": 1, "VehicleSpeedValid": 1}
# WHEEL_SPEED in brake.dbc: CRC byte, counter nibble + 2 validity bits, two uint16 at 0.01.
_LAYOUT = struct.Struct("<BBHH2x")


def _struct_round_trip(signals: dict[str, Any], counter: int) -> dict[str, Any]:
    flags = (
        (counter & 0xF) | (signals["WheelSpeedValid"] << 4) | (signals["VehicleSpeedValid"] << 5)
    )
    data = _LAYOUT.pack(
        0, flags, round(signals["WheelSpeed"] / 0.01), round(signals["VehicleSpeed"] / 0.01)
    )
    _, flags, wheel, vehicle = _LAYOUT.unpack(data)
    return {
        "WheelSpeed": wheel * 0.01,
        "VehicleSpeed": vehicle * 0.01,
        "WheelSpeedValid": (flags >> 4) & 1,
        "VehicleSpeedValid": (flags >> 5) & 1,
        "counter": flags & 0xF,
    }


def _check_layout(codec: Codec) -> None:
    frame = codec.encode("WHEEL_SPEED", SIGNALS, 3)
    flags = 3 | (1 << 4) | (1 << 5)
    expected = _LAYOUT.pack(frame.data[0], flags, 6123, 2050)
    if frame.data != expected:
        raise RuntimeError(f"struct layout {expected.hex()} != codec {frame.data.hex()}")


def bench_codec(repeats: int, number: int) -> CodecBench:
    """Per-frame round-trip time (µs) of each way, ``repeats`` x ``number`` calls: ``codec``,
    ``cantools``, ``struct`` in µs per frame; ``codec_vs_struct`` and ``codec_vs_cantools``:
    per-repeat ratios."""
    codec = Codec()
    _check_layout(codec)
    message = codec.database.get_message_by_name("WHEEL_SPEED")
    raw = dict(SIGNALS, WHEEL_SPEED_Counter=3, WHEEL_SPEED_CRC=0)

    def ours() -> None:
        codec.decode(codec.encode("WHEEL_SPEED", SIGNALS, 3))

    def plain() -> None:
        message.decode(message.encode(raw))

    def lower() -> None:
        _struct_round_trip(SIGNALS, 3)

    cases: dict[str, Callable[[], None]] = {"codec": ours, "cantools": plain, "struct": lower}
    times: dict[str, list[float]] = {name: [] for name in cases}
    for func in cases.values():
        func()
    for _ in range(repeats):
        for name, func in cases.items():
            times[name].append(timeit.timeit(func, number=number) / number * 1e6)
    return CodecBench(
        codec=summary(times["codec"]),
        cantools=summary(times["cantools"]),
        struct=summary(times["struct"]),
        codec_vs_struct=ratio_summary(times["codec"], times["struct"]),
        codec_vs_cantools=ratio_summary(times["codec"], times["cantools"]),
        unit="us per frame (encode + decode)",
    )
