"""Named timing presets and timing-profile files (TOML or JSON).

A file has the shape below; every key is optional, unknown keys are errors, and so are a
``messages`` key that is neither a DBC message name nor the id of a frame the DBC does not
define, and a null time (``period`` alone may be null: no period imposed). Times are given as
integer ``*_ns`` or as ``*_us`` / ``*_ms`` numbers (converted once, here, and rounded to the
nanosecond). ``extends`` starts from a preset: sections merge key by key, messages name by name.

.. code-block:: toml

    name = "my-bench"
    extends = "can-10ms"
    seed = 7

    [bus]
    bitrate = 500000
    background_load = 0.3          # fraction of the bit rate
    background_ids = [0x080, 0x700]

    [ecu]
    mode = "time"                  # or "event"
    period_ms = 5
    phase_ms = 1
    processing_us = 200

    [default]                      # every message not listed below
    latency_us = 100

    [messages.0x7F0]               # a frame the DBC does not define, by id (as vbus.sim names it)
    latency_us = 50

    [messages.WHEEL_SPEED]
    period_ms = 10
    jitter = { kind = "uniform", bound_us = 500 }   # or kind = "normal", sigma_us = ...
    # or an empirical quantile table of J at probabilities 0, 1/N, ..., 1 (non-decreasing;
    # the bound is its last value): { kind = "empirical", quantiles_us = [0, 0, 40, 900, 6500] }
    drop = 0.01
    burst = { p_enter = 0.01, p_exit = 0.25, loss = 1.0 }
    duplicate = 0.001

The presets, from kind to harsh (periods are the DBC's ``GenMsgCycleTime`` unless stated):

``ideal``
    No latency, no jitter, no loss; event-triggered ECU with no processing time. Only the wire
    itself (frame durations, arbitration) separates a frame's output from its delivery.
``can-10ms``
    A healthy production bus: WHEEL_SPEED every 10 ms; 100 µs fixed latency on every message
    (driver and controller queue), sensor messages with up to 500 µs uniform release jitter
    (the sensor task's own jitter), others up to 200 µs; event-triggered ECU, 300 µs processing.
``can-20ms-loaded``
    A slow, busy bus: WHEEL_SPEED every 20 ms; 200 µs latency plus normal jitter (σ 500 µs,
    bounded at 2 ms); 40 % background load, a priority mix of ids partly above ours (one above
    every DBC message, one between BRAKE_PRESSURE_CMD and WHEEL_SPEED, the rest below the
    control loop; all derived from the DBC ids and none of them a DBC id); the ECU is
    time-triggered at 20 ms, 5 ms out of phase with the sensor, with 1 ms processing.
``lossy``
    ``can-10ms`` plus loss: WHEEL_SPEED and BRAKE_PRESSURE_CMD lose 2 % of frames independently
    and more in Gilbert–Elliott bursts (enter 1 %, mean burst 4 frames, all lost); 0.5 % of
    all frames duplicated.
"""

import json
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dbc import Codec, DbcError

from .errors import ProfileError
from .input_file import read_regular_text
from .timing import Burst, BusProfile, EcuTask, Jitter, MessageProfile, TimingProfile

__all__ = ["PRESETS", "load_profile", "preset", "profile_from_dict", "resolve_profile"]

_MS = 1_000_000
_US = 1_000
_UNIT = {"_ns": 1, "_us": _US, "_ms": _MS}

#: The largest timing profile file read (bytes); one holds a few tables, a few kilobytes.
PROFILE_MAX_BYTES = 4 << 20


