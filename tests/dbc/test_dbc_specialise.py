"""The generated per-message encode/decode against the codec's interpreted paths and e2e."""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Mapping
from typing import Any

import e2e.p01
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dbc
from dbc import e2e as dbc_e2e
from dbc import specialise
from dbc.codec import Codec, Decoded, SignalValue
from dbc.e2e import check as e2e_check
from dbc.table import EncodeStep, Entry
from tests.helpers.e2e_reference import p01_crc

CODEC = Codec()
NAMES = [m.name for m in CODEC.database.messages]
# The generated functions exec'd, and compiled where this process has the build's module
# (tests/tools/native compares the two directly).
BUILT = specialise.built_factories(CODEC.database)
WAYS = ["exec", *(["compiled"] if BUILT is not None else [])]


def _factories(way: str) -> Mapping[str, Callable[..., Any]] | None:
    return BUILT if way == "compiled" else None


def _fast_encoder(name: str, way: str = "exec") -> specialise.FastEncode:
    encode = specialise.encoder_for(CODEC._lookup(name), _factories(way))
    assert encode is not None  # every message of brake.dbc has one
    return encode


def _fast_decoder(name: str, way: str = "exec") -> specialise.FastDecode:
    decode = specialise.decoder_for(CODEC._lookup(name), Decoded, _factories(way))
    assert decode is not None
    return decode


def _outcome(call: object, *args: object) -> object:
    try:
        return ("ok", call(*args))  # type: ignore[operator]
    except dbc.DbcError as exc:
        return (type(exc), str(exc))


def _interpreted_encode(
    entry: Entry,
    plan: tuple[EncodeStep, ...],
    name: str,
    signals: Mapping[str, SignalValue],
    counter: int | None,
) -> dbc.Frame | None:
    """The reference of the generated encoder: the plan's steps, interpreted.

    The codec's former table-driven fast path. For a dict with exactly the message's inputs:
    the same checks in the same order, the same bytes as cantools would give; None where the
    generated encoder must defer to the general path.
    """
    spec = entry.e2e
    if spec is None:
        if counter is not None:
            return None
        packed = 0
    else:
        counter_field = entry.counter_field
        if type(counter) is not int or counter_field is None:
            return None
        packed = (counter % spec.counter_modulus) << counter_field.start  # type: ignore[operator]
    raw: object
    for (
        signal_name, low, high, check, scale, offset, unit, identity, conversion, names,
        start, mask, raw_low, raw_high,
    ) in plan:  # fmt: skip
        value = signals[signal_name]
        cls = type(value)
        if cls is float or cls is int:
            if not low <= value <= high:  # type: ignore[operator]
                check.check(name, value)  # raises unless a value-table raw value
            if scale is not None:
                raw = round((value - offset) / scale)  # type: ignore[operator]
            elif cls is int and unit:
                raw = value
            elif identity:
                raw = round(value)  # type: ignore[arg-type]  # IdentityConversion's
            else:
                raw = conversion.numeric_scaled_to_raw(value)  # type: ignore[attr-defined]
        elif cls is str and names is not None:
            raw = names.get(value)  # type: ignore[arg-type]
            if raw is None:
                check.check(name, value)  # raises: no such value-table entry
                return None
        else:
            return None
        if type(raw) is not int or not raw_low <= raw <= raw_high:  # type: ignore[operator]
            return None
        packed |= (raw & mask) << start  # type: ignore[operator]
    if spec is None:
        return dbc.Frame(entry.frame_id, packed.to_bytes(entry.length, "little"), entry.extended)
    buffer = bytearray(packed.to_bytes(entry.length, "little"))
    dbc_e2e.protect(spec, buffer)
    return dbc.Frame(entry.frame_id, bytes(buffer), entry.extended)


def _values(rng: random.Random, name: str) -> dict[str, object]:
    """Signals around and beyond their DBC ranges, and values of the wrong kind."""
    entry = CODEC._lookup(name)
    message = entry.message
    values: dict[str, object] = {}
    for signal in message.signals:
        if signal.name not in entry.inputs:
            continue
        low = signal.minimum if signal.minimum is not None else -10.0
        high = signal.maximum if signal.maximum is not None else 10.0
        kind = rng.random()
        if kind < 0.02:
            values[signal.name] = rng.choice((math.nan, math.inf, "x", None, True))
        elif kind < 0.1 and signal.choices:
            values[signal.name] = str(rng.choice(list(signal.choices.values())))
        elif kind < 0.15:
            values[signal.name] = rng.choice(
                (low, high, low - 1e-9, high + 1e-9, low - 1, high + 1)
            )
        elif kind < 0.35:
            values[signal.name] = rng.randint(math.floor(low), math.ceil(high))
        else:
            values[signal.name] = rng.uniform(low, high)
    return values


@pytest.mark.parametrize("way", WAYS)
@pytest.mark.parametrize("name", NAMES)
def test_generated_encode_is_the_interpreted_fast_path(name: str, way: str) -> None:
    entry = CODEC._lookup(name)
    assert entry.plan is not None
    fast = _fast_encoder(name, way)
    rng = random.Random(name)
    for _ in range(3000):
        values = _values(rng, name)
        counter = None if entry.e2e is None else rng.choice((rng.randint(-100, 100), 1.5, None))
        got = _outcome(fast, values, counter)
        want = _outcome(_interpreted_encode, entry, entry.plan, name, values, counter)
        assert got == want, (values, counter)


