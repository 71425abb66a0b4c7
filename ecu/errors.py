"""The ECU's exception family: bad parameters raise, measurements never do."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping


class EcuError(Exception):
    """Base class of every exception raised by the ``ecu`` package."""


class ParameterError(EcuError, ValueError):
    """A controller, model or reference parameter is out of its valid range."""


def require(condition: bool, message: str) -> None:
    """Raise :class:`ParameterError` with ``message`` unless ``condition`` holds.

    Parameters
    ----------
    condition
        The check that must hold for the parameter to be valid.
    message
        Human-readable description of the violated requirement.
    """
    if not condition:
        raise ParameterError(message)


def require_positive(params: object, names: Iterable[str]) -> None:
    """Raise :class:`ParameterError` naming the first of the fields ``names`` of ``params``
    that is not a finite number > 0."""
    for name in names:
        value = getattr(params, name)
        require(math.isfinite(value) and value > 0.0, f"{name} must be positive")


def require_non_negative(params: object, names: Iterable[str]) -> None:
    """Raise :class:`ParameterError` naming the first of the fields ``names`` of ``params``
    that is not a finite number >= 0."""
    for name in names:
        value = getattr(params, name)
        require(math.isfinite(value) and value >= 0.0, f"{name} must be >= 0")


def require_within(params: object, ranges: Mapping[str, tuple[float, float]]) -> None:
    """Raise :class:`ParameterError` naming the first field of ``params`` (the keys of
    ``ranges``) outside its closed interval ``[low, high]`` (a NaN is outside any)."""
    for name, (low, high) in ranges.items():
        value = getattr(params, name)
        require(low <= value <= high, f"{name} must lie in [{low:g}, {high:g}], got {value!r}")


def require_choice(params: object, name: str, choices: tuple[object, ...]) -> None:
    """Raise :class:`ParameterError` unless the field ``name`` of ``params`` is one of
    ``choices`` (the members of the field's ``Literal`` type: ``typing.get_args(T)``, so that
    the type is the one list of the valid values)."""
    value = getattr(params, name)
    require(
        value in choices,
        f"{name} must be one of {', '.join(map(str, choices))}, got {value!r}",
    )
