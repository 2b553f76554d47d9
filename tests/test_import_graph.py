"""No import circles in fourd_cosim and mavlink_bridge: their module graph is acyclic.

Every import counts, wherever it stands (module level, inside a function, under ``TYPE_CHECKING``):
a circle hidden in a function or a type-checking block is still two modules that each need the other.
"""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import pytest
from support.models import REPO

PACKAGES = ("fourd_cosim", "mavlink_bridge")


def modules() -> dict[str, Path]:
    """Dotted name -> file of every module of PACKAGES (a package is its __init__.py)."""
    out = {}
    for pkg in PACKAGES:
        for f in (REPO / pkg).rglob("*.py"):
            parts = f.relative_to(REPO).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = f
    return out


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules ``name`` imports (``from pkg import sub`` is an import of pkg.sub, not of pkg)."""
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                mod = ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:  # fourd_cosim.observer.RunInfo -> fourd_cosim.observer
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def import_graph() -> dict[str, set[str]]:
    mods = modules()
    return {name: imports_of(name, path, set(mods)) for name, path in mods.items()}


def test_the_graph_sees_the_imports_it_must_see():
    """The control: known edges are found (a parser that found nothing would find no circle)."""
    g = import_graph()
    assert {"fourd_cosim.algorithm", "fourd_cosim.observer", "fourd_cosim.system"} <= g["fourd_cosim.master"]
    assert "fourd_cosim.geodesy" in g["mavlink_bridge.geo"]
    assert "fourd_cosim.scenario" not in g["mavlink_bridge.geo"]  # geodesy no longer needs the TOML parser
    assert len(g) > 30


def test_fourd_cosim_and_mavlink_bridge_have_no_import_circle():
    try:
        order = list(graphlib.TopologicalSorter(import_graph()).static_order())
    except graphlib.CycleError as exc:
        pytest.fail(f"import circle: {' -> '.join(exc.args[1])}")
    assert order
