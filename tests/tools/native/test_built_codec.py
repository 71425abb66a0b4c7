"""The codec's generated functions compiled by the build against the same text exec'd.

The build compiles :func:`dbc.specialise.module_source` of ``dbc/brake.dbc``; the exec'd
functions are the reference. Here both, made from the same entries with the same constants,
must give the same frames, decodes and errors (type and message) for random and hostile
inputs; and whole processes, compiled and ``BRAKE_INTERPRETED=1``, the same codec results.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cantools
import e2e.p01
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dbc import load_database, specialise
from dbc.codec import Codec, Decoded
from dbc.database import source_sha256
from tools.native import compiled, loader

ROOT = Path(__file__).resolve().parents[3]
CODEC = Codec()
NAMES = [m.name for m in CODEC.database.messages]
BUILT = specialise.built_factories(CODEC.database)
needs_built = pytest.mark.skipif(
    BUILT is None, reason="this process has no compiled codec module (make builds it)"
)


class Counter(int):
    """An int subclass: the generated code takes the full path for it."""


class Real(float):
    """A float subclass, likewise."""


def _outcome(call: Callable[..., Any], *args: object) -> tuple[object, ...]:
    """What a call gave: its result, or the type and message of any exception it raised."""
    try:
        result = call(*args)
    except Exception as exc:  # every kind of failure must be the same
        return ("raised", type(exc), str(exc))
    return ("ok", type(result), repr(result))


def _pair(name: str) -> tuple[tuple[Any, Any], tuple[Any, Any]]:
    """(exec'd, compiled) encode and (exec'd, compiled) decode of message `name`."""
    entry = CODEC._lookup(name)
    encodes = (specialise.encoder_for(entry), specialise.encoder_for(entry, BUILT))
    decodes = (
        specialise.decoder_for(entry, Decoded),
        specialise.decoder_for(entry, Decoded, BUILT),
    )
    return encodes, decodes


# Values of every kind a caller could hand the encoder, the hostile ones included.
_VALUES = st.one_of(
    st.floats(-1e3, 1e5),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-9, -1e-9, 0.5, 1.5, 2.5, 0.005, 0.015, 2.55, 2.555]),
    st.integers(-(2**70), 2**70),
    st.integers(-5, 70_000),
    st.booleans(),
    st.none(),
    st.text(max_size=12),
    st.sampled_from(["OFF", "ACTIVE", "FAULT", "PID", "FBL", "NONE", "x"]),
    st.builds(Counter, st.integers(-5, 5)),
    st.builds(Real, st.floats(-5, 5)),
    st.binary(max_size=3),
)
_COUNTERS = st.one_of(
    st.none(),
    st.integers(-100, 100),
    st.integers(-(2**70), 2**70),
    st.booleans(),
    st.floats(allow_nan=True),
    st.builds(Counter, st.integers(0, 20)),
    st.text(max_size=2),
)


@needs_built
@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_compiled_encode_is_the_exec_d_one(name: str, data: st.DataObject) -> None:
    (exec_d, built), _ = _pair(name)
    inputs = sorted(CODEC._lookup(name).inputs)
    values = {n: data.draw(_VALUES, label=n) for n in inputs}
    extra = data.draw(st.sampled_from(["none", "drop", "add", "swap"]))
    if extra == "drop":
        values.pop(inputs[0])
    elif extra == "add":
        values["Bogus"] = 1.0
    elif extra == "swap":
        values.pop(inputs[-1])
        values["Bogus"] = 0
    counter = data.draw(_COUNTERS, label="counter")
    assert _outcome(built, values, counter) == _outcome(exec_d, values, counter)


@needs_built
@pytest.mark.parametrize("name", NAMES)
def test_compiled_encode_of_in_range_values_is_the_exec_d_one(name: str) -> None:
    # Mostly values the fast path accepts: the frames themselves, bit for bit.
    (exec_d, built), _ = _pair(name)
    message = CODEC.database.get_message_by_name(name)
    entry = CODEC._lookup(name)
    accepted = 0
    for k in range(2000):
        values: dict[str, object] = {}
        for signal in message.signals:
            if signal.name not in entry.inputs:
                continue
            low = -10.0 if signal.minimum is None else float(signal.minimum)
            high = 10.0 if signal.maximum is None else float(signal.maximum)
            step = (k * 0.6180339887 + len(values) * 0.377) % 1.0
            value = low + (high - low) * step
            values[signal.name] = round(value) if k % 3 == 0 else value
        counter = None if entry.e2e is None else k % 40 - 5
        got, want = _outcome(built, values, counter), _outcome(exec_d, values, counter)
        assert got == want, (values, counter)
        accepted += got[1] is not type(None)
    assert accepted > 1000


def _payloads(name: str) -> st.SearchStrategy[object]:
    entry = CODEC._lookup(name)
    length = entry.length

    def protected(raw: bytes) -> bytes:
        data = bytearray(raw)
        spec = entry.e2e
        if spec is not None:
            e2e.p01.e2e_p01_protect(
                data, spec.data_id, data_id_mode=spec.data_id_mode, length=spec.data_length,
                offset=spec.offset, increment_counter=False,
            )  # fmt: skip
        return bytes(data)

    exact = st.binary(min_size=length, max_size=length)
    return st.one_of(
        exact.map(protected),
        exact.map(protected),
        exact,
        st.binary(max_size=16),
        exact.map(protected).map(bytearray),
        exact.map(protected).map(memoryview),
        st.sampled_from([None, "", 0, [0] * length, b"\xff" * length, b"\x00" * length]),
    )


@needs_built
@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_compiled_decode_is_the_exec_d_one(name: str, data: st.DataObject) -> None:
    _, (exec_d, built) = _pair(name)
    payload = data.draw(_payloads(name))
    assert _outcome(built, payload) == _outcome(exec_d, payload)


@needs_built
def test_every_message_of_the_default_codec_is_compiled() -> None:
    # The build's factories cover every function the run-time generator makes for this DBC.
    assert BUILT is not None
    for name in NAMES:
        (_, built_encode), (_, built_decode) = _pair(name)
        for function in (built_encode, built_decode):
            assert type(function).__module__ == specialise.BUILT_MODULE, name
    assert len(BUILT) == 2 * len(NAMES)


def test_another_database_gets_exec_d_functions(tmp_path: Path) -> None:
    # Another database, even one read from the very same file by the caller, is not the one
    # load_database() recorded: its functions are exec'd.
    same = cantools.database.load_file(str(ROOT / "dbc" / "brake.dbc"), strict=True)
    assert source_sha256(same) is None and specialise.built_factories(same) is None
    assert source_sha256(load_database()) == loader.sha256_of(ROOT / compiled.DBC_SOURCE)
    codec = Codec(same)
    frame = codec.encode("WHEEL_SPEED", _WHEEL_SPEED, 3)
    assert frame == CODEC.encode("WHEEL_SPEED", _WHEEL_SPEED, 3)
    assert type(codec.encoder("WHEEL_SPEED").generated).__name__ == "function"


def test_a_factory_is_used_only_for_its_own_text() -> None:
    # A compiled factory keyed by another text is never called.
    entry = CODEC._lookup("WHEEL_SPEED")
    source = specialise.encoder_source(entry)
    assert source is not None
    unit = source.unit("encode", "Callable[[dict[str, object], object], object]")

    def wrong(*constants: object) -> object:
        raise AssertionError("called for a text it was not made from")

    edited = unit.replace("return None", "return  None", 1)
    encode = specialise.encoder_for(entry, {specialise.unit_key(edited): wrong})
    assert encode is not None and type(encode).__name__ == "function"
    assert encode(_WHEEL_SPEED, 3) == CODEC.encode("WHEEL_SPEED", _WHEEL_SPEED, 3)


_WHEEL_SPEED = {
    "WheelSpeed": 61.23,
    "VehicleSpeed": 20.5,
    "WheelSpeedValid": 1,
    "VehicleSpeedValid": 1,
}

# A whole codec in a process of its own: seeded random and hostile encodes and decodes of every
# message through Codec.encode/decode (dispatch, fast and general paths), hashed.
_CODEC_DIGEST = """
import hashlib, math, random
from dbc.codec import Codec
from dbc.frame import Frame
from dbc import specialise
codec = Codec()
rng = random.Random(16)
digest = hashlib.sha256()
kinds = (None, "x", True, math.nan, math.inf, -math.inf, 2**80, -1, 0.5, 2.5, 1e-9, "OFF", "PID")
for _ in range(6000):
    message = rng.choice(codec.database.messages)
    entry = codec._lookup(message.name)
    values = {}
    for signal in message.signals:
        if signal.name in entry.inputs:
            low = -10.0 if signal.minimum is None else float(signal.minimum)
            high = 10.0 if signal.maximum is None else float(signal.maximum)
            pick = rng.random()
            if pick < 0.05:
                values[signal.name] = rng.choice(kinds)
            elif pick < 0.3:
                values[signal.name] = rng.randint(math.floor(low) - 1, math.ceil(high) + 1)
            else:
                values[signal.name] = rng.uniform(low - 0.01 * (high - low), high * 1.01)
    counter = None if entry.e2e is None else rng.choice((rng.randint(-20, 40), True, None, 1.0))
    try:
        frame = codec.encode(message.name, values, counter)
        outcome = repr(frame)
    except Exception as exc:
        frame = Frame(message.frame_id, rng.randbytes(message.length))
        outcome = repr((type(exc), str(exc)))
    digest.update(outcome.encode())
    data = bytearray(frame.data)
    if data and rng.random() < 0.5:
        data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    if rng.random() < 0.1:
        data = data[: rng.randrange(len(data) + 1)]
    for candidate in (frame, Frame(frame.arbitration_id, bytes(data), frame.is_extended_id)):
        try:
            outcome = repr(codec.decode(candidate))
        except Exception as exc:
            outcome = repr((type(exc), str(exc)))
        digest.update(outcome.encode())
