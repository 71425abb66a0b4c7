"""Run specifications of the chattering study: the default and --quick matrices, config files.

A run is one stop from 80 km/h to 4 km/h: a controller (and variant), a road, an actuator, the
open model parameters (λ0, κ) and a timing. The study does not run the full factorial:

- core: FBL and FBL+PID × {dry, icy, dry→ice} × τ ∈ {0.3, 0.03} s × every timing;
- variants (FBL on eq. 12 as printed, PID structures b and c, anti-windup) and baselines (no ABS,
  PI, rule-based) × the same roads and actuators × the reduced timing set;
- sensitivity of λ0 and κ: FBL and FBL+PID on dry and icy, τ = 0.3 s, continuous timing;
- ablation of the sample-and-hold loop (group ``ablation``): FBL and FBL+PID on dry and icy, both
  actuators, the direct loop at each bus sample period with zero-order hold, first on exact
  measurements (``zoh-<T>ms``), then on measurements quantised to the DBC's resolutions
  (``zohq-<T>ms``); beside the core ``can-<T>ms`` run this splits the bus effect into sampling,
  quantisation and the bus itself;
- the friction estimate (group ``estimated``): FBL and FBL+PID with ``friction="estimated"`` on
  the dry-to-ice road, continuous and can-10ms, both actuators.

A config file (JSON or TOML) overrides any of the top-level keys of :data:`DEFAULT_CONFIG`.
``hydraulics_authority`` (``"conventional"`` or ``"brake-by-wire"``, :mod:`plant.hydraulics`)
is the plant node's for every run on the bus; the direct loop (continuous and ablation runs)
applies the controller's command as the paper does. With the study's panic stop (150 bar from
t = 0, above the ECU's 120 bar torque cap) the conventional cap never binds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from plant.hydraulics import AUTHORITIES
from tools.common.config_file import read_table
from tools.common.presets import (
    ABLATION_TIMINGS,
    ALL_TIMINGS,
    DEFAULT_KAPPA,
    DEFAULT_LAMBDA0,
    ICE_CHANGE_M,
    ROADS,
    TIMINGS,
    VARIANTS,
    ConfigError,
)
from tools.common.stop import RunSpec, Stop

__all__ = [
    "DEFAULT_CONFIG",
    "QUICK_CONFIG",
    "ConfigError",
    "RunSpec",
    "build_matrix",
    "load_config",
]


DEFAULT_CONFIG: dict[str, Any] = {
    "roads": ["dry", "icy", "dry-ice"],
    "tau_s": [0.3, 0.03],
    "core_variants": ["default-fbl", "default-fblpid"],
    "core_timings": list(TIMINGS),
    "extra_variants": ["printed-eq12", "structure-b", "structure-c", "antiwindup",
                       "no-abs", "pi", "rule"],
    "extra_timings": ["continuous", "can-10ms"],
    "sensitivity_roads": ["dry", "icy"],
    "sensitivity_tau_s": [0.3],
    "lambda0": [0.15, 0.25],
    "kappa": [20.0, 100.0],
    "log_timings": ["can-10ms", "can-20ms", "can-10ms-loss5"],
    "ablation_variants": ["default-fbl", "default-fblpid"],
    "ablation_roads": ["dry", "icy"],
    "ablation_timings": list(ABLATION_TIMINGS),
    "estimated_variants": ["estimated-fbl", "estimated-fblpid"],
    "estimated_roads": ["dry-ice"],
    "estimated_timings": ["continuous", "can-10ms"],
    "hydraulics_authority": "conventional",
    "seed": 1,
}  # fmt: skip

QUICK_CONFIG: dict[str, Any] = {
    "roads": ["dry", "icy"],
    "tau_s": [0.3],
    "core_variants": ["default-fbl", "default-fblpid"],
    "core_timings": ["continuous", "can-10ms"],
    "extra_variants": [],
    "extra_timings": [],
    "sensitivity_roads": [],
    "sensitivity_tau_s": [],
    "lambda0": [],
    "kappa": [],
    "log_timings": ["can-10ms"],
    "ablation_variants": ["default-fbl", "default-fblpid"],
    "ablation_roads": ["dry"],
    "ablation_timings": ["zoh-10ms", "zohq-10ms"],
    "estimated_variants": [],
    "estimated_roads": [],
    "estimated_timings": [],
    "hydraulics_authority": "conventional",
    "seed": 1,
}


def config_names(config: Mapping[str, Any], key: str, known: Mapping[str, Any]) -> list[str]:
    """``config[key]``: a list of names, each one of ``known`` (else :class:`ConfigError`)."""
    values = config[key]
    if not isinstance(values, list) or not all(isinstance(v, str) for v in values):
        raise ConfigError(f"{key}: expected a list of names")
    for v in values:
        if v not in known:
            raise ConfigError(f"{key}: unknown {v!r}; known: {', '.join(known)}")
    return list(values)


def _numbers(config: Mapping[str, Any], key: str) -> list[float]:
    values = config[key]
    ok = isinstance(values, list) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < math.inf for v in values
    )
    if not ok:
        raise ConfigError(f"{key}: expected a list of finite positive numbers")
    return [float(v) for v in values]


#: The config's lists of numbers, by the :class:`Stop` field each value goes to.
_NUMBER_FIELDS = {
    "tau_s": "tau_s",
    "sensitivity_tau_s": "tau_s",
    "lambda0": "lambda0",
    "kappa": "kappa",
}


#: The config's lists that choose no run of their own (which runs are logged).
_NOT_A_SELECTION = frozenset({"log_timings"})


def config_seed(config: Mapping[str, Any]) -> int:
    """``config["seed"]`` (default 1): an integer, never a float truncated, a boolean or a
    string (else :class:`ConfigError`)."""
    seed = config.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ConfigError(f"seed: expected an integer, got {seed!r}")
    return seed


def build_matrix(config: Mapping[str, Any]) -> list[RunSpec]:
    """The run specs of a (validated) configuration, core runs first, without duplicates.

    Raises
    ------
    ConfigError
        A key, name or number the study does not know, or a configuration that selects no run
        (the message names its empty lists).
    """
    unknown = set(config) - set(DEFAULT_CONFIG)
    if unknown:
        raise ConfigError(f"unknown config key(s): {', '.join(sorted(unknown))}")
    cfg = {**DEFAULT_CONFIG, **config}
    roads = config_names(cfg, "roads", ROADS)
    taus = _numbers(cfg, "tau_s")
    logged = set(config_names(cfg, "log_timings", TIMINGS))
    authority = cfg["hydraulics_authority"]
    if authority not in AUTHORITIES:
        raise ConfigError(f"hydraulics_authority: expected one of {', '.join(AUTHORITIES)}")
    # Every number of the file in its stop field's range, also one no run uses (Stop's checks).
    for key, stop_field in _NUMBER_FIELDS.items():
        for value in _numbers(cfg, key):
            probe: dict[str, Any] = {stop_field: value}
            try:
                Stop(**probe)
            except ValueError as exc:
                # The key once (`tau_s must be ...`), or which key gave the field its value.
                said = str(exc)
                raise ConfigError(
                    said if said.startswith(f"{key} ") else f"{key}: {said}"
                ) from None
    specs: dict[str, RunSpec] = {}

    def add(
        group: str,
        variant: str,
        road: str,
        tau: float,
        timing: str,
        lambda0: float = DEFAULT_LAMBDA0,
        kappa: float = DEFAULT_KAPPA,
    ) -> None:
        is_log = group == "core" and timing in logged and road != "dry-ice" and tau == taus[0]
        stop = Stop(**VARIANTS[variant], road=road, tau_s=tau, lambda0=lambda0, kappa=kappa,
                    change_m=ICE_CHANGE_M, hydraulics_authority=authority)  # fmt: skip
        spec = RunSpec(group, variant, stop, ALL_TIMINGS[timing], log=is_log)
        specs.setdefault(spec.key, spec)

    for variant in config_names(cfg, "core_variants", VARIANTS):
        for road in roads:
            for tau in taus:
                for timing in config_names(cfg, "core_timings", TIMINGS):
                    add("core", variant, road, tau, timing)
    for variant in config_names(cfg, "extra_variants", VARIANTS):
        for road in roads:
            for tau in taus:
                for timing in config_names(cfg, "extra_timings", TIMINGS):
                    add("variant", variant, road, tau, timing)
    for variant in ("default-fbl", "default-fblpid"):
        for road in config_names(cfg, "sensitivity_roads", ROADS):
            for tau in _numbers(cfg, "sensitivity_tau_s"):
                for lam in _numbers(cfg, "lambda0"):
                    add("sensitivity", variant, road, tau, "continuous", lambda0=lam)
                for kap in _numbers(cfg, "kappa"):
                    add("sensitivity", variant, road, tau, "continuous", kappa=kap)
    for group, kind in (("ablation", ABLATION_TIMINGS), ("estimated", TIMINGS)):
        for variant in config_names(cfg, f"{group}_variants", VARIANTS):
            for road in config_names(cfg, f"{group}_roads", ROADS):
                for tau in taus:
                    for timing in config_names(cfg, f"{group}_timings", kind):
                        add(group, variant, road, tau, timing)
    if not specs:
        # Refused here, when the config is read: a study of no run would run its other parts
        # and write its results before its report found nothing to report on.
        empty = [k for k, v in cfg.items() if v == [] and k not in _NOT_A_SELECTION]
        raise ConfigError(
            f"the config selects no run: {', '.join(empty)} "
            f"{'is' if len(empty) == 1 else 'are'} empty (each group of runs needs every list "
            "it is made of)"
        )
    return list(specs.values())


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a study config file, ``.json`` or ``.toml`` (keys of :data:`DEFAULT_CONFIG`)."""
    return read_table(path, "a config", ConfigError)
