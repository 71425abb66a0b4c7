"""Timing profiles, presets and profile files (vbus.timing, vbus.presets)."""

import json
import re
from pathlib import Path

import pytest

from dbc import Codec, load_database
from vbus.errors import ProfileError
from vbus.presets import PRESETS, load_profile, preset, profile_from_dict, resolve_profile
from vbus.timing import Burst, BusProfile, EcuTask, Jitter, MessageProfile, TimingProfile

MS = 1_000_000
US = 1_000


def test_presets_load_and_differ() -> None:
    assert set(PRESETS) == {"ideal", "can-10ms", "can-20ms-loaded", "lossy"}
    ideal = preset("ideal")
    assert not ideal.message("WHEEL_SPEED").impaired
    assert ideal.message("WHEEL_SPEED").period_ns == 10 * MS
    assert ideal.ecu == EcuTask() and ideal.bus == BusProfile()
    c10 = preset("can-10ms")
    ws = c10.message("WHEEL_SPEED")
    assert ws.latency_ns == 100 * US and ws.jitter == Jitter("uniform", 500 * US)
    assert c10.ecu.processing_ns == 300 * US and c10.ecu.mode == "event"
    loaded = preset("can-20ms-loaded")
    assert loaded.message("WHEEL_SPEED").period_ns == 20 * MS
    assert loaded.bus.background_load == 0.4 and min(loaded.bus.background_ids) == 0x050
    assert loaded.ecu == EcuTask("time", 20 * MS, 5 * MS, 1 * MS)
    lossy = preset("lossy")
    assert lossy.message("WHEEL_SPEED").burst == Burst(0.01, 0.25, 1.0)
    assert lossy.message("WHEEL_SPEED").jitter == ws.jitter  # inherited from can-10ms
    assert lossy.message("ECU_STATUS").duplicate == 0.005


def test_unknown_preset() -> None:
    with pytest.raises(ProfileError, match="known: ideal"):
        preset("fast")
    with pytest.raises(ProfileError):
        resolve_profile("nope")


TOML = """
name = "bench"
extends = "can-10ms"
seed = 7
[bus]
bitrate = 250000
background_load = 0.25
background_ids = [0x080, 0x700]
[ecu]
mode = "time"
period_ms = 5
phase_us = 1500
processing_us = 200
[default]
latency_us = 50
[messages.WHEEL_SPEED]
period_ms = 2
jitter = { kind = "normal", bound_us = 400, sigma_us = 100 }
drop = 0.01
burst = { p_enter = 0.01, p_exit = 0.25 }
"""


def test_toml_file(tmp_path: Path) -> None:
    path = tmp_path / "bench.toml"
    path.write_text(TOML)
    p = load_profile(path)
    assert p.name == "bench" and p.seed == 7
    assert p.bus == BusProfile(250_000, 0.25, (0x080, 0x700), 8)
    assert p.ecu == EcuTask("time", 5 * MS, 1_500 * US, 200 * US)
    ws = p.message("WHEEL_SPEED")
    assert ws == MessageProfile(
        period_ns=2 * MS,
        latency_ns=100 * US,  # from can-10ms's WHEEL_SPEED entry
        jitter=Jitter("normal", 400 * US, 100 * US),
        drop=0.01,
        burst=Burst(0.01, 0.25, 1.0),
    )
    assert p.message("OTHER").latency_ns == 50 * US
    assert resolve_profile(str(path)) == p


