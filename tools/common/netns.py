"""A private network namespace with only loopback in it, for cross-process udp_multicast runs.

Inside it multicast stays on ``lo``: nothing sent there can leave the machine or reach the root
namespace. Needs root and iproute2 (benchmarks and the cross-process tests use it). Usage::

    with private_netns() as ns:
        proc = ns.popen([sys.executable, "-c", "..."])
        ns.run(["ip", "addr"])

The namespace is always deleted, and processes started through it that are still running at
exit are killed (only those, by their own pid).
"""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

__all__ = ["Netns", "netns_unavailable_reason", "private_netns"]

_SETUP = (
    ("ip", "link", "set", "lo", "up"),
    ("ip", "link", "set", "lo", "multicast", "on"),
    ("ip", "route", "add", "224.0.0.0/4", "dev", "lo"),
)


def netns_unavailable_reason() -> str | None:
    """Why private namespaces cannot be made here (None when they can)."""
    if os.geteuid() != 0:
        return "needs root for ip netns"
    if shutil.which("ip") is None:
        return "needs iproute2 (ip netns)"
    return None


class Netns:
    """A named network namespace; commands given to it run inside with ``ip netns exec``."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._procs: list[subprocess.Popen[Any]] = []

    def command(self, args: Sequence[str]) -> list[str]:
        """``args`` prefixed to run inside the namespace."""
        return ["ip", "netns", "exec", self.name, *args]

    def run(self, args: Sequence[str], **kwargs: Any) -> subprocess.CompletedProcess[Any]:
        """``subprocess.run`` inside the namespace (``check=True`` unless given)."""
        kwargs.setdefault("check", True)
        return subprocess.run(self.command(args), **kwargs)

    def popen(self, args: Sequence[str], **kwargs: Any) -> subprocess.Popen[Any]:
        """``subprocess.Popen`` inside the namespace; killed at exit if still running."""
        proc: subprocess.Popen[Any] = subprocess.Popen(self.command(args), **kwargs)
        self._procs.append(proc)
        return proc

    def _reap(self) -> None:
        for proc in self._procs:
            if proc.poll() is None:
                proc.kill()
            proc.wait(timeout=10)
            for stream in (proc.stdin, proc.stdout, proc.stderr):
                if stream is not None:
                    stream.close()


@contextmanager
def private_netns(prefix: str = "brake") -> Iterator[Netns]:
    """Create a uniquely named namespace with loopback and a multicast route; always delete it."""
    name = f"{prefix}-{os.getpid()}-{secrets.token_hex(3)}"
    subprocess.run(["ip", "netns", "add", name], check=True, capture_output=True)
    ns = Netns(name)
    try:
        for step in _SETUP:
            ns.run(step, capture_output=True)
        yield ns
    finally:
        try:
            ns._reap()
        finally:
            subprocess.run(["ip", "netns", "del", name], check=False, capture_output=True)
