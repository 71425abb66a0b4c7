"""The frame types that nodes see: a CAN frame (:class:`Frame`) and its decoded form
(:class:`Decoded`).

Both are values: built once and never changed (their attributes are ``Final``: mypy refuses an
assignment, and compiled, an assignment raises ``AttributeError``), compared and hashed by
their fields. They are plain classes, not dataclasses, so that the build (``tools/native``)
compiles them to native classes: a compiled node or event loop builds a frame and reads its
fields as C struct members, and the codec's compiled functions construct them with one call.
"""

from __future__ import annotations

from typing import Final

__all__ = ["Decoded", "Frame", "SignalValue"]

SignalValue = float | int | str


class Frame:
    """A classic CAN data frame, independent of any bus library.

    ``vbus.convert`` translates it to and from ``can.Message`` at the edge, so that the nodes
    never import python-can.

    Parameters
    ----------
    arbitration_id : int
        11-bit (or 29-bit if `is_extended_id`) identifier.
    data : bytes
        Payload, 0..8 bytes.
    is_extended_id : bool
        True for a 29-bit identifier.

    Raises
    ------
    TypeError
        A field of another type (an ``int`` for `is_extended_id`, a ``bytearray`` payload):
        the same refusal, interpreted or compiled.
    """

    __slots__ = ("arbitration_id", "data", "is_extended_id")

    def __init__(self, arbitration_id: int, data: bytes, is_extended_id: bool = False) -> None:
        # Compiled, the call checks these types itself; interpreted, these checks do.
        if not isinstance(arbitration_id, int):
            raise TypeError(f"arbitration_id must be an int, got {type(arbitration_id).__name__}")
        if not isinstance(data, bytes):
            raise TypeError(f"data must be bytes, got {type(data).__name__}")
        if not isinstance(is_extended_id, bool):
            raise TypeError(f"is_extended_id must be a bool, got {type(is_extended_id).__name__}")
        self.arbitration_id: Final = arbitration_id
        self.data: Final = data
        self.is_extended_id: Final = is_extended_id

    def __eq__(self, other: object) -> bool:
        if other.__class__ is not self.__class__:
            return NotImplemented
        assert isinstance(other, Frame)
        return (
            self.arbitration_id == other.arbitration_id
            and self.data == other.data
            and self.is_extended_id == other.is_extended_id
        )

    def __hash__(self) -> int:
        return hash((self.arbitration_id, self.data, self.is_extended_id))

    def __repr__(self) -> str:
        return (
            f"{type(self).__qualname__}(arbitration_id={self.arbitration_id!r}, "
            f"data={self.data!r}, is_extended_id={self.is_extended_id!r})"
        )

    def __reduce__(self) -> tuple[type[Frame], tuple[int, bytes, bool]]:
        return (type(self), (self.arbitration_id, self.data, self.is_extended_id))


class Decoded:
    """A decoded, validated frame (what :meth:`dbc.Codec.decode` returns).

    Attributes
    ----------
    name : str
        Message name.
    signals : dict[str, float | int | str]
        Physical values; value-table signals by their name. The E2E CRC and counter and the
        SecOC freshness value and MAC (:mod:`dbc.secoc`, checked on the raw frame) are not in
        it, so ``codec.encode(d.name, d.signals, d.counter)`` rebuilds the frame. Each decode
        hands out a dict of its own.
    counter : int or None
        E2E alive counter, None for an unprotected message.
    """

    __slots__ = ("counter", "name", "signals")

    def __init__(self, name: str, signals: dict[str, SignalValue], counter: int | None) -> None:
        self.name: Final = name
        self.signals: Final = signals
        self.counter: Final = counter

    def __eq__(self, other: object) -> bool:
        if other.__class__ is not self.__class__:
            return NotImplemented
        assert isinstance(other, Decoded)
        return (
            self.name == other.name
            and self.signals == other.signals
            and self.counter == other.counter
        )

    def __hash__(self) -> int:
        # As a frozen dataclass's: of the fields, so unhashable (the signals are a dict).
        return hash((self.name, self.signals, self.counter))

    def __repr__(self) -> str:
        return (
            f"{type(self).__qualname__}(name={self.name!r}, signals={self.signals!r}, "
            f"counter={self.counter!r})"
        )

    def __reduce__(
        self,
    ) -> tuple[type[Decoded], tuple[str, dict[str, SignalValue], int | None]]:
        return (type(self), (self.name, self.signals, self.counter))