def test_json_file(tmp_path: Path) -> None:
    path = tmp_path / "mine.json"
    data = {
        "bus": {"background_load": 0.1, "background_ids": ["0x7F0"]},
        "messages": {"0x7F1": {"latency_ns": 5}},
    }
    path.write_text(json.dumps(data))
    p = load_profile(path)
    assert p.name == "mine" and p.bus.background_ids == (0x7F0,)
    assert p.message("0x7F1").latency_ns == 5


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"colour": 1}, "unknown key"),
        ({"messages": {"WHEEL_SPEED": {"latency_ns": -1}}}, "negative"),
        ({"messages": {"WHEEL_SPEED": {"latency_ns": 1.5}}}, "integer"),
        ({"messages": {"WHEEL_SPEED": {"latency_ns": 1, "latency_us": 1}}}, "once"),
        ({"messages": {"WHEEL_SPEED": {"drop": 1.5}}}, "probability"),
        (
            {"messages": {"WHEEL_SPEED": {"jitter": {"kind": "triangle", "bound_us": 1}}}},
            "jitter kind",
        ),
        ({"messages": {"WHEEL_SPEED": {"jitter": {"kind": "normal", "bound_us": 1}}}}, "sigma"),
        ({"messages": {"WHEEL_SPEED": {"burst": {"p_enter": 0.1, "p_exit": 0.0}}}}, "p_exit"),
        ({"messages": {"WHEEL_SPEED": {"period_ms": 0}}}, "period_ns"),
        ({"ecu": {"mode": "time"}}, "needs period"),
        ({"ecu": {"mode": "sometimes"}}, "mode"),
        ({"bus": {"background_load": 1.0}}, "background_load"),
        ({"bus": {"background_ids": [0x800]}}, "11-bit"),
        ({"bus": {"bitrate": 0}}, "bitrate"),
        ({"extends": "nope"}, "unknown preset"),
        ({"seed": "x"}, "seed"),
    ],
)
def test_invalid_profiles_raise(data: dict[str, object], match: str) -> None:
    with pytest.raises(ProfileError, match=match):
        profile_from_dict(data)


def test_bad_files_raise(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = ")
    with pytest.raises(ProfileError, match="invalid TOML"):
        load_profile(bad)
    broken = tmp_path / "bad.json"
    broken.write_text("{")
    with pytest.raises(ProfileError, match="invalid JSON"):
        load_profile(broken)
    # Nested too deeply for the parsers: a RecursionError, refused as any syntax error.
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ProfileError, match=r"deep\.json: invalid JSON"):
        load_profile(deep)
    deep_toml = tmp_path / "deep.toml"
    deep_toml.write_text("a = " + "[" * 100_000 + "]" * 100_000)
    with pytest.raises(ProfileError, match=r"deep\.toml: invalid TOML"):
        load_profile(deep_toml)
    with pytest.raises(ProfileError, match="cannot read"):
        load_profile(tmp_path / "missing.toml")
    with pytest.raises(ProfileError, match=r"\.toml or \.json"):
        load_profile(tmp_path / "profile.yaml")
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"messages": {"WHEEL_SPEED": {"drop": 2}}}))
    with pytest.raises(ProfileError, match=r"wrong\.json"):
        load_profile(wrong)


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_a_huge_profile_is_refused_by_its_size(tmp_path: Path, suffix: str) -> None:
    huge = tmp_path / f"huge{suffix}"
    with huge.open("wb") as handle:
        handle.truncate(200 << 20)  # sparse: nothing on disk, 200 MB once read
    with pytest.raises(ProfileError, match=rf"huge\{suffix}: cannot read: larger than 4 MiB$"):
        load_profile(huge)


@pytest.mark.parametrize(
    "key", ["WHEEL_SPEDD", "wheel_speed", "0x0A0", "0x7f0", "0x800", "0xZZZ", "", "default"]
)
def test_message_name_not_in_dbc_raises(tmp_path: Path, key: str) -> None:
    """A misspelled message name would match no frame: it is an error naming file and key."""
    path = tmp_path / "typo.json"
    path.write_text(json.dumps({"messages": {key: {"latency_us": 100}}}))
    with pytest.raises(ProfileError, match=rf"typo\.json: messages\.{re.escape(key)}:"):
        load_profile(path)