def _loaded_background_ids() -> list[int]:
    """Background ids of ``can-20ms-loaded``, placed relative to the DBC's ids.

    One wins arbitration over every message of ours, one sits between the pressure command and
    the wheel speed (it delays the sensor, never the command), the rest lose to the control
    loop's frames. `BusProfile` rejects any that the DBC defines.
    """
    codec = Codec()
    cmd = codec.frame_id("BRAKE_PRESSURE_CMD")
    wheel = codec.frame_id("WHEEL_SPEED")
    loop_max = max(cmd, wheel, codec.frame_id("BRAKE_DEMAND"))
    above = min(cmd, wheel) // 2
    between = (cmd + wheel) // 2
    # Low-priority traffic: spread over the rest of the id space, above the loop's ids.
    below = [loop_max + 0x0C0, 0x300, 0x600, 0x700, 0x701, 0x702]
    if min(below) <= loop_max:  # pragma: no cover - only if the DBC moves the loop's ids
        raise ProfileError("can-20ms-loaded: a low-priority background id outranks the loop")
    return [above, between, *below]


_PRESET_DATA: dict[str, dict[str, Any]] = {
    "ideal": {
        "messages": {
            "WHEEL_SPEED": {"period_ms": 10},
            "BRAKE_DEMAND": {"period_ms": 20},
            "ECU_STATUS": {"period_ms": 100},
            "PLANT_STATE": {"period_ms": 10},
        },
    },
    "can-10ms": {
        "extends": "ideal",
        "default": {"latency_us": 100, "jitter": {"kind": "uniform", "bound_us": 200}},
        "ecu": {"mode": "event", "processing_us": 300},
        "messages": {
            "WHEEL_SPEED": {
                "period_ms": 10,
                "latency_us": 100,
                "jitter": {"kind": "uniform", "bound_us": 500},
            },
            "BRAKE_DEMAND": {"latency_us": 100, "jitter": {"kind": "uniform", "bound_us": 500}},
        },
    },
    "can-20ms-loaded": {
        "extends": "ideal",
        "default": {
            "latency_us": 200,
            "jitter": {"kind": "normal", "bound_ms": 2, "sigma_us": 500},
        },
        "ecu": {"mode": "time", "period_ms": 20, "phase_ms": 5, "processing_ms": 1},
        "bus": {
            "background_load": 0.4,
            "background_ids": _loaded_background_ids(),
        },
        "messages": {"WHEEL_SPEED": {"period_ms": 20}, "PLANT_STATE": {"period_ms": 20}},
    },
    "lossy": {
        "extends": "can-10ms",
        "default": {"duplicate": 0.005},
        "messages": {
            "WHEEL_SPEED": {
                "drop": 0.02,
                "duplicate": 0.005,
                "burst": {"p_enter": 0.01, "p_exit": 0.25, "loss": 1.0},
            },
            "BRAKE_PRESSURE_CMD": {
                "latency_us": 100,
                "jitter": {"kind": "uniform", "bound_us": 200},
                "drop": 0.02,
                "duplicate": 0.005,
                "burst": {"p_enter": 0.01, "p_exit": 0.25, "loss": 1.0},
            },
        },
    },
}

PRESETS: tuple[str, ...] = tuple(_PRESET_DATA)
"""Names of the built-in presets."""


