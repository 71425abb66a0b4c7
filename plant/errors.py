"""The plant's exception family: every bad input raises a subclass of :class:`PlantError`."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


class PlantError(Exception):
    """Base of every error raised by the plant package."""


class ParameterError(PlantError, ValueError):
    """A physical parameter is out of its meaningful range (negative mass, NaN, ...)."""


class InputError(PlantError, ValueError):
    """A run-time input is invalid (negative or non-finite pressure, time running backwards)."""


def require_finite(name: str, value: float, error: type[PlantError] = ParameterError) -> float:
    """Return ``value`` as a float, or raise ``error`` (:class:`ParameterError` unless told) if
    it is not finite."""
    x = float(value)
    if x != x or x in (float("inf"), float("-inf")):
        raise error(f"{name} must be finite, got {value!r}")
    return x


def require_positive(name: str, value: float) -> float:
    """Return ``value`` if finite and > 0, else raise :class:`ParameterError`."""
    x = require_finite(name, value)
    if x <= 0.0:
        raise ParameterError(f"{name} must be > 0, got {value!r}")
    return x


def require_non_negative(
    name: str, value: float, error: type[PlantError] = ParameterError
) -> float:
    """Return ``value`` if finite and >= 0, else raise ``error`` (:class:`ParameterError`
    unless told)."""
    x = require_finite(name, value, error)
    if x < 0.0:
        raise error(f"{name} must be >= 0, got {value!r}")
    return x


def finite_input(name: str, value: float) -> float:
    """:func:`require_finite` for a run-time input: raises :class:`InputError`."""
    return require_finite(name, value, InputError)


def non_negative_input(name: str, value: float) -> float:
    """:func:`require_non_negative` for a run-time input: raises :class:`InputError`."""
    return require_non_negative(name, value, InputError)


def range_checked(
    *, positive: tuple[str, ...] = (), non_negative: tuple[str, ...] = ()
) -> Callable[[type[T]], type[T]]:
    """Give a parameter class whose checks are ranges of its fields its ``__post_init__``:
    each field named in ``positive`` finite and > 0, each in ``non_negative`` finite and >= 0
    (:func:`require_positive`, :func:`require_non_negative`; the first that is not raises
    :class:`ParameterError`). Goes below ``@dataclass`` (so that the dataclass calls it); a
    class with further checks writes its own ``__post_init__`` instead."""

    def check(params: object) -> None:
        for name in positive:
            require_positive(name, getattr(params, name))
        for name in non_negative:
            require_non_negative(name, getattr(params, name))

    def decorate(cls: type[T]) -> type[T]:
        if "__post_init__" in vars(cls):
            raise TypeError(f"{cls.__name__} has its own __post_init__")
        setattr(cls, "__post_init__", check)  # noqa: B010 (not an attribute of type[T])
        return cls

    return decorate
