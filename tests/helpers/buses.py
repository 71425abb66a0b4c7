"""Buses for in-process tests of the wall-clock tools."""

from __future__ import annotations

import time

import can


class GoneAfter(can.BusABC):
    """A virtual bus on which every receive fails (``OSError``) from ``after_s`` on."""

    def __init__(self, channel: str, after_s: float) -> None:
        self._inner = can.Bus(interface="virtual", channel=channel)
        self._fail_at = time.monotonic() + after_s
        super().__init__(channel=channel)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if time.monotonic() >= self._fail_at:
            raise can.CanOperationError("Failed to wait for IP/UDP socket: gone")
        return self._inner.recv(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        raise AssertionError("recv is overridden")

    def shutdown(self) -> None:
        super().shutdown()
        self._inner.shutdown()