kind = type(codec.encoder("WHEEL_SPEED").generated).__module__
print(kind, digest.hexdigest())
"""


def _codec_digest(interpreted: bool) -> tuple[str, str]:
    env = {k: v for k, v in os.environ.items() if k != loader.DISABLE_ENV}
    if interpreted:
        env[loader.DISABLE_ENV] = "1"
    done = subprocess.run(
        [sys.executable, "-c", _CODEC_DIGEST], cwd=ROOT, env=env, capture_output=True,
        text=True, check=False, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    kind, digest = done.stdout.split()
    return kind, digest


_MANIFEST = loader.Manifest.read(loader.build_dir())


@pytest.mark.skipif(
    _MANIFEST is None or not _MANIFEST.usable(),
    reason="no usable compiled build in this interpreter (make builds it)",
)
def test_compiled_and_interpreted_processes_give_the_same_codec_results() -> None:
    compiled_kind, compiled_digest = _codec_digest(interpreted=False)
    source_kind, source_digest = _codec_digest(interpreted=True)
    assert compiled_kind == specialise.BUILT_MODULE
    assert source_kind != specialise.BUILT_MODULE
    assert compiled_digest == source_digest


def test_int_bounds_are_the_float_comparison() -> None:
    # For every int, the generated integer test is Python's exact int-float comparison.
    bounds = [-math.inf, math.inf, math.nan, -1e-06, 1.000001, 0.0, -0.0, 2.5, -2.5, 1e300, 7]
    values = [-(2**80), -3, -2, -1, 0, 1, 2, 3, 7, 8, 2**80]
    for low in bounds:
        for high in bounds:
            test = specialise._int_range("v", low, high)
            for v in values:
                assert eval(test, {"v": v}) == (low <= v <= high), (low, high, v, test)
