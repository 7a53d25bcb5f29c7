"""The command line in rooms: one module per command group, small, put together in `hcsf.cli.app`,
run alike by the console script, `python -m hcsf.cli` and `python -m hcsf`."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

import hcsf
from hcsf import __version__

CLI = Path(hcsf.__file__).resolve().parent / "cli"
MAX_LINES = 300


def test_every_command_module_is_a_room_of_a_few_hundred_lines():
    sizes = {p.name: len(p.read_text(encoding="utf-8").splitlines()) for p in CLI.glob("*.py")}
    assert {"app.py", "options.py", "sessions.py", "serve.py", "db.py"} <= set(sizes)
    assert {name: n for name, n in sizes.items() if n > MAX_LINES} == {}


def test_no_module_swaps_the_class_of_an_object():
    """No `obj.__class__ = ...` anywhere in the command line (typer's options stay typer's)."""
    swaps = [
        f"{p.name}:{node.lineno}"
        for p in sorted(CLI.glob("*.py"))
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
        if isinstance(node, ast.Assign)
        for target in node.targets
        if isinstance(target, ast.Attribute) and target.attr == "__class__"
    ]
    assert swaps == []


def test_help_lists_the_commands_then_the_groups_in_their_order(run_cli):
    code, out, _ = run_cli("--help")
    listed = [line.split()[0] for line in out.split("Commands:")[1].splitlines() if line.strip()]
    assert code == 0
    assert listed == [
        "version", "assign", "balance", "export", "analyze", "power", "demo", "simulate-study", "train",
        "export-monitor", "evaluate-monitor", "evaluate-filters", "serve",
        "db", "participant", "protocol", "audit", "track", "user", "session",
    ]  # fmt: skip


@pytest.mark.parametrize("module", ["hcsf", "hcsf.cli"])
def test_python_dash_m_runs_the_command_line(module: str):
    done = subprocess.run([sys.executable, "-m", module, "version"], capture_output=True,
                          text=True, env={**os.environ})  # fmt: skip
    assert (done.returncode, done.stdout.strip()) == (0, __version__)
    refused = subprocess.run([sys.executable, "-m", module, "nosuch"], capture_output=True,
                             text=True, env={**os.environ})  # fmt: skip
    assert refused.returncode == 2 and "No such command 'nosuch'" in refused.stderr
