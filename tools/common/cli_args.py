"""argparse types shared by the command lines: a bad value is a one-line usage error (exit 2);
so is a problem a tool's check (:data:`vbus.cli_common.Check`) finds in flags that do not go
together (:func:`actuator_unused`, :func:`refused_by`)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from typing import Any

from vbus.errors import one_line

__all__ = [
    "MAX_SECONDS",
    "WHEEL_SPEED_PERIOD_MS",
    "actuator_unused",
    "add_actuator_argument",
    "finite_float",
    "float_range",
    "non_negative_float",
    "non_negative_seconds",
    "open_unit_float",
    "positive_float",
    "positive_int",
    "positive_seconds",
    "probability",
    "refused_by",
    "wheel_speed_period_ms",
]

#: The ``WHEEL_SPEED`` periods [ms] the plant may publish and the ECU may expect: brake.dbc's
#: comment on the message ("period configurable 1-20 ms"), the envelope the study covers. Both
#: command lines check ``--wheel-speed-period-ms`` against this one range.
WHEEL_SPEED_PERIOD_MS = (1.0, 20.0)


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def finite_float(text: str) -> float:
    """argparse type: any finite number."""
    return _number(text)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = _number(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    value = _number(text)
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def open_unit_float(text: str) -> float:
    """argparse type: a number in (0, 1) (a slip such as λ0)."""
    value = _number(text)
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {text!r}")
    return value


def probability(text: str) -> float:
    """argparse type: a number in [0, 1]."""
    value = _number(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be a probability in [0, 1], got {text!r}")
    return value


def _bound(value: float) -> str:
    # 1e6 reads "1000000", not "1e+06"; 0.25 stays "0.25".
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def float_range(
    low: float, high: float, *, low_open: bool = False, high_open: bool = False
) -> Callable[[str], float]:
    """argparse type factory: a finite number between ``low`` and ``high``, each end included
    unless ``low_open`` / ``high_open`` (the error names the interval, e.g. ``(4, 400]``)."""
    interval = f"{'(' if low_open else '['}{_bound(low)}, {_bound(high)}{')' if high_open else ']'}"

    def in_range(text: str) -> float:
        value = _number(text)
        above = value > low if low_open else value >= low
        below = value < high if high_open else value <= high
        if not (above and below):
            raise argparse.ArgumentTypeError(f"must be in {interval}, got {text!r}")
        return value

    in_range.__name__ = f"number in {interval}"  # argparse's name for the type
    return in_range


#: argparse type of ``--wheel-speed-period-ms`` (both command lines).
wheel_speed_period_ms = float_range(*WHEEL_SPEED_PERIOD_MS)

#: The longest time a flag in seconds may give (about 31.7 years): the tools turn it into
#: integer nanoseconds, which a finite number of any size is not (``round(1e308 * 1e9)`` is an
#: ``OverflowError``, once an ``error: cannot convert float infinity to integer`` line).
MAX_SECONDS = 1e9

#: argparse type: a time in seconds in (0, :data:`MAX_SECONDS`].
positive_seconds = float_range(0.0, MAX_SECONDS, low_open=True)
#: argparse type: a time in seconds in [0, :data:`MAX_SECONDS`].
non_negative_seconds = float_range(0.0, MAX_SECONDS)


def int_range(low: int, high: int | None = None) -> Callable[[str], int]:
    """argparse type: an integer in [``low``, ``high``] (no upper bound: ``high`` None)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low or (high is not None and value > high):
            bounds = f"at least {low}" if high is None else f"from {low} to {high}"
            raise argparse.ArgumentTypeError(f"must be {bounds}, got {text!r}")
        return value

    return parse


#: argparse type: an integer >= 1.
positive_int = int_range(1)


class _StoreGiven(argparse.Action):
    """Store the value, and ``<dest>_given`` True: the flag is on the command line (its default,
    shown in ``--help``, is no choice the user made)."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        setattr(namespace, self.dest, values)
        setattr(namespace, f"{self.dest}_given", True)


def add_actuator_argument(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    choices: Sequence[str],
    default: str,
    help: str,
) -> None:
    """Add ``--actuator`` (a first-order lag preset of ``--hydraulics lag``) with ``default``;
    ``args.actuator_given`` says whether it was given (:func:`actuator_unused`)."""
    parser.add_argument(
        "--actuator", choices=choices, default=default, action=_StoreGiven, help=help
    )
    parser.set_defaults(actuator_given=False)


def actuator_unused(args: argparse.Namespace) -> str | None:
    """The usage error of an ``--actuator`` given (:func:`add_actuator_argument`) with
    ``--hydraulics valves``, which has no first-order lag; None if there is none."""
    if args.hydraulics == "valves" and args.actuator_given:
        return (
            "argument --actuator: sets the first-order lag of --hydraulics lag; "
            "--hydraulics valves has none (leave --actuator out)"
        )
    return None


def refused_by(build: Callable[[], object]) -> str | None:
    """For a tool's check (:data:`vbus.cli_common.Check`): the one-line message of the
    ``ValueError`` that ``build()`` raises (it builds what the flags alone describe, a
    configuration or the cases, which refuses what cannot work), None if it raises none."""
    try:
        build()
    except ValueError as exc:
        return one_line(exc)
    return None
