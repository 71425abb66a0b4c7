"""The versions a result depends on: interpreter, numpy, cantools, python-can, this package."""

from __future__ import annotations

import platform
from importlib import metadata


def versions() -> dict[str, str]:
    """Versions of the interpreter and the libraries a result depends on."""
    import numpy

    out = {"python": platform.python_version(), "numpy": numpy.__version__}
    for label, dist in (
        ("cantools", "cantools"),
        ("python-can", "python-can"),
        ("brake-ecu-emulator", "brake-ecu-emulator"),
    ):
        try:
            out[label] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[label] = "unknown"
    return out
