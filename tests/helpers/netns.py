"""The private network namespace helper of the cross-process tests: :mod:`tools.common.netns`."""

from tools.common.netns import Netns, netns_unavailable_reason, private_netns

__all__ = ["Netns", "netns_unavailable_reason", "private_netns"]
