"""The ``brake-jitter`` flags that fit together: a flag the campaign would not use is an error
before anything runs, never silently ignored (:func:`check_flags`).

A flag counts as given when its value differs from the parser's default: a user who writes the
default gets what the flag says either way.
"""

from __future__ import annotations

import argparse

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
