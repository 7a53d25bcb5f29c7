"""`hcsf` starts fast because each command imports only what it uses (timings: tests/bench/bench_cli.py)."""

from __future__ import annotations

import os
import subprocess
import sys

HEAVY = {"torch", "numba", "scipy.stats", "pandas", "plotly"}


def test_importing_the_cli_loads_no_heavy_library(modules_after):
    loaded = modules_after("import hcsf.cli")
    assert "hcsf.cli" in loaded
    assert not HEAVY & loaded
    # Nor the database layer, the protocol's models or Alembic: `hcsf --help` needs none.
    assert not {"sqlalchemy", "pydantic", "alembic", "numpy", "hcsf.protocol"} & loaded


def test_help_loads_only_the_command_line_framework(modules_after):
    loaded = modules_after("from hcsf.cli import main\nassert main(['--help']) == 0")
    assert not {"sqlalchemy", "pydantic", "alembic", "numpy"} & loaded


def test_registering_and_assigning_load_neither_alembic_nor_the_analysis(modules_after, tmp_path):
    env = {"HCSF_DATABASE_URL": f"sqlite:///{tmp_path / 'study.sqlite'}", "HCSF_OPERATOR": "t"}
    modules_after("from hcsf.cli import main\nassert main(['db', 'upgrade']) == 0", env)
    for command in (["participant", "add", "P001", "--skill", "2"], ["assign", "P001"]):
        loaded = modules_after(f"from hcsf.cli import main\nassert main({command!r}) == 0", env)
        assert {"sqlalchemy", "hcsf.protocol"} <= loaded  # it did the work
        assert (
            not (HEAVY | {"alembic", "scipy", "numpy", "pyarrow", "hcsf_analysis", "hcsf.sim"})
            & loaded
        )


def test_analyze_help_loads_none_of_the_analysis(modules_after):
    loaded = modules_after("from hcsf.cli import main\nassert main(['analyze', '--help']) == 0")
    assert not (HEAVY | {"numpy", "scipy", "sqlalchemy", "hcsf_analysis"}) & loaded


def test_a_commands_help_loads_neither_pydantic_nor_the_settings(modules_after):
    # click processes the groups' options and runs the global options' callback before a
    # command's --help: the options pass on their text without typer's pydantic parsers, and
    # the settings are read only when a command first uses them, which --help never does.
    env = {"HCSF_DATABASE_URL": "sqlite:///unused.sqlite", "HCSF_OPERATOR": "t"}  # values given
    for argv in (["analyze", "--help"], ["participant", "add", "--help"], ["assign", "--help"]):
        loaded = modules_after(f"from hcsf.cli import main\nassert main({argv!r}) == 0", env)
        assert not {"pydantic", "pydantic_settings", "hcsf.settings", "hcsf.context"} & loaded


def test_analyze_refuses_a_wrong_path_before_importing_the_analysis(modules_after, tmp_path):
    # A missing export and an --out that is not a report are refused in a fraction of a second.
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "mine.txt").write_text("keep")
    (tmp_path / "export").mkdir()
    (tmp_path / "export" / "study.json").write_text("{}")
    for export, out in (("missing", "report"), ("export", "notes")):
        argv = ["analyze", str(tmp_path / export), "--out", str(tmp_path / out)]
        loaded = modules_after(f"from hcsf.cli import main\nassert main({argv!r}) == 2")
        assert "hcsf_analysis.export_folder" in loaded  # it did check
        assert not (HEAVY | {"numpy", "scipy", "pyarrow"}) & loaded
    assert (tmp_path / "notes" / "mine.txt").read_text() == "keep"


def test_the_console_script_exits_with_the_commands_code_and_all_its_output(tmp_path):
    # `hcsf` runs hcsf.cli:entry, which skips the interpreter's final garbage collection;
    # everything the command printed still arrives, and the exit code is the command's.
    env = {"HCSF_DATABASE_URL": f"sqlite:///{tmp_path / 'study.sqlite'}", "HCSF_OPERATOR": "t"}
    run = [
        sys.executable,
        "-c",
        "import sys; from hcsf.cli import entry; sys.argv[0] = 'hcsf'; entry()",
    ]

    def hcsf(*argv: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [*run, *argv], capture_output=True, text=True, env={**os.environ, **env}
        )

    missing = hcsf("participant", "list")
    assert missing.returncode == 2 and "hcsf db upgrade" in missing.stderr
    assert hcsf("db", "upgrade").returncode == 0
    added = hcsf("participant", "add", "P001", "--skill", "2")
    assert added.returncode == 0 and added.stdout.startswith("registered P001 (skill 2)")
    listed = hcsf("participant", "list")
    assert listed.returncode == 0 and listed.stdout.rstrip().endswith("1 participants")