def test_message_keys_accepted() -> None:
    """Every DBC message by name, and frames the DBC does not define by the sim's id spelling."""
    names = [str(m.name) for m in load_database().messages]
    keys = [*names, "0x7F0", "0x1234ABCD"]
    p = profile_from_dict({"messages": {k: {"latency_ns": 7} for k in keys}})
    assert all(p.message(k).latency_ns == 7 for k in keys)


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"messages": {"WHEEL_SPEED": {"latency_us": None}}}, "latency_us"),
        ({"messages": {"WHEEL_SPEED": {"phase_ms": None}}}, "phase_ms"),
        ({"default": {"latency_ns": None}}, "latency_ns"),
        ({"default": {"jitter": {"kind": "uniform", "bound_us": None}}}, "bound_us"),
        ({"default": {"jitter": {"kind": "normal", "bound_us": 9, "sigma_us": None}}}, "sigma_us"),
        ({"ecu": {"phase_ms": None}}, "phase_ms"),
        ({"ecu": {"processing_us": None}}, "processing_us"),
    ],
)
def test_null_time_raises(tmp_path: Path, table: dict[str, object], key: str) -> None:
    """JSON null is a wrong type, not zero."""
    path = tmp_path / "nulls.json"
    path.write_text(json.dumps(table))
    with pytest.raises(ProfileError, match=rf"nulls\.json: .*{key} must be a number, got None"):
        load_profile(path)


def test_null_period_means_none_imposed() -> None:
    p = profile_from_dict({"extends": "ideal", "messages": {"WHEEL_SPEED": {"period_ms": None}}})
    assert p.message("WHEEL_SPEED").period_ns is None


def test_background_id_of_a_dbc_message_raises() -> None:
    """Background traffic on a real message's id is an error, from a file or built directly."""
    codec = Codec()
    for message in load_database().messages:
        ident = codec.frame_id(str(message.name))
        with pytest.raises(ProfileError, match=rf"0x{ident:03X} is {message.name} in the DBC"):
            BusProfile(background_load=0.1, background_ids=(0x7F0, ident))
        with pytest.raises(ProfileError, match=str(message.name)):
            profile_from_dict({"bus": {"background_load": 0.1, "background_ids": [ident]}})


@pytest.mark.parametrize("ids", [preset(n).bus.background_ids for n in PRESETS])
def test_preset_background_ids_are_not_dbc_ids(ids: tuple[int, ...]) -> None:
    dbc_ids = {int(m.frame_id) for m in load_database().messages}
    assert ids and not set(ids) & dbc_ids


def test_loaded_preset_ids_relative_to_the_dbc() -> None:
    """can-20ms-loaded: one id outranks all of ours, one sits between command and wheel speed."""
    codec = Codec()
    cmd, wheel = codec.frame_id("BRAKE_PRESSURE_CMD"), codec.frame_id("WHEEL_SPEED")
    ours = [codec.frame_id(str(m.name)) for m in load_database().messages]
    ids = preset("can-20ms-loaded").bus.background_ids
    assert any(i < min(ours) for i in ids)
    assert any(min(cmd, wheel) < i < max(cmd, wheel) for i in ids)
    assert sum(i > max(cmd, wheel, codec.frame_id("BRAKE_DEMAND")) for i in ids) >= len(ids) // 2


def test_scenario_background_ids_are_not_dbc_ids() -> None:
    from tools.common.runs import BACKGROUND_IDS

    dbc_ids = {int(m.frame_id) for m in load_database().messages}
    assert BACKGROUND_IDS and not set(BACKGROUND_IDS) & dbc_ids
    BusProfile(background_load=0.1, background_ids=tuple(BACKGROUND_IDS))


def test_direct_construction_validates() -> None:
    with pytest.raises(ProfileError):
        MessageProfile(latency_ns=-1)
    with pytest.raises(ProfileError):
        TimingProfile(messages={"A": 3})  # type: ignore[dict-item]
    assert TimingProfile().message("ANY") == MessageProfile()
