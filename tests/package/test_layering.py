"""Data flows one way through the pipeline: design -> firmware -> sim -> tools.

Every subpackage is imported (so it exists and loads), and the ``import`` statements of its modules
(all of them, also those deferred into functions) are read with :mod:`ast`: a module may import the
foundations (wncs.registry, wncs.errors, wncs.fileio, wncs.assets, wncs itself) and the subpackages
before its own, never those after it.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest
from conftest import ROOT

PKG = ROOT / "host" / "wncs"

#: subpackage -> the wncs subpackages it must not import.
FORBIDDEN = {
    "design": {"firmware", "sim", "tools", "commands"},
    "firmware": {"sim", "tools", "commands"},
    "sim": {"tools", "commands"},
    "tools": {"commands"},
}
#: The foundations every layer may use; they import no subpackage themselves.
FOUNDATIONS = ("registry", "abi", "errors", "fileio", "assets")


def _wncs_imports(path: Path, source: str | None = None) -> list[tuple[int, str]]:
    """``(line, dotted name)`` of every wncs module ``path`` imports (absolute or relative)."""
    tree = ast.parse(path.read_text(encoding="utf-8") if source is None else source)
    pkg = ".".join(("wncs", *path.relative_to(PKG).parent.parts))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "wncs"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] == "wncs":
                # `from wncs import sim` names a subpackage too
                out += [(node.lineno, f"{mod}.{a.name}" if mod == "wncs" else mod) for a in node.names]
    return out


def _layer(dotted: str) -> str | None:
    parts = dotted.split(".")
    return parts[1] if len(parts) > 1 else None


def test_the_scan_resolves_relative_and_package_imports():
    names = {n for _, n in _wncs_imports(PKG / "sim" / "smith.py")}
    assert "wncs.design.loop" in names and "wncs.registry" in names
    src = "from ..sim import emulator\nfrom wncs import tools\ndef f():\n    import wncs.firmware.project\n"
    got = [n for _, n in _wncs_imports(PKG / "design" / "probe.py", src)]
    assert got == ["wncs.sim", "wncs.tools", "wncs.firmware.project"]
    assert [_layer(n) in FORBIDDEN["design"] for n in got] == [True, True, True]


@pytest.mark.parametrize("sub", sorted(FORBIDDEN))
def test_no_import_runs_backwards(sub):
    importlib.import_module(f"wncs.{sub}")
    bad = []
    for path in sorted((PKG / sub).rglob("*.py")):
        importlib.import_module(".".join(("wncs", *path.relative_to(PKG).with_suffix("").parts)).removesuffix(".__init__"))
        for line, name in _wncs_imports(path):
            if _layer(name) in FORBIDDEN[sub]:
                bad.append(f"{path.relative_to(PKG)}:{line}: imports {name}")
    assert not bad, f"wncs.{sub} imports a later stage of the pipeline:\n" + "\n".join(bad)


@pytest.mark.parametrize("name", FOUNDATIONS)
def test_foundations_import_no_stage(name):
    path = PKG / name / "__init__.py" if (PKG / name).is_dir() else PKG / f"{name}.py"
    stages = {n for _, n in _wncs_imports(path) if _layer(n) in ("design", "firmware", "sim", "tools", "commands")}
    assert not stages, f"wncs.{name} imports {sorted(stages)}"


def _module_graph() -> dict[str, set[str]]:
    """wncs module -> the wncs modules it imports (deferred imports included)."""
    mods = {".".join(("wncs", *p.relative_to(PKG).with_suffix("").parts)).removesuffix(".__init__"): p
            for p in PKG.rglob("*.py")}
    graph = {}
    for name, path in mods.items():
        deps = set()
        for _, dotted in _wncs_imports(path):
            while dotted and dotted not in mods:
                dotted = dotted.rpartition(".")[0]
            if dotted and dotted != name:
                deps.add(dotted)
        graph[name] = deps
    return graph


def test_the_import_graph_has_no_circle():
    graph, state, cycles = _module_graph(), {}, []

    def visit(m, stack):
        state[m] = 1
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                cycles.append(" -> ".join(stack[stack.index(d):] + [d]))
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import circles:\n" + "\n".join(cycles)


def test_no_module_imports_another_modules_private_names():
    bad = []
    for path in sorted(PKG.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("wncs"):
                bad += [f"{path.relative_to(PKG)}:{node.lineno}: {node.module}.{a.name}" for a in node.names
                        if a.name.startswith("_") and not a.name.startswith("__")]
    assert not bad, "private names imported across modules:\n" + "\n".join(bad)
