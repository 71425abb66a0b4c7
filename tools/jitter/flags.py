"""The ``brake-jitter`` flags: the types of their values (a bad value is argparse's usage error)
and the flags that fit together: a flag the campaign would not use is a usage error before
anything runs (exit code 2: :func:`tools.jitter.cli.usage_problem`), never silently ignored
(:func:`check_flags`).

A flag counts as given when its value differs from the parser's default: a user who writes the
default gets what the flag says either way.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from tools.campaign.attacks import ATTACK_KINDS
from tools.campaign.cases import Perturbation
from tools.common.cli_args import non_negative_float, positive_float, probability
from tools.common.stop import Stop


def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def _grid_list(
    parse: Callable[[str], list[Any]], check: Callable[[Any], object]
) -> Callable[[str], list[Any]]:
    """An argparse type: a non-empty list whose every value ``check`` accepts (``check`` is the
    class that owns the value's range, so the range is written once, there)."""

    def convert(text: str) -> list[Any]:
        values = parse(text)
        if not values:
            raise argparse.ArgumentTypeError(f"expected at least one value, got {text!r}")
        for value in values:
            try:
                check(value)
            except ValueError as exc:
                raise argparse.ArgumentTypeError(str(exc)) from None
        return values

    return convert


def _non_negative_floats(text: str) -> list[float]:
    return [non_negative_float(x.strip()) for x in text.split(",") if x.strip()]


def at_least_one(text: str) -> float:
    """argparse type: a number >= 1 (``--burst-frames``)."""
    value = positive_float(text)
    if value < 1.0:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text!r}")
    return value


def load_share(text: str) -> float:
    """argparse type: a share of the bit rate in [0, 1) (``--load``)."""
    value = probability(text)
    if value >= 1.0:
        raise argparse.ArgumentTypeError(
            f"must be in [0, 1) (a share of the bit rate), got {text!r}"
        )
    return value


def names(text: str) -> list[str]:
    """argparse type: comma-separated names (``--faults``; ``''`` for none)."""
    return [x.strip() for x in text.split(",") if x.strip()]


#: argparse types of the grid's list flags, each value checked by the class that owns it.
ROAD_LIST = _grid_list(names, lambda road: Stop(road=road))
SPEED_LIST = _grid_list(_floats, lambda kmh: Stop(speed_kmh=kmh))
PERIOD_LIST = _grid_list(_floats, lambda ms: Perturbation(period_ms=ms))
JITTER_LIST = _grid_list(_non_negative_floats, float)


def attack_kinds(text: str) -> list[str]:
    """argparse type: some of :data:`tools.campaign.attacks.ATTACK_KINDS` (``--attacks``)."""
    kinds = names(text)
    unknown = [k for k in kinds if k not in ATTACK_KINDS]
    if unknown or not kinds:
        raise argparse.ArgumentTypeError(
            f"unknown attack(s) {', '.join(unknown) or repr(text)}; "
            f"known: {', '.join(ATTACK_KINDS)}"
        )
    return kinds


#: The grid's timing and impairment flags (dest names): ``--sample`` draws its own from the
#: envelope (:class:`tools.campaign.cases.Envelope`), ``--attacks`` has cases of its own.
GRID_FLAGS = ("periods", "jitters", "latency", "loss", "burst", "burst_frames", "duplicate", "load")

#: Flags of the bus target only: the wall-clock stop's limit, the parked pause, the ECU wait.
BUS_FLAGS = ("max_s", "pause_s", "wait_ecu_s")

#: Flags of the sim target only: the worker processes, a Dask cluster, the simulated background
#: load (a real bus's load is not ours to inject: a bus case named ``_load0.3`` ran without it).
SIM_FLAGS = ("workers", "dask", "load")


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def given(
    args: argparse.Namespace, parser: argparse.ArgumentParser, dests: tuple[str, ...]
) -> list[str]:
    """The flags of ``dests`` whose value in ``args`` is not ``parser``'s default."""
    return [_flag(d) for d in dests if getattr(args, d) != parser.get_default(d)]


def check_flags(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    """Refuse flags the campaign ``args`` describe would not use.

    Raises
    ------
    ValueError
        Naming the flags and what they need: grid flags with ``--sample`` or ``--attacks``,
        ``--faults`` or ``--fault-share`` with ``--attacks``, ``--fault-share`` without
        ``--sample``, bus-target flags on the sim target and sim-target flags on the bus.
    """
    attacks = getattr(args, "attacks", None) is not None
    if args.target == "bus":
        if args.controller is not None or args.friction is not None:
            raise ValueError(
                "--controller and --friction configure our ECU (sim target); "
                "the ECU on the bus is configured on its own side"
            )
        if args.secoc:
            raise ValueError("--secoc is for simulated time; on a bus give --secoc-key FILE")
        if attacks:
            raise ValueError("--attacks runs our own ECU in simulated time (sim target only)")
        extra = given(args, parser, SIM_FLAGS)
        if extra:
            raise ValueError(f"{', '.join(extra)}: for the sim target only, not --target bus")
    else:
        if args.secoc_key is not None:
            raise ValueError(
                "--secoc-key is for --target bus; in simulated time --secoc uses a per-case key"
            )
        extra = given(args, parser, BUS_FLAGS)
        if extra:
            raise ValueError(f"{', '.join(extra)}: for --target bus only, not the sim target")
    if attacks:
        if args.secoc:
            raise ValueError("--attacks runs every attack both with and without SecOC")
        if args.sample is not None:
            raise ValueError("--attacks and --sample are two kinds of campaign: choose one")
        extra = given(args, parser, (*GRID_FLAGS, "faults", "fault_share"))
        if extra:
            raise ValueError(f"{', '.join(extra)}: not used by --attacks, which has its own cases")
    elif args.sample is not None:
        extra = given(args, parser, GRID_FLAGS)
        if extra:
            raise ValueError(
                f"{', '.join(extra)}: set the grid; --sample draws each case's timing and "
                "impairments from its own envelope: give one or the other"
            )
    elif args.fault_share != parser.get_default("fault_share"):
        raise ValueError("--fault-share: only with --sample (the grid runs each fault once)")
