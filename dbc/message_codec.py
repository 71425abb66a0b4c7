"""One message's encode and decode, resolved once: what :class:`dbc.Codec` dispatches to.

:meth:`dbc.Codec.encode` and :meth:`dbc.Codec.decode` find a message's :class:`MessageEncoder`
or :class:`MessageDecoder` by name or id and call it; a node holds the ones of the messages it
sends and consumes (:meth:`dbc.Codec.encoder`, :meth:`dbc.Codec.decoder`), so that its calls
per frame skip the lookup. Each tries the message's generated function (:mod:`dbc.specialise`)
and, where that declines (returns None), takes the codec's general path, which raises the
precise error or builds the result the general way: the results and errors of the codec's
methods, whichever way a frame is encoded or decoded.

The build (``tools/native``) compiles this module, so that a compiled node calls them natively.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Final

from mypy_extensions import mypyc_attr

from dbc.frame import Decoded, Frame, SignalValue
from dbc.specialise import FastDecode, FastEncode

__all__ = ["GeneralDecode", "GeneralEncode", "MessageDecoder", "MessageEncoder"]

GeneralEncode = Callable[[Mapping[str, SignalValue], object], Frame]
"""The codec's general encode of one message: (signals, counter) -> frame, or its error."""

GeneralDecode = Callable[[bytes], Decoded]
"""The codec's checks and general decode of one message's payload, or their error."""


# Subclassed by interpreted code (the bench's recording codec), which needs this compiled.
@mypyc_attr(allow_interpreted_subclasses=True)
class MessageEncoder:
    """:meth:`dbc.Codec.encode` of one message.

    Parameters
    ----------
    name : str
        The message.
    generated : callable or None
        Its generated encode (:func:`dbc.specialise.encoder_for`), None if it has none.
    general : callable
        The codec's general path for it.
    """

    def __init__(
        self,
        name: str,
        generated: FastEncode | None,
        general: GeneralEncode,
    ) -> None:
        self.name: Final = name
        self.generated: Final = generated
        self.general: Final = general

    def encode(self, signals: Mapping[str, SignalValue], counter: object = None) -> Frame:
        """``codec.encode(self.name, signals, counter)``; any `counter` is checked there (an
        :class:`dbc.EncodeError`, not a ``TypeError``)."""
        generated = self.generated
        if generated is not None:
            # It checks a plain dict's keys itself; None: the general path.
            frame = generated(signals if type(signals) is dict else dict(signals), counter)
            if isinstance(frame, Frame):
                return frame
        return self.general(signals, counter)


@mypyc_attr(allow_interpreted_subclasses=True)
class MessageDecoder:
    """:meth:`dbc.Codec.decode` of the frames of one message (id).

    Parameters
    ----------
    name : str
        The message.
    frame_id, extended : int, bool
        Its id: :meth:`decode` refuses a frame of another.
    generated : callable or None
        Its generated decode (:func:`dbc.specialise.decoder_for`), None if it has none.
    general : callable
        The codec's checks (length, E2E CRC) and general decode for it.
    """

    def __init__(
        self,
        name: str,
        frame_id: int,
        extended: bool,
        generated: FastDecode | None,
        general: GeneralDecode,
    ) -> None:
        self.name: Final = name
        self.frame_id: Final = frame_id
        self.extended: Final = extended
        self.generated: Final = generated
        self.general: Final = general

    def decode(self, frame: Frame) -> Decoded:
        """``codec.decode(frame)`` for a frame of this message.

        Raises
        ------
        LengthError, CrcError, RangeError
            As :meth:`dbc.Codec.decode`.
        ValueError
            A frame of another id (a caller's mistake, not a bus error).
        """
        if frame.arbitration_id != self.frame_id or frame.is_extended_id != self.extended:
            raise ValueError(
                f"{self.name}'s decoder given a frame of id 0x{frame.arbitration_id:x}"
            )
        generated = self.generated
        data = frame.data
        if generated is not None:
            decoded = generated(data)
            if isinstance(decoded, Decoded):
                return decoded
        # Anything the generated decoder did not accept (it decodes whatever the checks pass):
        # the checks in order, then the general path.
        return self.general(data)
