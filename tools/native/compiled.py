"""Build the hot modules with mypyc into the interpreter's prefix (``make`` runs this).

``python -m tools.native.compiled`` copies the core packages' sources and ``dbc/brake.dbc``
into a temporary directory, writes there the codec's generated module
(:func:`dbc.specialise.module_source` of that DBC, :data:`~dbc.specialise.BUILT_MODULE`: the
per-message encode and decode functions the codec otherwise generates and execs at run time),
compiles it and :data:`COMPILED_MODULES` with mypyc (unchanged source), moves the extension
modules (and the generated source, for the record) to :func:`tools.native.loader.build_dir`
(never beside a source file, where a stale one would shadow an edited source) with a manifest
of the hashes of the compiled sources, of every other source of the core packages (mypyc
compiled against their types) and of the DBC, and writes the ``.pth`` file that installs
:mod:`tools.native.loader` at interpreter start. Any failure (no compiler, a module mypyc
refuses) leaves no build: everything runs interpreted, as the reference always can
(``BRAKE_INTERPRETED=1``). ``--remove`` deletes the build.

Compiled: the physics (``plant/vehicle``, its fast path ``plant/vehicle_fast``), the bus
(``vbus/frame_time``, ``vbus/event_loop``, ``vbus/result``) and the two nodes with what they
call for every frame (``ecu/node``, ``ecu/supervision``, ``ecu/status``, ``plant/node``,
``plant/sensors``, ``plant/actuator``, ``plant/driver``, ``plant/hydraulics``,
``dbc/schedule``, ``dbc/e2e``), and the codec's generated module. The nodes allow interpreted
subclasses (``mypyc_attr``: tests subclass them as wrong nodes); the event loop takes its
frame-bit counter as an argument from ``vbus/sim``, which stays interpreted: it checks a run's
arguments, and must raise the bus's own errors where a compiled signature raises a bare
``TypeError``.

Not compiled, and why: the nodes' configurations (``ecu/config``, ``plant/config``): they are
user input, and a wrongly typed option must meet their checks (a ``ParameterError`` naming it),
where a compiled constructor raises a bare ``TypeError``; the nodes copy what they need when
they are built, so reading them costs nothing per frame. The controllers (``ecu/control/*``) and
the models they call (``ecu/model``, ``ecu/reference``, ``ecu/estimation``): a compiled
dataclass loses its field annotations (``Literal[...]`` and ``float | None`` become ``type``),
from which ``brake-ecu --set`` takes each option's type; and they are the same work in the
direct loop as on the bus, so compiling them would not make the CAN layer cheaper.
``dbc/codec`` itself (the dispatch around the generated functions, and the general path): it is
subclassed by the bench's recorder, and its per-frame work is the generated functions, which
are compiled (above).
What the build pays: docs/BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from dbc.specialise import BUILT_MODULE
from tools.native.loader import DISABLE_ENV, MANIFEST, build_dir, sha256_of

ROOT = Path(__file__).resolve().parents[2]
COMPILED_MODULES = (
    "plant/vehicle.py",
    "plant/vehicle_fast.py",
    "vbus/frame_time.py",
    "vbus/event_loop.py",
    "vbus/result.py",
    "ecu/node.py",
    "ecu/supervision.py",
    "ecu/status.py",
    "plant/node.py",
    "plant/sensors.py",
    "plant/actuator.py",
    "plant/driver.py",
    "plant/hydraulics.py",
    "dbc/schedule.py",
    "dbc/e2e.py",
    "dbc/frame.py",
    "dbc/message_codec.py",
)
"""Sources compiled, relative to the checkout (their imports stay interpreted)."""

# Copied for mypyc's type check: the packages the compiled modules import from.
_PACKAGES = ("dbc", "plant", "ecu", "vbus")
# The DBC the build generates the codec's functions from (dbc.specialise.module_source); its
# hash is recorded with the sources', so that an edited DBC turns the build off as well.
DBC_SOURCE = "dbc/brake.dbc"
GENERATED_SOURCE = f"{BUILT_MODULE}.py"
_GENERATED_DIR = "generated"  # in the build's temporary directory, beside the packages' copy
# Run in the copy, interpreted: the generator and the DBC of the tree being built.
_GENERATE = """
import sys
from pathlib import Path
import dbc
from dbc.database import source_sha256
from dbc.specialise import module_source
if Path(dbc.__file__).resolve().parent != Path.cwd().resolve() / "dbc":
    sys.exit(f"imported {dbc.__file__}, not the copy being built")
database = dbc.load_database()
sys.stdout.write(module_source(database, source_sha256(database)))
"""
PTH_NAME = "brake_compiled.pth"
# Run by site at every interpreter start: a loader that cannot be imported (the checkout moved,
# a package renamed) must not print a traceback in every process; it only means interpreted.
PTH_LINE = (
    'import sys; exec("try:\\n from tools.native.loader import install\\n'
    'except ImportError:\\n pass\\nelse:\\n install()")\n'
)


def module_name(source: str) -> str:
    """``plant/vehicle.py`` -> ``plant.vehicle``."""
    return source.removesuffix(".py").replace("/", ".")


def pth_path() -> Path:
    """The ``.pth`` file in the interpreter's site-packages."""
    return Path(sysconfig.get_paths()["purelib"]) / PTH_NAME


def remove() -> None:
    """Delete the build and its ``.pth`` file (everything then runs interpreted)."""
    pth_path().unlink(missing_ok=True)
    shutil.rmtree(build_dir(), ignore_errors=True)