def _merge(base: Mapping[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in top.items():
        if key in ("bus", "ecu", "default") and isinstance(value, Mapping):
            out[key] = {**base.get(key, {}), **value}
        elif key == "messages" and isinstance(value, Mapping):
            merged = dict(base.get("messages", {}))
            for name, msg in value.items():
                old = merged.get(name, {})
                merged[name] = {**old, **msg} if isinstance(msg, Mapping) else msg
            out[key] = merged
        else:
            out[key] = value
    return out


def _expand(data: Mapping[str, Any], seen: tuple[str, ...] = ()) -> dict[str, Any]:
    """Resolve ``extends`` chains into one flat dict."""
    if not isinstance(data, Mapping):
        raise ProfileError(f"a profile must be a table/object, got {type(data).__name__}")
    parent = data.get("extends")
    own = {k: v for k, v in data.items() if k != "extends"}
    if parent is None:
        return own
    if not isinstance(parent, str) or parent not in _PRESET_DATA:
        raise ProfileError(f"extends: unknown preset {parent!r}; known: {', '.join(PRESETS)}")
    if parent in seen:
        raise ProfileError(f"extends: cycle through {parent!r}")
    return _merge(_expand(_PRESET_DATA[parent], (*seen, parent)), own)


class _Table:
    """Reads one table of a profile, tracking which keys were used so leftovers are errors."""

    def __init__(self, where: str, data: object) -> None:
        if not isinstance(data, Mapping):
            raise ProfileError(f"{where}: expected a table, got {data!r}")
        self.where = where
        self.data: Mapping[str, Any] = data
        self.used: set[str] = set()

    def get(self, key: str, default: Any = None) -> Any:
        self.used.add(key)
        return self.data.get(key, default)

    def _given(self, stem: str) -> list[tuple[str, Any]]:
        """The (unit suffix, value) ``stem`` was given with: at most one, else an error."""
        given = [
            (suffix, self.data[stem + suffix]) for suffix in _UNIT if stem + suffix in self.data
        ]
        self.used.update(stem + suffix for suffix in _UNIT)
        if len(given) > 1:
            raise ProfileError(
                f"{self.where}: give {stem} once, not as {[stem + s for s, _ in given]}"
            )
        return given

    def time_ns(self, stem: str, default: int) -> int:
        """A non-negative time in ns; an explicit null is a wrong type, as for any non-number."""
        value = self.optional_time_ns(stem, default, nullable=False)
        assert value is not None
        return value

    def optional_time_ns(
        self, stem: str, default: int | None, *, nullable: bool = True
    ) -> int | None:
        """A time in ns, or None when absent with no default or given as null (``nullable``)."""
        given = self._given(stem)
        if not given:
            return default
        suffix, value = given[0]
        if value is None and nullable:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ProfileError(f"{self.where}: {stem}{suffix} must be a number, got {value!r}")
        if suffix == "_ns" and not isinstance(value, int):
            raise ProfileError(f"{self.where}: {stem}_ns must be an integer, got {value!r}")
        if value < 0:
            raise ProfileError(f"{self.where}: {stem}{suffix} must not be negative, got {value!r}")
        return round(value * _UNIT[suffix])

    def times_ns(self, stem: str) -> tuple[int, ...] | None:
        """A list of non-negative times in ns (``stem_ns`` integers, or ``_us``/``_ms`` finite
        numbers, each rounded to the ns), or None when absent."""
        given = self._given(stem)
        if not given:
            return None
        suffix, values = given[0]
        key = stem + suffix
        if isinstance(values, (str, bytes, Mapping)) or not isinstance(values, (list, tuple)):
            raise ProfileError(f"{self.where}: {key} must be a list of numbers, got {values!r}")
        out = []
        for i, value in enumerate(values):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ProfileError(f"{self.where}: {key}[{i}] must be a number, got {value!r}")
            if suffix == "_ns" and not isinstance(value, int):
                raise ProfileError(f"{self.where}: {key}[{i}] must be an integer, got {value!r}")
            if not math.isfinite(value) or value < 0:
                raise ProfileError(
                    f"{self.where}: {key}[{i}] must be finite and not negative, got {value!r}"
                )
            out.append(round(value * _UNIT[suffix]))
        return tuple(out)

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise ProfileError(f"{self.where}: unknown key(s) {', '.join(extra)}")


def _jitter(where: str, data: object) -> Jitter:
    """A jitter table; every error names ``where`` and, for the table, the key the file gave."""
    t = _Table(where, data)
    quantiles = t.times_ns("quantiles")
    if quantiles is not None:
        # Jitter's order check on the same ns values, told in the file's terms: its key and
        # values (rounding to the ns keeps the order, so the values given decrease there too).
        key = next(f"quantiles{s}" for s in _UNIT if f"quantiles{s}" in t.data)
        given = t.data[key]
        for i in range(1, len(quantiles)):
            if quantiles[i] < quantiles[i - 1]:
                raise ProfileError(
                    f"{where}: {key} must be non-decreasing, but [{i}] = {given[i]!r}"
                    f" < [{i - 1}] = {given[i - 1]!r}"
                )
    kind = t.get("kind", "uniform")
    bound_ns = t.time_ns("bound", 0)
    sigma_ns = t.time_ns("sigma", 0)
    try:
        j = Jitter(kind, bound_ns, sigma_ns, () if quantiles is None else quantiles)
    except ProfileError as exc:
        # Jitter's own message names its fields in ns (bound_ns, ...) with their ns values.
        raise ProfileError(f"{where}: {str(exc).removeprefix('jitter: ')}") from None
    t.done()
    return j


def _burst(where: str, data: object) -> Burst:
    t = _Table(where, data)
    b = Burst(p_enter=t.get("p_enter", 0.0), p_exit=t.get("p_exit", 1.0), loss=t.get("loss", 1.0))
    t.done()
    return b


def _message(where: str, data: object, base: MessageProfile) -> MessageProfile:
    t = _Table(where, data)
    jitter = t.get("jitter")
    burst = t.get("burst")
    msg = MessageProfile(
        period_ns=t.optional_time_ns("period", base.period_ns),
        phase_ns=t.time_ns("phase", base.phase_ns),
        latency_ns=t.time_ns("latency", base.latency_ns),
        jitter=base.jitter if jitter is None else _jitter(f"{where}.jitter", jitter),
        drop=t.get("drop", base.drop),
        burst=base.burst if burst is None else _burst(f"{where}.burst", burst),
        duplicate=t.get("duplicate", base.duplicate),
    )
    t.done()
    return msg


def _ident(where: str, value: object) -> int:
    if isinstance(value, str):
        try:
            return int(value, 0)
        except ValueError:
            raise ProfileError(f"{where}: {value!r} is not an id") from None
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProfileError(f"{where}: {value!r} is not an id")
    return value


def _check_message_name(codec: Codec, key: object) -> None:
    """A ``messages`` key is a DBC message name, or the id of a frame the DBC does not define.

    An id is spelled as the simulated bus names such frames (``0x7F0``; ``0x1234ABCD`` for an
    extended id); every other key would match no frame and be silently ignored.
    """
    if not isinstance(key, str):
        raise ProfileError(f"messages: {key!r} is not a message name")
    try:
        codec.frame_id(key)
    except DbcError:
        pass
    else:
        return
    try:
        ident = int(key, 16) if key[:2].lower() == "0x" else None
    except ValueError:
        ident = None
    if ident is None:
        names = ", ".join(sorted(str(m.name) for m in codec.database.messages))
        raise ProfileError(
            f"messages.{key}: not a message of the DBC ({names}),"
            " nor a frame id such as 0x7F0 (every other message takes [default])"
        )
    extended = len(key) == 10
    canonical = f"0x{ident:08X}" if extended else f"0x{ident:03X}"
    if key != canonical or (not extended and ident >= 0x800) or ident >= 1 << 29:
        raise ProfileError(
            f"messages.{key}: write a frame id as 0x + 3 (standard) or 8 (extended)"
            " upper-case hex digits, as 0x7F0"
        )
    named = next(
        (
            str(m.name)
            for m in codec.database.messages
            if m.frame_id == ident and bool(m.is_extended_frame) == extended
        ),
        None,
    )
    if named is not None:
        raise ProfileError(f"messages.{key}: id {key} is {named} in the DBC; use its name")


def profile_from_dict(data: Mapping[str, Any], name: str = "custom") -> TimingProfile:
    """Build and validate a profile from the file schema of this module.

    Parameters
    ----------
    data : Mapping
        Parsed TOML/JSON (may use ``extends``).
    name : str
        Profile name when ``data`` gives none.

    Returns
    -------
    TimingProfile

    Raises
    ------
    ProfileError
        Unknown key or preset, wrong type, value out of range.
    """
    t = _Table("profile", _expand(data))
    bus_t = _Table("bus", t.get("bus", {}))
    ids = bus_t.get("background_ids")
    if ids is not None and not isinstance(ids, list):
        raise ProfileError(f"bus: background_ids must be a list, got {ids!r}")
    defaults = BusProfile()
    bus = BusProfile(
        bitrate=bus_t.get("bitrate", defaults.bitrate),
        background_load=bus_t.get("background_load", defaults.background_load),
        background_ids=(
            defaults.background_ids
            if ids is None
            else tuple(_ident("bus.background_ids", i) for i in ids)
        ),
        background_dlc=bus_t.get("background_dlc", defaults.background_dlc),
    )
    bus_t.done()
    ecu_t = _Table("ecu", t.get("ecu", {}))
    ecu = EcuTask(
        mode=ecu_t.get("mode", "event"),
        period_ns=ecu_t.optional_time_ns("period", None),
        phase_ns=ecu_t.time_ns("phase", 0),
        processing_ns=ecu_t.time_ns("processing", 0),
    )
    ecu_t.done()
    default = _message("default", t.get("default", {}), MessageProfile())
    messages_data = t.get("messages", {})
    if not isinstance(messages_data, Mapping):
        raise ProfileError(f"messages: expected a table, got {messages_data!r}")
    codec = Codec()
    for key in messages_data:
        _check_message_name(codec, key)
    messages = {
        str(key): _message(f"messages.{key}", value, default)
        for key, value in messages_data.items()
    }
    profile = TimingProfile(
        name=t.get("name", name),
        messages=messages,
        default=default,
        ecu=ecu,
        bus=bus,
        seed=t.get("seed", 0),
    )
    t.done()
    return profile


def preset(name: str) -> TimingProfile:
    """A built-in preset by name (see the module docstring for what each models).

    Raises
    ------
    ProfileError
        ``name`` is not one of `PRESETS`.
    """
    if name not in _PRESET_DATA:
        raise ProfileError(f"unknown timing preset {name!r}; known: {', '.join(PRESETS)}")
    return profile_from_dict(_PRESET_DATA[name], name=name)


def _read_toml(path: Path) -> Any:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - only on 3.10
        try:
            import tomli as tomllib  # type: ignore[import-not-found,unused-ignore]
        except ModuleNotFoundError:
            raise ProfileError(
                f"{path}: reading TOML needs Python 3.11 or the tomli package; use a .json file"
            ) from None
    try:
        return tomllib.loads(read_regular_text(path, PROFILE_MAX_BYTES))
    except (tomllib.TOMLDecodeError, RecursionError) as exc:  # (nested too deeply)
        raise ProfileError(f"{path}: invalid TOML: {exc}") from None


def load_profile(path: str | Path) -> TimingProfile:
    """Read a profile file, ``.toml`` or ``.json`` by suffix.

    Raises
    ------
    ProfileError
        Unreadable file (or not a regular file: a FIFO would block; larger than
        :data:`PROFILE_MAX_BYTES`; not UTF-8 text), unknown suffix, syntax error or invalid
        content.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".json"):
        raise ProfileError(f"{path}: a timing profile must be a .toml or .json file")
    try:
        if suffix == ".json":
            data = json.loads(read_regular_text(path, PROFILE_MAX_BYTES))
        else:
            data = _read_toml(path)
    except OSError as exc:  # (NotTextError too: not UTF-8)
        raise ProfileError(f"{path}: cannot read: {exc.strerror}") from None
    except (json.JSONDecodeError, RecursionError) as exc:  # (nested too deeply)
        raise ProfileError(f"{path}: invalid JSON: {exc}") from None
    try:
        return profile_from_dict(data, name=path.stem)
    except ProfileError as exc:
        raise ProfileError(f"{path}: {exc}") from None


def resolve_profile(spec: str) -> TimingProfile:
    """A preset name, or the path of a ``.toml``/``.json`` file (what a ``--timing`` flag takes)."""
    if spec in _PRESET_DATA:
        return preset(spec)
    if spec.lower().endswith((".toml", ".json")):
        return load_profile(spec)
    raise ProfileError(f"unknown timing preset {spec!r}; known: {', '.join(PRESETS)}, or a file")
