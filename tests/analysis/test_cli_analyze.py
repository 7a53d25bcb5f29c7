"""`hcsf analyze EXPORT_DIR --out REPORT_DIR` through the Typer app."""

from __future__ import annotations

from pathlib import Path

import pytest
from hcsf.cli import app
from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study, write_export
from typer.testing import CliRunner

pytestmark = pytest.mark.filterwarnings("ignore")


def test_analyze_writes_the_report(tmp_path: Path) -> None:
    cfg = SyntheticConfig(sizes={"hcsf": 5, "lrsf": 5, "unassisted": 5}, minutes=(0.5, 1, 0.5))
    export = write_export(synthetic_study(cfg), tmp_path / "export")
    result = CliRunner().invoke(
        app, ["analyze", str(export), "--out", str(tmp_path / "report"), "--no-static", "--quiet"]
    )
    assert result.exit_code == 0, result.output
    assert "H1:" in result.output and "H2:" in result.output
    assert (tmp_path / "report" / "index.html").is_file()
    assert (tmp_path / "report" / "stats.json").is_file()


def test_bad_export_is_one_line_and_exit_2(tmp_path: Path) -> None:
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "participants.csv").write_text("participant,group,skill\nP1,None,2\n")
    result = CliRunner().invoke(app, ["analyze", str(tmp_path / "e"), "--out", str(tmp_path / "r")])
    assert result.exit_code == 2
    assert "participants.csv: column 'group', line 2" in result.output
    bad_type = CliRunner().invoke(
        app, ["analyze", str(tmp_path / "e"), "--out", str(tmp_path / "r"), "--ss-type", "1"]
    )
    assert bad_type.exit_code == 2


def test_unwritable_report_folder_is_one_line_and_exit_2(tmp_path: Path) -> None:
    (tmp_path / "e").mkdir()
    (tmp_path / "blocker").write_text("a file where the report folder should go")
    result = CliRunner().invoke(
        app, ["analyze", str(tmp_path / "e"), "--out", str(tmp_path / "blocker"), "--quiet"]
    )
    assert result.exit_code == 2
    assert "blocker" in result.output
