"""docs/architecture.md is the map of the rooms, kept true: every room has a row, every import
obeys it, and no module imports itself back through others (no circle, inside a room too)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PLATFORM = ROOT / "platform"
MAPPED = {"migrations": "hcsf.store.migrations"}
"""Top-level folders the build carries into the package (setup.py): their modules are checked
under the names they have in the wheel."""
DOC = ROOT / "docs" / "architecture.md"
FLOOR = ("hcsf.errors", "hcsf.files", "hcsf.settings")


def _rules() -> dict[str, set[str] | None]:
    """room → the rooms it may import (None: every room, as the composition root)."""
    rules: dict[str, set[str] | None] = {}
    for line in DOC.read_text(encoding="utf-8").splitlines():
        match = re.fullmatch(r"\| `(hcsf[\w.]*)` \| (.*) \|", line.strip())
        if not match:
            continue
        room, allowed = match.groups()
        if allowed.startswith("every room"):
            rules[room] = None
            continue
        names = set(re.findall(r"`([\w.]+)`", allowed))
        if "floor" in allowed:
            names.update(FLOOR)
        rules[room] = names
    return rules


def _module_name(path: Path) -> str:
    for folder, package in MAPPED.items():
        if path.is_relative_to(ROOT / folder):
            rest = path.relative_to(ROOT / folder).with_suffix("").parts
            parts = (*package.split("."), *rest)
            break
    else:
        parts = path.relative_to(PLATFORM).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    """Every module of `hcsf` by its dotted name: platform/hcsf and the mapped folders."""
    paths = [*(PLATFORM / "hcsf").rglob("*.py")]
    for folder in MAPPED:
        paths += (ROOT / folder).rglob("*.py")
    return {_module_name(p): p for p in sorted(paths)}


def _room(module: str, rooms: set[str]) -> str | None:
    """The most specific room holding `module` (None: the package marker `hcsf` itself)."""
    holding = [r for r in rooms if module == r or module.startswith(r + ".")]
    return max(holding, key=len) if holding else None


def _hcsf_imports(path: Path) -> list[str]:
    names: list[str] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return [n for n in names if n.split(".")[0] in ("hcsf", "hcsf_analysis")]


def _imported_modules(path: Path, modules: dict[str, Path]) -> set[str]:
    """The `hcsf` modules a file imports, lazy imports inside functions included: `from a.b
    import c` names module a.b.c where that is a module, else a.b (its nearest module)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            while name and name not in modules:
                name = name.rpartition(".")[0]
            if name:
                found.add(name)
    return found


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every group of modules that import one another round (Tarjan's strongly connected
    components of more than one module, or a module importing itself), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for nxt in graph.get(node, ()):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            group = []
            while True:
                top = stack.pop()
                group.append(top)
                if top == node:
                    break
            if len(group) > 1 or node in graph.get(node, ()):
                circles.append(sorted(group))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return circles


def test_every_subpackage_and_top_level_module_has_a_row() -> None:
    rooms = set(_rules())
    present = {_module_name(p.parent / "__init__.py") for p in PLATFORM.glob("hcsf/*/__init__.py")}
    present |= {
        _module_name(p.parent / "__init__.py") for p in PLATFORM.glob("hcsf/*/*/__init__.py")
    }
    present |= {_module_name(p) for p in PLATFORM.glob("hcsf/*.py") if p.name != "__init__.py"}
    assert {"hcsf.sim", "hcsf.safety", "hcsf.store", "hcsf.study", "hcsf.cli"} <= present
    assert sorted(present - rooms) == []
    text = DOC.read_text(encoding="utf-8")
    headed = {
        n
        for bold in re.findall(r"^\*\*(.+?)\*\*", text, re.M)
        for n in re.findall(r"`([\w.]+)`", bold)
    }
    assert sorted(present - headed) == [], "a room without its paragraph"


def test_every_import_obeys_the_map() -> None:
    rules = _rules()
    rooms = set(rules)
    offenders = []
    for path in _modules().values():
        own = _room(_module_name(path), rooms)
        if own is None:  # hcsf/__init__.py: the version only
            assert _hcsf_imports(path) == []
            continue
        allowed = rules[own]
        for name in _hcsf_imports(path):
            if allowed is None:
                continue
            target = _room(name, rooms) if name != "hcsf" else "hcsf"
            if target != own and target not in allowed:
                offenders.append(
                    f"{path.relative_to(PLATFORM)}: {name} ({own} may not import {target})"
                )
    assert offenders == []


def test_the_map_refuses_an_upward_arrow() -> None:
    """The check bites: the store importing the study, or safety importing training, is refused."""
    rules = _rules()
    rooms = set(rules)
    assert _room("hcsf.study.schedule", rooms) not in rules["hcsf.store"]  # type: ignore[operator]
    assert _room("hcsf.safety.training.sac", rooms) not in rules["hcsf.safety"]  # type: ignore[operator]
    assert _room("hcsf.safety.loading", rooms) == "hcsf.safety"
    assert rules["hcsf.cli"] is None and "hcsf_analysis" not in rules["hcsf.study"]  # type: ignore[operator]
    # the use cases sit above the store and the study, below the web app and the CLI
    assert {"hcsf.store", "hcsf.study"} <= rules["hcsf.services"]  # type: ignore[operator]
    assert not {"hcsf.web", "hcsf.cli", "hcsf_analysis"} & rules["hcsf.services"]  # type: ignore[operator]
    assert "hcsf.services" in rules["hcsf.web"]  # type: ignore[operator]
    assert "hcsf.services" not in rules["hcsf.study"] | rules["hcsf.store"]  # type: ignore[operator]


def test_no_module_imports_itself_back_through_others() -> None:
    """No circle of imports anywhere in `hcsf`, inside a room too, lazy imports included: a
    circle hidden by an import inside a function still ties the modules into one."""
    modules = _modules()
    graph = {name: _imported_modules(path, modules) - {name} for name, path in modules.items()}
    assert _circles(graph) == []


def test_the_circle_check_bites(tmp_path: Path) -> None:
    """Two modules importing each other (one lazily), and a longer round, are found."""
    graph = {"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"e"}, "e": {"c"}, "f": {"a"}}
    assert _circles(graph) == [["a", "b"], ["c", "d", "e"]]
    lazy = "def f():\n    from hcsf.store import session_models\n"
    modules = {"hcsf.store.models": Path(), "hcsf.store.session_models": Path()}
    probe = tmp_path / "probe.py"
    probe.write_text(lazy, encoding="utf-8")
    assert _imported_modules(probe, modules) == {"hcsf.store.session_models"}
