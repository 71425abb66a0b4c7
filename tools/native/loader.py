"""Import the compiled hot modules only while their sources are the ones they were built from.

The build (:mod:`tools.native.compiled`) writes ``manifest.json`` beside the extension modules,
outside the source tree: per compiled module its source file (relative to the checkout) and
that file's SHA-256, the group library the modules share, the SHA-256 of every other source
of the core packages, against whose types mypyc compiled them, and that of the DBC file from
which the build generated the codec's module (:data:`dbc.specialise.BUILT_MODULE`, which has
no source in the tree). :func:`install` (run at interpreter start by the ``.pth`` file of the
build) reads it and, only if *every* recorded file still hashes to its recorded value, puts
:class:`CompiledFinder` first on
``sys.meta_path``. All or nothing: compiled modules call each other natively, so a compiled
module must never run beside a stale copy of another. An edited source therefore turns the
whole set off until the next build (``make`` rebuilds when a source or the DBC changes). Only the
standard library is used here: this runs before anything else is imported.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from importlib.machinery import ModuleSpec
from pathlib import Path
from types import ModuleType

MANIFEST = "manifest.json"
DISABLE_ENV = "BRAKE_INTERPRETED"


def build_dir() -> Path:
    """Where the build puts the compiled modules: the interpreter prefix's ``brake-compiled``."""
    return Path(sys.prefix) / "brake-compiled"


def sha256_of(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class Manifest:
    """What a build recorded (see the module docstring)."""

    root: Path  # the checkout the sources are in
    cache_tag: str  # the interpreter the extensions are built for
    sources: dict[str, tuple[str, str]]  # module -> (source path relative to root, sha256)
    extensions: dict[str, str]  # module or group library -> extension path relative to build
    directory: Path  # the build directory
    # Every other source the build type-checked the compiled ones against (path relative to
    # root -> sha256): compiled code is specialised to their types, so an edit of one is stale.
    checked: dict[str, str]
    # The other files the build read (path relative to root -> sha256): the DBC the generated
    # codec module is made from; an edit of one is stale too.
    data: dict[str, str]

    @classmethod
    def read(cls, directory: Path) -> Manifest | None:
        """The manifest in ``directory``, None if there is none or it is unreadable."""
        try:
            raw = json.loads((directory / MANIFEST).read_text(encoding="utf-8"))
            return cls(
                Path(raw["root"]),
                str(raw["cache_tag"]),
                {str(k): (str(v[0]), str(v[1])) for k, v in raw["sources"].items()},
                {str(k): str(v) for k, v in raw["extensions"].items()},
                directory,
                {str(k): str(v) for k, v in raw["checked"].items()},
                {str(k): str(v) for k, v in raw["data"].items()},
            )
        except (OSError, ValueError, KeyError, TypeError, IndexError):
            return None

    def stale(self) -> list[str]:
        """What changed since the build: the compiled modules whose source is missing or no
        longer hashes to the recorded value, then the checked sources and the data files (by
        path) alike."""
        changed = [
            m for m, (source, digest) in self.sources.items() if self._edited(source, digest)
        ]
        for recorded in (self.checked, self.data):
            changed += [path for path, digest in recorded.items() if self._edited(path, digest)]
        return changed

    def _edited(self, source: str, digest: str) -> bool:
        try:
            return sha256_of(self.root / source) != digest
        except OSError:
            return True

    def usable(self) -> bool:
        """True if this interpreter can load the build and no source has changed since."""
        return (
            self.cache_tag == sys.implementation.cache_tag
            and all((self.directory / ext).is_file() for ext in self.extensions.values())
            and not self.stale()
        )


class CompiledFinder:
    """A meta-path finder of the compiled modules of one usable manifest.

    A compiled module is found only as a submodule of the recorded checkout's package (its
    parent's ``__path__`` is the checkout's directory), so a process importing the packages
    from another tree imports that tree's sources.
    """

    def __init__(self, manifest: Manifest) -> None:
        self.manifest = manifest

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        """The extension module's spec for a compiled module, else None (the next finder)."""
        relative = self.manifest.extensions.get(fullname)
        if relative is None:
            return None
        if fullname in self.manifest.sources:
            package_dir = (self.manifest.root / self.manifest.sources[fullname][0]).parent
            if path is None or str(package_dir) not in [str(Path(p)) for p in path]:
                return None
        location = str(self.manifest.directory / relative)
        loader = importlib.machinery.ExtensionFileLoader(fullname, location)
        return importlib.util.spec_from_file_location(fullname, location, loader=loader)


def install(directory: Path | None = None) -> CompiledFinder | None:
    """Put the finder of the build in ``directory`` (default :func:`build_dir`) first on
    ``sys.meta_path`` if it is usable and not turned off; returns it, or None."""
    if os.environ.get(DISABLE_ENV, "") not in ("", "0"):
        return None
    manifest = Manifest.read(build_dir() if directory is None else directory)
    if manifest is None or not manifest.usable():
        return None
    if any(isinstance(f, CompiledFinder) for f in sys.meta_path):
        return None
    finder = CompiledFinder(manifest)
    sys.meta_path.insert(0, finder)
    return finder


def active() -> bool:
    """True if this process imports the compiled modules."""
    return any(isinstance(f, CompiledFinder) for f in sys.meta_path)