def build(root: Path = ROOT, sources: Sequence[str] = COMPILED_MODULES) -> Path:
    """Compile ``sources`` of the checkout ``root``; returns the build directory.

    Raises
    ------
    RuntimeError
        mypyc failed (its output in the message); the previous build is removed either way.
    """
    remove()
    with tempfile.TemporaryDirectory(prefix="brake-mypyc-") as tmp:
        work = Path(tmp)
        # Only the packages' sources: no pyproject.toml, whose metadata the setuptools of a
        # mypyc build would validate (and refuse) although nothing is packaged.
        for package in _PACKAGES:
            for path in (root / package).rglob("*.py"):
                target = work / path.relative_to(root)
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, target)
        shutil.copy2(root / DBC_SOURCE, work / DBC_SOURCE)
        # The generated module imports nothing of the packages: compiled on its own (its own
        # directory, a mypyc run and C library of its own) beside the modules, so that it adds
        # a process on the other core instead of growing the modules' one C file, whose compile
        # time grows faster than its size (+23 s of CPU in it, against 12 s alone).
        generated = work / _GENERATED_DIR
        generated.mkdir()
        (generated / GENERATED_SOURCE).write_text(generate(work), encoding="utf-8")
        runs = [
            subprocess.Popen(
                [sys.executable, "-m", "mypyc", *names],
                cwd=where,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            for where, names in ((work, sources), (generated, [GENERATED_SOURCE]))
        ]
        outputs = [run.communicate()[0] for run in runs]
        for run, output in zip(runs, outputs, strict=True):
            if run.returncode != 0:
                raise RuntimeError(f"mypyc failed:\n{output[-4000:]}")
        suffix = importlib_suffix()
        staging = Path(tempfile.mkdtemp(prefix="brake-compiled-", dir=build_dir().parent))
        try:
            _install(root, sources, work, staging, suffix)
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
    pth_path().write_text(PTH_LINE)
    return build_dir()


def generate(work: Path) -> str:
    """The source of :data:`~dbc.specialise.BUILT_MODULE` for the copy in ``work``: its
    generator run on its DBC, in a process of its own (interpreted, importing the copy)."""
    env = dict(os.environ, **{DISABLE_ENV: "1"})
    done = subprocess.run(
        [sys.executable, "-c", _GENERATE], cwd=work, env=env, capture_output=True, text=True,
        check=False,
    )  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(f"generating {GENERATED_SOURCE} failed:\n{done.stderr[-2000:]}")
    return done.stdout


def _install(root: Path, sources: Sequence[str], work: Path, staging: Path, suffix: str) -> None:
    """Move what mypyc built in ``work`` to ``staging`` with its manifest, then into place."""
    extensions: dict[str, str] = {}
    built_in = {source: work for source in sources} | {GENERATED_SOURCE: work / _GENERATED_DIR}
    for source, where in built_in.items():
        built = where / (source.removesuffix(".py") + suffix)
        relative = Path(source).with_name(built.name)
        (staging / relative).parent.mkdir(parents=True, exist_ok=True)
        shutil.move(built, staging / relative)
        extensions[module_name(source)] = str(relative)
    # The group library the modules share, at the top level (its name is mypyc's).
    for lib in work.glob(f"*__mypyc{suffix}"):
        shutil.move(lib, staging / lib.name)
        extensions[lib.name.removesuffix(suffix)] = lib.name
    # The generated module's source, beside its extension: what was compiled, for the record.
    shutil.copy2(work / _GENERATED_DIR / GENERATED_SOURCE, staging / GENERATED_SOURCE)
    manifest = {
        "root": str(root),
        "cache_tag": sys.implementation.cache_tag,
        # The hashes of the copies compiled: a source edited during the build is then stale.
        "sources": {module_name(s): [s, sha256_of(work / s)] for s in sources},
        "extensions": extensions,
        # The rest of what mypyc read: the compiled code is specialised to its types.
        "checked": {
            str(path.relative_to(work)): sha256_of(path)
            for package in _PACKAGES
            for path in sorted((work / package).rglob("*.py"))
            if str(path.relative_to(work)) not in sources
        },
        # The other files the build read: the DBC the generated module comes from.
        "data": {DBC_SOURCE: sha256_of(work / DBC_SOURCE)},
        "generated": {BUILT_MODULE: [GENERATED_SOURCE, sha256_of(staging / GENERATED_SOURCE)]},
    }
    (staging / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    staging.rename(build_dir())


def importlib_suffix() -> str:
    """The extension-module file suffix of this interpreter (``.cpython-311-...so``)."""
    suffix = sysconfig.get_config_var("EXT_SUFFIX")
    return str(suffix) if suffix else ".so"


def main(argv: Sequence[str] | None = None) -> int:
    """Build (or ``--remove``); a failed build is reported and leaves the interpreted code."""
    p = argparse.ArgumentParser(prog="python -m tools.native.compiled", description=__doc__)
    p.add_argument("--remove", action="store_true", help="delete the build")
    args = p.parse_args(argv)
    if args.remove:
        remove()
        return 0
    start = time.perf_counter()
    try:
        where = build()
    except (RuntimeError, OSError) as exc:
        print(f"error: no compiled modules, everything runs interpreted: {exc}", file=sys.stderr)
        return 1
    took = time.perf_counter() - start
    print(
        f"compiled {len(COMPILED_MODULES)} modules and {GENERATED_SOURCE} (from {DBC_SOURCE})"
        f" into {where} in {took:.0f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
