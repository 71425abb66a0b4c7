"""SecOC benchmark (row 8): what authentication costs per frame and per simulated stop.

- Per frame (``BRAKE_PRESSURE_CMD``, the ECU's answer): the codec's encode alone against
  encode + :meth:`dbc.secoc.FreshnessTransmitter.secure` (freshness + AES-128 CMAC), and the
  codec's decode alone against a receiver's verification + decode; timed alternately.
- Per stop: one simulated dry stop from 80 km/h at 10 ms (row 1's case) with and without
  SecOC, timed alternately (:func:`tools.bench.stats.interleaved`); the ratio pairs the two
  runs of each repeat. Both stops are the same physics but for the MAC bytes' bit stuffing
  (``tests/tools/common/test_secoc_physics.py``).
"""

from __future__ import annotations

import timeit
from collections.abc import Callable
from functools import partial

from dbc.codec import Codec
from dbc.frame import Frame
from dbc.secoc import FreshnessReceiver, FreshnessTransmitter
from tools.bench.records import SecocBench, SecocFrameBench, SecocStopBench
from tools.bench.sim import StopCase, run_sim_stop
from tools.bench.stats import interleaved, ratio_summary, summary
from vbus.secoc_store import run_key

MESSAGE = "BRAKE_PRESSURE_CMD"
SIGNALS = {"PressureCmd": 123.45, "AbsActive": 1, "PressureCmdInvalid": 0}


def bench_secoc(repeats: int, number: int) -> SecocBench:
    """Per-frame µs of each operation (``repeats`` x ``number`` calls) and per-stop wall s.

    Returns
    -------
    dict
        ``frame``: summaries in µs per frame of ``encode``, ``encode_secure``, ``decode``,
        ``verify_decode`` and their differences ``secure_us``/``verify_us``; ``stop``: the
        stop's case, wall s ``plain``/``secoc`` and their per-repeat ratio.
    """
    codec = Codec()
    spec = codec.secoc_spec(MESSAGE)
    assert spec is not None
    key = run_key("bench")
    tx = FreshnessTransmitter(spec, key)
    frames: list[Frame] = []

    def encode() -> None:
        codec.encode(MESSAGE, SIGNALS, 1)

    def encode_secure() -> None:
        frame = tx.secure(codec.encode(MESSAGE, SIGNALS, 1))
        assert frame is not None

    # A stream of genuine frames for the receiver: each verified once, in order.
    sender = FreshnessTransmitter(spec, key)
    total = (repeats + 1) * number
    for i in range(total):
        secured = sender.secure(codec.encode(MESSAGE, SIGNALS, i))
        assert secured is not None
        frames.append(secured)
    stream = iter(frames)
    rx = FreshnessReceiver(spec, key)
    plain_frame = codec.encode(MESSAGE, SIGNALS, 1)

    def decode() -> None:
        codec.decode(plain_frame)

    def verify_decode() -> None:
        frame = next(stream)
        if rx.accept(frame.data, 0):  # in order: synchronised from the first, never searched
            codec.decode(frame)

    cases: dict[str, Callable[[], None]] = {
        "encode": encode,
        "encode_secure": encode_secure,
        "decode": decode,
        "verify_decode": verify_decode,
    }
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(number):  # warm-up, and the first `number` frames of the stream
        verify_decode()
    encode()
    encode_secure()
    decode()
    for _ in range(repeats):
        for name, func in cases.items():
            times[name].append(timeit.timeit(func, number=number) / number * 1e6)
    assert rx.accepted == total, "every genuine frame must verify"
    frame_row = SecocFrameBench(
        encode=summary(times["encode"]),
        encode_secure=summary(times["encode_secure"]),
        decode=summary(times["decode"]),
        verify_decode=summary(times["verify_decode"]),
        secure_us=summary(
            [s - e for s, e in zip(times["encode_secure"], times["encode"], strict=True)]
        ),
        verify_us=summary(
            [v - d for v, d in zip(times["verify_decode"], times["decode"], strict=True)]
        ),
        unit="us per frame",
    )

    case = StopCase.on("dry", 0.01)
    stop_times = interleaved(
        {
            "plain": partial(run_sim_stop, case),
            "secoc": partial(run_sim_stop, case, secoc=True),
        },
        repeats,
    )
    stop_row = SecocStopBench(
        case=case.name,
        plain_wall_s=summary(stop_times["plain"]),
        secoc_wall_s=summary(stop_times["secoc"]),
        secoc_vs_plain=ratio_summary(stop_times["secoc"], stop_times["plain"]),
        extra_ms=summary(
            [(s - p) * 1e3 for s, p in zip(stop_times["secoc"], stop_times["plain"], strict=True)]
        ),
    )
    return SecocBench(frame=frame_row, stop=stop_row)
