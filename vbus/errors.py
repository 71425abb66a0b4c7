"""The exception family of the virtual bus.

Every error `vbus` raises on bad input or on a misbehaving node derives from `VbusError`, so a
CLI can catch one type and print one line.
"""

__all__ = ["FrameFormatError", "NodeError", "ProfileError", "VbusError", "one_line"]


class VbusError(Exception):
    """Base of every error raised by `vbus`."""


class ProfileError(VbusError, ValueError):
    """A timing profile, preset name or profile file is invalid."""


class FrameFormatError(VbusError, ValueError):
    """A frame cannot exist on a classic CAN bus (id out of range, more than 8 bytes...)."""


class NodeError(VbusError):
    """A hosted node broke the `Node` contract (for example it never advances its deadline)."""


def one_line(exc: BaseException, *, cause_type: bool = False) -> str:
    """``exc`` as one line (white space folded; its type's name if it says nothing), followed
    by its cause in parentheses when the cause says more; ``cause_type``: the cause's text
    prefixed with its type's name."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    cause = exc.__cause__
    if cause is not None and str(cause) and str(cause) not in text:
        said = " ".join(str(cause).split())
        text += f" ({type(cause).__name__}: {said})" if cause_type else f" ({said})"
    return text
