"""tools.native: compiled modules are used only for unchanged sources, and give the same bits."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from dbc import load_database, specialise
from dbc.database import source_sha256
from tools.native import compiled, loader

ROOT = Path(__file__).resolve().parents[3]


def _fake_build(tmp_path: Path, source_text: str) -> tuple[Path, Path]:
    """A checkout with one package module and a build directory recording its hash."""
    root = tmp_path / "checkout"
    (root / "pkg").mkdir(parents=True)
    source = root / "pkg" / "mod.py"
    source.write_text(source_text)
    types = root / "pkg" / "types.py"  # a module it imports, checked by the build, not compiled
    types.write_text("Y = 1\n")
    table = root / "pkg" / "table.dbc"  # a data file the build read (the codec's DBC)
    table.write_text("BO_ 1 M: 8 N\n")
    build = tmp_path / "build"
    (build / "pkg").mkdir(parents=True)
    (build / "pkg" / "mod.so").write_bytes(b"not loaded by these tests")
    manifest = {
        "root": str(root),
        "cache_tag": sys.implementation.cache_tag,
        "sources": {"pkg.mod": ["pkg/mod.py", loader.sha256_of(source)]},
        "extensions": {"pkg.mod": "pkg/mod.so"},
        "checked": {"pkg/types.py": loader.sha256_of(types)},
        "data": {"pkg/table.dbc": loader.sha256_of(table)},
    }
    (build / loader.MANIFEST).write_text(json.dumps(manifest))
    return source, build


def test_an_unchanged_source_uses_the_build(tmp_path: Path) -> None:
    source, build = _fake_build(tmp_path, "X = 1\n")
    manifest = loader.Manifest.read(build)
    assert manifest is not None and manifest.usable() and manifest.stale() == []
    finder = loader.CompiledFinder(manifest)
    spec = finder.find_spec("pkg.mod", [str(source.parent)])
    assert spec is not None and spec.origin == str(build / "pkg" / "mod.so")


def test_an_edited_source_wins(tmp_path: Path) -> None:
    source, build = _fake_build(tmp_path, "X = 1\n")
    source.write_text("X = 2\n")
    manifest = loader.Manifest.read(build)
    assert manifest is not None
    assert manifest.stale() == ["pkg.mod"] and not manifest.usable()
    before = list(sys.meta_path)
    assert loader.install(build) is None
    assert sys.meta_path == before


@pytest.mark.parametrize(
    ("name", "edited"), [("types.py", "Y = 2\n"), ("table.dbc", "BO_ 2 M: 8 N\n")]
)
def test_an_edited_checked_source_or_data_file_turns_the_build_off(
    tmp_path: Path, name: str, edited: str
) -> None:
    source, build = _fake_build(tmp_path, "X = 1\n")
    (source.parent / name).write_text(edited)
    manifest = loader.Manifest.read(build)
    assert manifest is not None
    assert manifest.stale() == [f"pkg/{name}"] and not manifest.usable()
    assert loader.install(build) is None


def test_a_deleted_data_file_turns_the_build_off(tmp_path: Path) -> None:
    source, build = _fake_build(tmp_path, "X = 1\n")
    (source.parent / "table.dbc").unlink()
    missing = loader.Manifest.read(build)
    assert missing is not None and missing.stale() == ["pkg/table.dbc"] and not missing.usable()


def test_a_manifest_without_the_data_files_is_no_build(tmp_path: Path) -> None:
    _, build = _fake_build(tmp_path, "X = 1\n")
    raw = json.loads((build / loader.MANIFEST).read_text())
    del raw["data"]
    (build / loader.MANIFEST).write_text(json.dumps(raw))
    assert loader.Manifest.read(build) is None


def test_a_deleted_source_or_another_interpreter_turns_the_build_off(tmp_path: Path) -> None:
    source, build = _fake_build(tmp_path, "X = 1\n")
    source.unlink()
    manifest = loader.Manifest.read(build)
    assert manifest is not None and not manifest.usable()
    _, build = _fake_build(tmp_path / "other", "X = 1\n")
    raw = json.loads((build / loader.MANIFEST).read_text())
    raw["cache_tag"] = "cpython-0"
    (build / loader.MANIFEST).write_text(json.dumps(raw))
    other = loader.Manifest.read(build)
    assert other is not None and not other.usable()


def test_a_broken_manifest_is_no_build(tmp_path: Path) -> None:
    (tmp_path / loader.MANIFEST).write_text("{not json")
    assert loader.Manifest.read(tmp_path) is None
    assert loader.install(tmp_path) is None


def test_a_module_of_another_tree_is_not_served(tmp_path: Path) -> None:
    _, build = _fake_build(tmp_path, "X = 1\n")
    manifest = loader.Manifest.read(build)
    assert manifest is not None
    finder = loader.CompiledFinder(manifest)
    assert finder.find_spec("pkg.mod", [str(tmp_path / "elsewhere" / "pkg")]) is None
    assert finder.find_spec("pkg.other", [str(tmp_path / "checkout" / "pkg")]) is None


def test_the_makefile_rebuilds_on_the_compiled_sources() -> None:
    text = (ROOT / "Makefile").read_text().replace("\\\n", " ")
    match = re.search(r"^COMPILED_SRC\s*:=\s*(.+)$", text, re.MULTILINE)
    assert match is not None
    assert tuple(match.group(1).split()) == compiled.COMPILED_MODULES
    # ... and on every other source of the core packages, which the loader checks too.
    core = re.search(r"^CORE_SRC\s*:=\s*\$\(shell find (.+) -name '\*\.py'\)$", text, re.M)
    assert core is not None and core.group(1).split() == ["dbc", "plant", "ecu", "vbus"]
    # ... and on the DBC the codec's generated module is made from.
    dbc_src = re.search(r"^DBC_SRC\s*:=\s*(\S+)$", text, re.MULTILINE)
    assert dbc_src is not None and dbc_src.group(1) == compiled.DBC_SOURCE
    rule = re.search(r"^\$\(COMPILED\):(.+)\|", text, re.MULTILINE)
    assert rule is not None
    assert {"$(COMPILED_SRC)", "$(CORE_SRC)", "$(DBC_SRC)"} <= set(rule.group(1).split())


_DIGEST = """
import hashlib
from dbc.codec import Codec
from tools.bench.sim import StopCase, _sim_stop, _run_until_stopped
digest = hashlib.sha256()
for road in ("dry", "icy"):
    for period_s in (0.01, 0.001):
        sim, plant = _sim_stop(StopCase.on(road, period_s), 1, Codec())
        result = _run_until_stopped(sim, plant)
        for entry in result.log:
            digest.update(repr((entry[0], entry[1], entry[2], entry[3])).encode())
        digest.update(repr((plant.state, plant.stop_time_s, plant.stopping_distance_m)).encode())
        digest.update(repr((result.counters, result.events, result.busy_ns)).encode())
