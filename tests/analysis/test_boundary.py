"""The two packages meet only at the export format and at the composition root.

``hcsf_analysis`` reads the export format: it imports nothing from the platform. The platform
(``hcsf``) never imports the analysis package, with one exception: ``hcsf/cli/``, the
composition root, which wires the analysis into commands (``hcsf analyze``, the metrics
``hcsf evaluate-filters`` hands to ``hcsf.study.filter_eval``). Lazy imports inside functions
count too: every ``import`` node of every module is checked.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ANALYSIS = ROOT / "analysis" / "hcsf_analysis"
PLATFORM = ROOT / "platform" / "hcsf"
COMPOSITION_ROOT = PLATFORM / "cli"


def _imports(path: Path) -> list[str]:
    """Every module name an ``import`` or ``from ... import`` in `path` names."""
    names: list[str] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return names


def _offenders(package: Path, forbidden: str, allowed: Path | None = None) -> list[str]:
    """Every import of ``forbidden`` in ``package``, but in the folder ``allowed``."""
    return [
        f"{path.relative_to(package)}: {name}"
        for path in sorted(package.rglob("*.py"))
        if allowed is None or allowed not in path.parents
        for name in _imports(path)
        if name.split(".")[0] == forbidden
    ]


def test_the_analysis_never_imports_the_platform() -> None:
    assert len(list(ANALYSIS.rglob("*.py"))) >= 10
    assert _offenders(ANALYSIS, "hcsf") == []


def test_the_platform_never_imports_the_analysis_but_at_its_composition_root() -> None:
    assert len(list(PLATFORM.rglob("*.py"))) >= 40
    assert _offenders(PLATFORM, "hcsf_analysis", allowed=COMPOSITION_ROOT) == []
    assert _offenders(PLATFORM, "hcsf_analysis") != []  # the composition root does import it


def test_the_check_sees_a_lazy_import(tmp_path: Path) -> None:
    module = tmp_path / "pkg" / "sub" / "mod.py"
    module.parent.mkdir(parents=True)
    module.write_text("def f():\n    from hcsf_analysis.metrics import step_measures\n")
    assert _offenders(tmp_path / "pkg", "hcsf_analysis") == ["sub/mod.py: hcsf_analysis.metrics"]
