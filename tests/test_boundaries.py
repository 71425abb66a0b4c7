"""The dependency rule of DESIGN.md and docs/INTERFACES.md, enforced on the source itself."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# Top-level modules each package must never import.
CLOCKS_AND_IO = {"time", "datetime", "can", "socket", "threading", "asyncio", "subprocess"}
FORBIDDEN: dict[str, set[str]] = {
    "ecu": CLOCKS_AND_IO | {"plant", "vbus", "tools"},
    "plant": CLOCKS_AND_IO | {"ecu", "vbus", "tools"},
    "dbc": CLOCKS_AND_IO | {"ecu", "plant", "vbus", "tools"},
    "vbus": {"ecu", "plant", "tools"},
}


def _imported_top_level_modules(path: Path) -> set[tuple[str, int]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: set[tuple[str, int]] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update((alias.name.split(".")[0], node.lineno) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add((node.module.split(".")[0], node.lineno))
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id == "__import__"
        ):
            found.add(("__import__", node.lineno))
        elif (
            isinstance(node, ast.Attribute)
            and node.attr == "import_module"
            and isinstance(node.value, ast.Name)
            and node.value.id == "importlib"
        ):
            found.add(("importlib.import_module", node.lineno))
    return found


def _is_cli_shim_import(path: Path, module: str) -> bool:
    """`python -m ecu` / `python -m plant` are CLIs: their `__main__` may hand over to `tools`.

    The shim is the one place where the node packages touch the edge; everything it runs (bus,
    clock, runner) lives in `tools` and `vbus`, so the package code itself stays pure.
    """
    return path.name == "__main__.py" and module == "tools"


def _sources(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_respects_dependency_rule(package: str) -> None:
    assert _sources(package), f"package {package}/ has no source"
    forbidden = FORBIDDEN[package] | {"__import__", "importlib.import_module"}
    violations = [
        f"{path.relative_to(ROOT)}:{line} imports {module}"
        for path in _sources(package)
        for module, line in _imported_top_level_modules(path)
        if module in forbidden and not _is_cli_shim_import(path, module)
    ]
    assert not violations, "dependency rule broken:\n" + "\n".join(violations)


def test_rule_checker_catches_a_violation(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import time\nfrom can.bus import BusABC\nfrom . import sibling\n")
    modules = {module for module, _ in _imported_top_level_modules(bad)}
    assert modules == {"time", "can"}


def test_only_the_vbus_clock_reads_the_clock() -> None:
    readers = [
        str(path.relative_to(ROOT))
        for path in _sources("vbus")
        if any(module in {"time", "datetime"} for module, _ in _imported_top_level_modules(path))
    ]
    assert all(path == "vbus/clock.py" for path in readers), readers


def test_ecu_never_names_plant_state() -> None:
    """The ECU must never consume the test-bench message PLANT_STATE (DESIGN.md)."""
    offenders = [
        str(path.relative_to(ROOT))
        for path in _sources("ecu")
        if "PLANT_STATE" in path.read_text(encoding="utf-8")
    ]
    assert not offenders, offenders


# Third-party packages the wire layer may import (docs/INTERFACES.md's table): cantools for the
# DBC, autosar-e2e for the E2E CRC, cryptography for SecOC's AES-CMAC, mypy_extensions for the
# build's class annotations (mypyc_attr, a no-op interpreted), as the nodes use it.
DBC_THIRD_PARTY = {"cantools", "e2e", "cryptography", "mypy_extensions"}


# The codec's generated module, which the build compiles from the DBC into the build directory
# (tools/native): only the generator imports it, by that name.
DBC_BUILT = {"dbc/specialise.py": "dbc_built_codec"}


def test_dbc_imports_only_the_stdlib_and_its_listed_packages() -> None:
    allowed = DBC_THIRD_PARTY | {"dbc", "__future__"} | set(sys.stdlib_module_names)
    violations = [
        f"{path.relative_to(ROOT)}:{line} imports {module}"
        for path in _sources("dbc")
        for module, line in _imported_top_level_modules(path)
        if module not in allowed and DBC_BUILT.get(str(path.relative_to(ROOT))) != module
    ]
    assert not violations, "dbc imports outside its table:\n" + "\n".join(violations)


def test_the_generated_module_is_imported_by_its_name() -> None:
    from dbc import specialise

    assert set(DBC_BUILT.values()) == {specialise.BUILT_MODULE}
    path = ROOT / "dbc" / "specialise.py"
    assert (specialise.BUILT_MODULE, _line_of(path, f"import {specialise.BUILT_MODULE}")) in (
        _imported_top_level_modules(path)
    )


def _line_of(path: Path, text: str) -> int:
    lines = path.read_text(encoding="utf-8").splitlines()
    return next(i for i, line in enumerate(lines, start=1) if line.strip().startswith(text))


# ------------------------------------------------------------------------------------ tools/
# tools/ is one subpackage per feature over a shared layer (docs/INTERFACES.md, "Tools"). A
# feature imports the shared layer and itself, never another feature; `campaign` (the fault and
# attack cases two features run) imports `common` only; `common` imports nothing of tools/ but
# itself. No module of tools/ imports another's private names, and no two import each other,
# directly or through others (imports inside functions count: they still tie the two together).
TOOLS_SHARED_LAYER: dict[str, set[str]] = {"common": set(), "campaign": {"common"}}
TOOLS_FEATURES = {"study", "jitter", "bench", "nodes", "native"}


def _tools_module_name(root: Path, path: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _absolute_module(root: Path, path: Path, node: ast.ImportFrom) -> str:
    """The module a ``from`` import of ``path`` names, a relative one (``from ..x import y``)
    resolved against the package of ``path``, so that it meets the same rules."""
    if node.level == 0:
        return node.module or ""
    package = _tools_module_name(root, path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    base = package[: len(package) - (node.level - 1)]
    return ".".join([*base, node.module] if node.module else base)


def _tools_imports(root: Path, path: Path) -> list[tuple[str, list[str], int]]:
    """(imported tools module, names taken from it, line) for each import of ``tools`` in
    ``path``, relative imports resolved; ``from tools.x import y`` names the module
    ``tools.x.y`` when that is a file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[tuple[str, list[str], int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend(
                (alias.name, [], node.lineno)
                for alias in node.names
                if alias.name.split(".")[0] == "tools"
            )
        elif isinstance(node, ast.ImportFrom):
            module = _absolute_module(root, path, node)
            if module.split(".")[0] != "tools":
                continue
            names = []
            for alias in node.names:
                sub = f"{module}.{alias.name}"
                as_file = root.joinpath(*sub.split("."))
                if as_file.with_suffix(".py").is_file() or (as_file / "__init__.py").is_file():
                    found.append((sub, [], node.lineno))
                else:
                    names.append(alias.name)
            if names:
                found.append((module, names, node.lineno))
    return found


def _tools_graph(root: Path) -> dict[str, list[tuple[str, list[str], int]]]:
    """Module name -> its imports of tools modules, over every source below ``root/tools``."""
    return {
        _tools_module_name(root, path): _tools_imports(root, path)
        for path in sorted((root / "tools").rglob("*.py"))
    }


def _tools_rule_violations(root: Path) -> list[str]:
    graph = _tools_graph(root)
    problems = []
    for module, imports in graph.items():
        parts = module.split(".")
        if len(parts) == 2 and parts[1] not in set(TOOLS_SHARED_LAYER) | TOOLS_FEATURES:
            problems.append(f"{module}: a flat module or unknown package of tools/")
        if len(parts) < 2:
            continue
        own = parts[1]
        allowed = TOOLS_SHARED_LAYER.get(own, set(TOOLS_SHARED_LAYER)) | {own}
        for target, names, line in imports:
            bits = target.split(".")
            if len(bits) > 1 and bits[1] not in allowed:
                problems.append(
                    f"{module}:{line} imports {target} ({own} may use {sorted(allowed)})"
                )
            private = [n for n in names if n.startswith("_") and n != "__version__"]
            if private:
                problems.append(f"{module}:{line} takes private {private} from {target}")
    return problems


def _tools_cycles(root: Path) -> list[list[str]]:
    graph = {m: sorted({t for t, _, _ in imps if t != m}) for m, imps in _tools_graph(root).items()}
    cycles: list[list[str]] = []
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(module: str) -> None:
        state[module] = 1
        path.append(module)
        for target in graph.get(module, []):
            if state.get(target) == 1:
                cycles.append([*path[path.index(target) :], target])
            elif target not in state:
                visit(target)
        path.pop()
        state[module] = 2

    for module in graph:
        if module not in state:
            visit(module)
    return cycles


def test_tools_features_import_only_the_shared_layer_and_themselves() -> None:
    assert (ROOT / "tools" / "common").is_dir()
    problems = _tools_rule_violations(ROOT)
    assert not problems, "tools/ layering broken:\n" + "\n".join(problems)


def test_tools_has_no_import_cycle() -> None:
    cycles = _tools_cycles(ROOT)
    assert not cycles, "import cycles in tools/:\n" + "\n".join(" -> ".join(c) for c in cycles)


def _write_tree(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_tools_rule_checker_catches_each_kind_of_violation(tmp_path: Path) -> None:
    _write_tree(
        tmp_path,
        {
            "tools/__init__.py": "",
            "tools/flat.py": "",
            "tools/common/__init__.py": "",
            "tools/common/base.py": "from tools.study import cli\n",
            "tools/campaign/__init__.py": "",
            "tools/campaign/cases.py": "from tools.common.base import helper\n",
            "tools/study/__init__.py": "",
            "tools/study/cli.py": "from tools.jitter.cli import main\nfrom tools.bench import x\n",
            "tools/jitter/__init__.py": "",
            "tools/jitter/cli.py": "from tools.common.base import _private\n",
            "tools/bench/__init__.py": "",
            "tools/bench/x.py": "def f() -> None:\n    from tools.bench import y\n",
            "tools/bench/y.py": "import tools.bench.x\n",
            "tools/nodes/__init__.py": "",
            "tools/nodes/cli.py": "from ..study import cli\nfrom . import config\n",
            "tools/nodes/config.py": "from ..other import x\n",
        },
    )
    problems = "\n".join(_tools_rule_violations(tmp_path))
    assert "tools.flat: a flat module" in problems
    assert "tools.common.base:1 imports tools.study.cli" in problems
    assert "tools.study.cli:1 imports tools.jitter.cli" in problems
    assert "tools.study.cli:2 imports tools.bench.x" in problems
    assert "takes private ['_private']" in problems
    assert "tools.nodes.cli:1 imports tools.study.cli" in problems  # relative imports too
    assert "tools.nodes.cli:2" not in problems  # its own package, relatively
    assert "tools.nodes.config:1 imports tools.other" in problems
    assert "tools.campaign.cases" not in problems  # campaign may use common
    assert sorted(_tools_cycles(tmp_path)) == [
        ["tools.bench.x", "tools.bench.y", "tools.bench.x"],
        ["tools.common.base", "tools.study.cli", "tools.jitter.cli", "tools.common.base"],
    ]


TOOLS_MODULE_MAX_LINES = 500
"""A module of tools/ longer than this is more than one concept: split it."""


def test_no_module_of_tools_is_above_the_line_limit() -> None:
    long = {
        str(path.relative_to(ROOT)): n
        for path in sorted((ROOT / "tools").rglob("*.py"))
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > TOOLS_MODULE_MAX_LINES
    }
    assert not long, f"modules of tools/ above {TOOLS_MODULE_MAX_LINES} lines: {long}"
