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
# DBC, autosar-e2e for the E2E CRC, cryptography for SecOC's AES-CMAC.
DBC_THIRD_PARTY = {"cantools", "e2e", "cryptography"}


def test_dbc_imports_only_the_stdlib_and_its_listed_packages() -> None:
    allowed = DBC_THIRD_PARTY | {"dbc", "__future__"} | set(sys.stdlib_module_names)
    violations = [
        f"{path.relative_to(ROOT)}:{line} imports {module}"
        for path in _sources("dbc")
        for module, line in _imported_top_level_modules(path)
        if module not in allowed
    ]
    assert not violations, "dbc imports outside its table:\n" + "\n".join(violations)
