"""Row 7 of docs/BENCHMARKS.md: where the time of one default dry stop goes, per package.

One stop through the simulated bus (:func:`tools.bench.sim.run_sim_stop`, as row 1) and the
same stop in the direct loop (:func:`tools.bench.sim.run_direct_stop`, row 1's baseline), each
under :mod:`cProfile`. The *self* time (``tottime``) of every function is summed by the
top-level package of its source file: ours (``dbc``, ``plant``, ``ecu``, ``vbus``,
``tools``), the third-party ``cantools``, ``e2e`` (autosar-e2e), ``can`` (python-can) and
``numpy``, and everything else (the standard library, builtins, code generated at run time
such as dataclass ``__init__``). A C function is attributed by the module or type cProfile
names it with (``<built-in method e2e.p01...>``).

cProfile inflates the cost of every Python call, so the shares, not the absolute ms, are the
information.
"""

from __future__ import annotations

import ast
import cProfile
import functools
import pstats
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tools.bench.sim import StopCase, run_direct_stop, run_sim_stop

OURS = ("dbc", "plant", "ecu", "vbus", "tools")
THIRD_PARTY = ("cantools", "e2e", "can", "numpy")
REST = "python stdlib/builtins"
PACKAGES = (*OURS, *THIRD_PARTY, REST)
TOP_N = 3
ROOT = Path(__file__).resolve().parents[2]
NOTE = (
    "cProfile inflates per-call overhead, so the shares, not the absolute ms, are the information"
)

_BUILTIN = re.compile(r"<built-in method ([\w.]+)>")
_METHOD = re.compile(r"<method '[^']*' of '([\w.]+)' objects>")
_PROFILER = "_lsprof"

# pstats' raw entry: (primitive calls, calls, tottime, cumtime, callers)
FuncKey = tuple[str, int, str]


def _top_level(dotted: str) -> str:
    head = dotted.split(".", 1)[0]
    return head if head in PACKAGES else REST


def _module_of(path: Path) -> str | None:
    """``vbus.sim`` for ``<repo>/vbus/sim.py``; ``cantools.database`` in site-packages."""
    parts: tuple[str, ...]
    if path.is_relative_to(ROOT) and ".venv" not in path.relative_to(ROOT).parts:
        parts = path.relative_to(ROOT).with_suffix("").parts
    elif "site-packages" in path.parts:
        parts = path.parts[path.parts.index("site-packages") + 1 :]
        parts = (*parts[:-1], Path(parts[-1]).stem)
    else:
        return None
    if parts and parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts) if parts else None


def classify(key: FuncKey) -> str:
    """The package a cProfile entry's self time belongs to (one of :data:`PACKAGES`)."""
    filename, _, name = key
    if filename == "~":
        match = _BUILTIN.fullmatch(name) or _METHOD.fullmatch(name)
        return _top_level(match.group(1)) if match else REST
    module = _module_of(Path(filename))
    return REST if module is None else _top_level(module)


_ANONYMOUS: dict[type[ast.expr], str] = {
    ast.Lambda: "<lambda>",
    ast.ListComp: "<listcomp>",
    ast.SetComp: "<setcomp>",
    ast.DictComp: "<dictcomp>",
    ast.GeneratorExp: "<genexpr>",
}


@functools.cache
def _qualnames(filename: str) -> dict[tuple[int, str], str]:
    """(first line, code name) of every function of a source file → its qualified name.

    A decorated function's code starts at its first decorator: both lines are mapped.
    """
    try:
        tree = ast.parse(Path(filename).read_text(encoding="utf-8"))
    except (OSError, SyntaxError, ValueError):
        return {}
    names: dict[tuple[int, str], str] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for line in (child.lineno, *(d.lineno for d in child.decorator_list)):
                    names.setdefault((line, child.name), f"{prefix}{child.name}")
                visit(child, f"{prefix}{child.name}.<locals>.")
            elif isinstance(child, ast.expr) and type(child) in _ANONYMOUS:
                code_name = _ANONYMOUS[type(child)]
                names.setdefault((child.lineno, code_name), f"{prefix}{code_name}")
                visit(child, prefix)
            else:
                visit(child, prefix)

    visit(tree, "")
    return names


def qualified_name(key: FuncKey) -> str:
    """``vbus.sim.Simulation._run`` for a function in our source tree (or the raw name)."""
    filename, line, name = key
    if filename == "~":
        return name
    module = _module_of(Path(filename)) or Path(filename).name
    return f"{module}.{_qualnames(filename).get((line, name), name)}"


def profile_call(func: Callable[[], object]) -> dict[FuncKey, float]:
    """Self time (s) of every function called by ``func`` under cProfile."""
    profiler = cProfile.Profile()
    profiler.enable()
    try:
        func()
    finally:
        profiler.disable()
    raw: dict[FuncKey, tuple[Any, ...]] = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    return {k: float(v[2]) for k, v in raw.items() if _PROFILER not in k[2]}


def aggregate(self_s: dict[FuncKey, float]) -> dict[str, Any]:
    """Per package: self time (ms), share (%) and, for ours, the top functions (ms)."""
    total = sum(self_s.values())
    by_package: dict[str, float] = dict.fromkeys(PACKAGES, 0.0)
    functions: dict[str, list[tuple[float, FuncKey]]] = {p: [] for p in OURS}
    for key, seconds in self_s.items():
        package = classify(key)
        by_package[package] += seconds
        if package in functions:
            functions[package].append((seconds, key))
    packages: dict[str, Any] = {}
    for package in PACKAGES:
        entry: dict[str, Any] = {
            "self_ms": by_package[package] * 1e3,
            "share_pct": 100.0 * by_package[package] / total if total > 0 else 0.0,
        }
        if package in functions:
            top = sorted(functions[package], key=lambda t: -t[0])[:TOP_N]
            entry["top"] = [{"function": qualified_name(k), "self_ms": s * 1e3} for s, k in top]
        packages[package] = entry
    return {"total_self_ms": total * 1e3, "packages": packages}


def bench_profile(case: StopCase | None = None) -> dict[str, Any]:
    """Row 7: the per-package self time of one stop on the simulated bus and in the direct loop."""
    case = StopCase.on("dry", 0.01) if case is None else case
    sim = aggregate(profile_call(functools.partial(run_sim_stop, case)))
    direct = aggregate(profile_call(functools.partial(run_direct_stop, case)))
    sim_minus_direct_ms = {
        p: sim["packages"][p]["self_ms"] - direct["packages"][p]["self_ms"] for p in PACKAGES
    }
    return {
        "case": case.name,
        "profiler": "cProfile, self time (tottime)",
        "note": NOTE,
        "sim": sim,
        "direct": direct,
        "sim_minus_direct_ms": sim_minus_direct_ms,
    }
