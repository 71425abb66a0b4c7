"""Suite-wide fixtures: leak checks for python-can buses and threads, tier skips."""

from __future__ import annotations

import signal
import socket
import threading
import time
import weakref
from collections.abc import Iterator

import can
import pytest

from tools.common.netns import netns_unavailable_reason

_open_buses: weakref.WeakSet[can.BusABC] = weakref.WeakSet()
_original_bus_init = can.BusABC.__init__


def _tracking_init(self: can.BusABC, *args: object, **kwargs: object) -> None:
    _original_bus_init(self, *args, **kwargs)  # type: ignore[arg-type]
    _open_buses.add(self)


can.BusABC.__init__ = _tracking_init  # type: ignore[method-assign]


def pytest_configure(config: pytest.Config) -> None:
    """Give the processes the tests start the SIGINT a terminal gives them.

    A shell without job control starts a background command with SIGINT ignored, and an ignored
    signal stays ignored across ``exec``: ``python -m can.logger`` (which relies on Python's
    KeyboardInterrupt) would then never stop on the SIGINT the process tiers send it. A caught
    signal is reset to its default at ``exec``, so installing Python's own handler here makes
    every child start as it would from a terminal.
    """
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _has_socketcan_vcan0() -> bool:
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except (AttributeError, OSError):
        return False
    try:
        sock.bind(("vcan0",))
    except OSError:
        return False
    finally:
        sock.close()
    return True


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    vcan_ok = _has_socketcan_vcan0()
    netns_reason = netns_unavailable_reason()
    for item in items:
        if "vcan" in item.keywords and not vcan_ok:
            item.add_marker(
                pytest.mark.skip(
                    reason="no SocketCAN vcan0 here (make test runs this tier inside run-in-vcan)"
                )
            )
        if "netns" in item.keywords and netns_reason is not None:
            item.add_marker(pytest.mark.skip(reason=netns_reason))


@pytest.fixture(autouse=True)
def no_leaked_buses_or_threads() -> Iterator[None]:
    """Fail a test that leaves a python-can bus open or a thread running behind it."""
    buses_before = {id(bus) for bus in _open_buses}
    threads_before = set(threading.enumerate())
    yield
    leaked_buses = [
        bus
        for bus in list(_open_buses)
        if id(bus) not in buses_before and not getattr(bus, "_is_shutdown", True)
    ]
    for bus in leaked_buses:
        bus.shutdown()
    # Threads that are already stopping get a short grace period to finish.
    deadline = time.monotonic() + 2.0
    leaked_threads = [t for t in threading.enumerate() if t not in threads_before and t.is_alive()]
    for thread in leaked_threads:
        thread.join(timeout=max(0.0, deadline - time.monotonic()))
    leaked_threads = [t for t in leaked_threads if t.is_alive()]
    problems = []
    if leaked_buses:
        problems.append(f"{len(leaked_buses)} python-can bus(es) not shut down: {leaked_buses}")
    if leaked_threads:
        problems.append(f"thread(s) still running: {[t.name for t in leaked_threads]}")
    if problems:
        pytest.fail("; ".join(problems))