# The bus alone under delays, jitter, loss, bursts, duplicates and background load.
from tests.vbus.simnodes import Echo, Periodic
from vbus.sim import Simulation
from vbus.timing import Burst, BusProfile, Jitter, MessageProfile, TimingProfile
msg = MessageProfile(latency_ns=50_000, jitter=Jitter("normal", 500_000, 100_000), drop=0.02,
                     duplicate=0.05, burst=Burst(0.01, 0.3))
sim = Simulation(TimingProfile(default=msg, bus=BusProfile(background_load=0.4), seed=3))
sim.add_node("tx", Periodic(0x100, 1_000_000))
sim.add_node("echo", Echo(0x100, 0x200), processing_ns=100_000)
result = sim.run(until_ns=200_370_000)
digest.update(repr((result.log, result.lost, result.counters, result.events, result.end_ns,
                    result.busy_ns, result.stopped)).encode())
import plant.vehicle
print(plant.vehicle.__file__, digest.hexdigest())
"""


def _digest(interpreted: bool) -> tuple[str, str]:
    env = dict(os.environ)
    env.pop(loader.DISABLE_ENV, None)
    if interpreted:
        env[loader.DISABLE_ENV] = "1"
    done = subprocess.run(
        [sys.executable, "-c", _DIGEST], cwd=ROOT, env=env, capture_output=True, text=True,
        check=False, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    where, digest = done.stdout.split()
    return where, digest


@pytest.mark.skipif(
    (m := loader.Manifest.read(loader.build_dir())) is None or not m.usable(),
    reason="no usable compiled build in this interpreter (make builds it)",
)
def test_compiled_stops_give_the_interpreted_bits() -> None:
    compiled_file, compiled_digest = _digest(interpreted=False)
    source_file, source_digest = _digest(interpreted=True)
    assert compiled_file.startswith(str(loader.build_dir()))
    assert source_file == str(ROOT / "plant" / "vehicle.py")
    assert compiled_digest == source_digest


_BUILT = loader.Manifest.read(loader.build_dir())
_needs_build = pytest.mark.skipif(
    _BUILT is None or not _BUILT.usable(),
    reason="no usable compiled build in this interpreter (make builds it)",
)


@_needs_build
def test_the_build_records_every_compiled_module_and_serves_each() -> None:
    assert _BUILT is not None
    assert sorted(_BUILT.sources) == sorted(map(compiled.module_name, compiled.COMPILED_MODULES))
    core = {str(p.relative_to(ROOT)) for pkg in ("dbc", "plant", "ecu", "vbus")
            for p in (ROOT / pkg).rglob("*.py")}  # fmt: skip
    assert set(_BUILT.checked) == core - set(compiled.COMPILED_MODULES)
    assert _BUILT.data == {compiled.DBC_SOURCE: loader.sha256_of(ROOT / compiled.DBC_SOURCE)}
    modules = [compiled.module_name(s) for s in compiled.COMPILED_MODULES]
    modules.append(specialise.BUILT_MODULE)
    code = (
        "import importlib, sys\nfor m in sys.argv[1:]:\n print(importlib.import_module(m).__file__)"
    )
    env = {k: v for k, v in os.environ.items() if k != loader.DISABLE_ENV}
    done = subprocess.run(
        [sys.executable, "-c", code, *modules], cwd=ROOT, env=env, capture_output=True,
        text=True, check=True, timeout=120,
    )  # fmt: skip
    files = done.stdout.split()
    assert len(files) == len(modules)
    assert all(f.startswith(str(loader.build_dir())) for f in files), files


@_needs_build
@pytest.mark.parametrize("source", compiled.COMPILED_MODULES)
def test_an_edit_of_any_compiled_source_turns_the_whole_build_off(
    tmp_path: Path, source: str
) -> None:
    # The build's manifest with one source's recorded hash no longer that of its file: as if
    # the file had been edited since the build.
    raw = json.loads((loader.build_dir() / loader.MANIFEST).read_text())
    module = compiled.module_name(source)
    raw["sources"][module][1] = "0" * 64
    _assert_refused(tmp_path, raw, stale=module)


def _assert_refused(tmp_path: Path, raw: dict[str, Any], stale: str) -> None:
    """The manifest ``raw`` (the build's, one recorded hash changed), written to ``tmp_path``
    with the build's extension files: it names ``stale`` as stale, and installs nothing."""
    for name, relative in raw["extensions"].items():  # the same extension files, by path
        raw["extensions"][name] = str(loader.build_dir() / relative)
    (tmp_path / loader.MANIFEST).write_text(json.dumps(raw))
    edited = loader.Manifest.read(tmp_path)
    assert edited is not None
    assert edited.stale() == [stale] and not edited.usable()
    before = list(sys.meta_path)
    assert loader.install(tmp_path) is None
    assert sys.meta_path == before


@_needs_build
def test_the_built_codec_module_is_the_run_time_generators_text() -> None:
    # What the build compiled is what the generator of this tree makes of its DBC, and it lives
    # in the build directory only, never in the source tree.
    built = loader.build_dir() / compiled.GENERATED_SOURCE
    database = load_database()
    text = specialise.module_source(database, source_sha256(database) or "")
    assert built.read_text(encoding="utf-8") == text
    raw = json.loads((loader.build_dir() / loader.MANIFEST).read_text())
    assert raw["generated"] == {
        specialise.BUILT_MODULE: [compiled.GENERATED_SOURCE, loader.sha256_of(built)]
    }
    for package in ("dbc", "plant", "ecu", "vbus", "tools", "tests"):
        assert not list((ROOT / package).rglob(f"{specialise.BUILT_MODULE}*")), package
    tracked = subprocess.run(
        ["git", "ls-files", f"*{specialise.BUILT_MODULE}*"], cwd=ROOT, capture_output=True,
        text=True, check=True,
    ).stdout  # fmt: skip
    assert tracked == ""


@_needs_build
@pytest.mark.parametrize(
    ("section", "path"),
    [("data", compiled.DBC_SOURCE), ("checked", "dbc/specialise.py"), ("checked", "dbc/table.py")],
)
def test_an_edited_dbc_or_generator_turns_the_whole_build_off(
    tmp_path: Path, section: str, path: str
) -> None:
    # The build's manifest with the DBC's (or the generator's) recorded hash no longer that of
    # its file: as if it had been edited since the build. Nothing compiled is served then, the
    # codec's module included: every codec exec's its functions.
    raw = json.loads((loader.build_dir() / loader.MANIFEST).read_text())
    raw[section][path] = "0" * 64
    _assert_refused(tmp_path, raw, stale=path)