@pytest.mark.parametrize("way", WAYS)
@pytest.mark.parametrize("name", NAMES)
def test_generated_encode_defers_on_wrong_keys(name: str, way: str) -> None:
    entry = CODEC._lookup(name)
    values = _values(random.Random(1), name)
    fast = _fast_encoder(name, way)
    counter = None if entry.e2e is None else 0
    assert fast(values | {"Bogus": 1.0}, counter) is None
    missing = dict(values)
    missing.popitem()
    assert fast(missing, counter) is None
    swapped = dict(missing) | {"Bogus": 1.0}  # same size, one unknown key
    assert fast(swapped, counter) is None


@pytest.mark.parametrize("way", WAYS)
@pytest.mark.parametrize("name", NAMES)
def test_generated_decode_is_the_full_path(name: str, way: str) -> None:
    entry = CODEC._lookup(name)
    fast = _fast_decoder(name, way)
    rng = random.Random(name)
    accepted = deferred = 0
    for _ in range(3000):
        data = bytearray(rng.randbytes(rng.choice((entry.length,) * 9 + (7,))))
        if entry.e2e is not None and len(data) == entry.length and rng.random() < 0.8:
            if rng.random() < 0.1:
                data[1] |= 0x0F  # the invalid counter, correctly protected
            e2e.p01.e2e_p01_protect(
                data,
                entry.e2e.data_id,
                data_id_mode=entry.e2e.data_id_mode,
                length=entry.e2e.data_length,
                offset=entry.e2e.offset,
                increment_counter=False,
            )
        frame = dbc.Frame(entry.frame_id, bytes(data), entry.extended)
        got = fast(bytes(data))
        if got is not None:
            # Accepted: a frame the library's E2E check passes, decoded as the general path.
            accepted += 1
            assert len(data) == entry.length
            assert entry.e2e is None or e2e_check(entry.e2e, bytes(data))
            assert ("ok", got) == _outcome(CODEC._decode_general, entry, bytes(data))
        else:
            # Deferred: for brake.dbc only ever a frame the codec's full path rejects.
            deferred += 1
            assert _outcome(CODEC.decode, frame)[0] != "ok"
    assert accepted > 50 and deferred > 50  # both outcomes were exercised


def test_codec_fast_and_full_paths_agree_on_every_message() -> None:
    plain = Codec()
    for name in NAMES:
        entry = plain._lookup(name)
        values = _values(random.Random(7), name)
        counter = None if entry.e2e is None else 3
        frame = _outcome(plain.encode, name, values, counter)
        reference = _outcome(plain._encode_general, entry, name, values, counter)
        assert frame == reference
        if frame[0] == "ok":
            decoded = plain.decode(frame[1])  # type: ignore[arg-type]
            assert decoded == plain._decode_general(entry, frame[1].data)  # type: ignore[union-attr]


@settings(max_examples=300, deadline=None)
@given(
    st.integers(0, 0xFFFF),
    st.sampled_from(
        [e2e.p01.E2E_P01_DATAID_BOTH, e2e.p01.E2E_P01_DATAID_ALT, e2e.p01.E2E_P01_DATAID_LOW]
    ),
    st.binary(min_size=7, max_size=7),
)
def test_chained_crc_is_the_library_crc(data_id: int, mode: int, tail: bytes) -> None:
    data = bytearray(b"\x00" + tail)
    e2e.p01.e2e_p01_protect(data, data_id, data_id_mode=mode, increment_counter=False)
    start = specialise.p01_start(data_id, mode, tail[0] & 0x0F)
    assert e2e.crc.calculate_crc8(tail, start, False) ^ 0xFF == data[0]
    if mode == e2e.p01.E2E_P01_DATAID_BOTH:
        assert data[0] == p01_crc(data_id, tail)


def test_nibble_mode_has_no_chained_crc() -> None:
    with pytest.raises(ValueError):
        specialise.p01_start(0x1234, e2e.p01.E2E_P01_DATAID_NIBBLE, 0)


@pytest.mark.parametrize("way", WAYS)
def test_encoded_frames_and_decoded_results_are_plain(way: str) -> None:
    signals = {"WheelSpeed": 1.0, "VehicleSpeed": 2.0, "WheelSpeedValid": 1, "VehicleSpeedValid": 1}
    frame = _fast_encoder("WHEEL_SPEED", way)(signals, 4)
    built = dbc.Frame(frame.arbitration_id, frame.data, frame.is_extended_id)  # type: ignore[union-attr]
    assert type(frame) is dbc.Frame and not hasattr(frame, "__dict__")
    assert frame == built and hash(frame) == hash(built) and repr(frame) == repr(built)
    assert frame == CODEC.encode("WHEEL_SPEED", signals, 4)
    decode = _fast_decoder("WHEEL_SPEED", way)
    decoded = decode(frame.data)  # type: ignore[union-attr]
    assert type(decoded) is Decoded
    rebuilt = Decoded(decoded.name, dict(decoded.signals), decoded.counter)
    assert decoded == rebuilt and repr(decoded) == repr(rebuilt)
    # Each decode hands out its own dict.
    assert decode(frame.data).signals is not decoded.signals  # type: ignore[union-attr]
