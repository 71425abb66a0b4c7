"""The ECU's state and its ``ECU_STATUS`` report."""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable

from dbc.codec import Codec
from dbc.database import signal_range
from dbc.frame import Frame
from ecu.errors import require

FAULT_BITS = ("FaultRxTimeout", "FaultCrc", "FaultCounter", "FaultRange")
"""The ``ECU_STATUS`` fault flags, in DBC order."""


class EcuState(enum.Enum):
    """ECU state machine; the values are the ``EcuState`` value-table names of the DBC.

    INIT: a consumed message has not been received yet (no command is sent).
    STANDBY: inputs valid, slip control not engaged (the driver's pressure is commanded).
    ACTIVE: the slip controller modulates the pressure (``AbsActive`` = 1).
    FAULT: a consumed message failed supervision (a receive timeout or a qualified error,
    :mod:`ecu.supervision`); the last valid driver pressure is passed through.
    """

    INIT = "INIT"
    STANDBY = "STANDBY"
    ACTIVE = "ACTIVE"
    FAULT = "FAULT"


def _limits(codec: Codec, message: str, signal: str) -> tuple[float, float]:
    return signal_range(codec.database, message, signal)


def _count_max(codec: Codec, signal: str) -> int:
    """The DBC maximum of the ``ECU_STATUS`` count ``signal``: it saturates there, so it
    must exist."""
    maximum = _limits(codec, "ECU_STATUS", signal)[1]
    require(math.isfinite(maximum), f"ECU_STATUS.{signal} needs a DBC maximum (it saturates there)")
    return int(maximum)


class StatusEncoder:
    """Builds ``ECU_STATUS`` frames; saturation limits come from the DBC.

    Parameters
    ----------
    codec
        The codec (and through it the DBC).
    controller
        The controller name as in :func:`ecu.control.make_controller` (``"fbl"``...); its
        upper-case form must be an entry of the DBC's ``Controller`` value table.
    """

    def __init__(self, codec: Codec, controller: str) -> None:
        self._encoder = codec.encoder("ECU_STATUS")
        self.controller = controller.upper()
        choices = codec.database.get_message_by_name("ECU_STATUS").get_signal_by_name("Controller")
        names = {str(v) for v in (choices.choices or {}).values()}
        require(
            self.controller in names,
            f"controller {controller!r} has no ECU_STATUS.Controller entry",
        )
        self._rejected_max = _count_max(codec, "RejectedFrames")
        self._slip_limits = _limits(codec, "ECU_STATUS", "SlipEstimate")
        self._auth_max = _count_max(codec, "AuthFailures")
        self._counter = 0

    def encode(
        self,
        state: EcuState,
        faults: Iterable[str],
        rejected: int,
        slip: float,
        auth_failures: int = 0,
        fault_since_last_status: bool = False,
    ) -> Frame:
        """One ``ECU_STATUS`` frame; the alive counter advances per frame.

        ``rejected`` and ``auth_failures`` (frames that failed SecOC authentication, the
        intrusion count) saturate at their signals' DBC maxima, ``slip`` is clipped to its
        range (a locked wheel's slip estimate can leave it only through bad measurements), a
        NaN, which a command's contract excludes, is sent as 0 (the frame must go out).
        ``fault_since_last_status``: the ECU was in FAULT at some instant since its previous
        status frame (``FaultSinceLastStatus``; set too whenever ``state`` is FAULT).
        """
        # (A set is taken as it is: the node passes a frozenset, every 100 ms.)
        active = faults if isinstance(faults, (set, frozenset)) else set(faults)
        low, high = self._slip_limits
        if slip != slip:  # no controller of ours gives one: a NaN has no slip to report
            slip = 0.0
        signals: dict[str, float | int | str] = {
            "EcuState": state.value,
            "Controller": self.controller,
            "RejectedFrames": min(rejected, self._rejected_max),
            "SlipEstimate": min(max(slip, low), high),
            "AuthFailures": min(auth_failures, self._auth_max),
            "FaultSinceLastStatus": int(fault_since_last_status or state is EcuState.FAULT),
        }
        for bit in FAULT_BITS:
            signals[bit] = 1 if bit in active else 0
        frame = self._encoder.encode(signals, self._counter)
        self._counter += 1
        return frame
