"""The edge between the nodes' `dbc.Frame` and python-can's `can.Message`."""

import numbers

import can

from dbc import Frame

from .errors import FrameFormatError

__all__ = ["copy_message", "from_message", "has_integer_fields", "is_classic_data", "to_message"]


def to_message(
    frame: Frame, timestamp_s: float = 0.0, *, channel: str | None = None, is_rx: bool = True
) -> can.Message:
    """A classic CAN data frame as a `can.Message`.

    Parameters
    ----------
    frame : Frame
        The frame.
    timestamp_s : float
        python-can timestamps are seconds (simulated or from the bus).
    channel : str, optional
        Channel name written into logs.
    is_rx : bool
        Direction as python-can records it.
    """
    return can.Message(
        timestamp=timestamp_s,
        arbitration_id=frame.arbitration_id,
        is_extended_id=frame.is_extended_id,
        data=frame.data,
        channel=channel,
        is_rx=is_rx,
    )


def copy_message(
    msg: can.Message,
    channel: can.typechecking.Channel | None,
    *,
    is_rx: bool = True,
    timestamp_s: float | None = None,
) -> can.Message:
    """A copy of ``msg`` on ``channel``, in direction ``is_rx`` (python-can's default for a new
    message: True), at ``timestamp_s`` (None: ``msg``'s), every other field as it is; the
    caller's message is never modified."""
    return can.Message(
        timestamp=msg.timestamp if timestamp_s is None else timestamp_s,
        arbitration_id=msg.arbitration_id,
        is_extended_id=msg.is_extended_id,
        is_remote_frame=msg.is_remote_frame,
        is_error_frame=msg.is_error_frame,
        channel=channel,
        dlc=msg.dlc,
        data=msg.data,
        is_fd=msg.is_fd,
        is_rx=is_rx,
        bitrate_switch=msg.bitrate_switch,
        error_state_indicator=msg.error_state_indicator,
    )


def has_integer_fields(msg: can.Message) -> bool:
    """Whether ``msg``'s arbitration id and DLC are integers. python-can's udp_multicast
    receiver makes a message of any msgpack map a peer sends that ``Message(check=True)``
    takes, and that checks values, not types: a float or NaN id, a DLC of 8.0, pass, and break
    whatever formats or packs them as integers (the log writers: ``"{:X}"``, BLF's
    ``struct.pack``)."""
    return all(
        type(value) is int or isinstance(value, numbers.Integral)
        for value in (msg.arbitration_id, msg.dlc)
    )


def is_classic_data(msg: can.Message) -> bool:
    """Whether :func:`from_message` accepts ``msg``: a classic data frame of 0 to 8 bytes."""
    return not (msg.is_error_frame or msg.is_remote_frame or msg.is_fd or len(msg.data) > 8)


def from_message(msg: can.Message) -> Frame:
    """The `Frame` of a received `can.Message`.

    Raises
    ------
    FrameFormatError
        For a remote, error or CAN FD frame, or more than 8 bytes: nodes speak classic data
        frames only, so anything else is refused here rather than half-decoded later.
    """
    if msg.is_error_frame or msg.is_remote_frame or msg.is_fd:
        kind = "error" if msg.is_error_frame else "remote" if msg.is_remote_frame else "CAN FD"
        raise FrameFormatError(f"not a classic data frame: {kind} frame 0x{msg.arbitration_id:X}")
    if len(msg.data) > 8:
        raise FrameFormatError(f"classic CAN carries at most 8 bytes, got {len(msg.data)}")
    return Frame(msg.arbitration_id, bytes(msg.data), bool(msg.is_extended_id))
