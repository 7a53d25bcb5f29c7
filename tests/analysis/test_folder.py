"""Report folders are built beside the target and swapped in whole; others are refused."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcsf_analysis.folder import MARKER, ReportFolderError, check_target
from hcsf_analysis.report import ReportConfig, analyze

from .exports import write_export

pytestmark = pytest.mark.filterwarnings("ignore")
CFG = ReportConfig(static=False, progress=False)


def test_a_rerun_leaves_none_of_the_earlier_runs_files(tiny_export: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    analyze(tiny_export, out, CFG)
    (out / "figures" / "likert_old.png").write_bytes(b"stale")
    (out / "tables" / "results_old.tex").write_text("stale")
    analyze(tiny_export, out, CFG)
    assert (out / MARKER).is_file() and (out / "stats.json").is_file()
    assert not (out / "figures" / "likert_old.png").exists()
    assert not (out / "tables" / "results_old.tex").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no leftovers


def test_a_report_written_before_the_marker_is_replaced(tiny_export: Path, tmp_path: Path) -> None:
    out = tmp_path / "old"
    out.mkdir()
    (out / "stats.json").write_text("[]")
    (out / "index.html").write_text("<html></html>")
    (out / "likert_scores.csv").write_text("stale")
    analyze(tiny_export, out, CFG)
    assert not (out / "likert_scores.csv").exists() and (out / MARKER).is_file()


def test_a_folder_that_is_no_report_is_refused_and_untouched(
    tiny_export: Path, tmp_path: Path
) -> None:
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "chapter1.tex").write_text("irreplaceable")
    with pytest.raises(ReportFolderError, match=r"thesis: a folder that is not an earlier report"):
        analyze(tiny_export, out, CFG)
    assert [p.name for p in out.iterdir()] == ["chapter1.tex"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("where", [".", "report", "nested/report"])
def test_the_export_folder_and_folders_inside_it_are_refused(tiny_export: Path, where: str) -> None:
    before = sorted(p.name for p in tiny_export.iterdir())
    with pytest.raises(ReportFolderError, match="may not be the export folder or lie inside it"):
        analyze(tiny_export, tiny_export / where, CFG)
    assert sorted(p.name for p in tiny_export.iterdir()) == before


def test_a_folder_holding_the_export_is_refused(tmp_path: Path) -> None:
    export = write_export(tmp_path / "study" / "export")
    (tmp_path / "study" / MARKER).write_text("looks like a report")
    with pytest.raises(ReportFolderError, match="holds the export"):
        analyze(export, tmp_path / "study", CFG)
    assert (export / "participants.csv").is_file()


def test_a_file_is_refused_and_a_new_or_empty_folder_accepted(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(ReportFolderError, match="exists and is not a folder"):
        check_target(tmp_path / "file", None)
    (tmp_path / "empty").mkdir()
    check_target(tmp_path / "empty", None)
    check_target(tmp_path / "new", None)


def test_a_failed_run_keeps_the_earlier_report(tiny_export: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    analyze(tiny_export, out, CFG)
    before = (out / "stats.json").read_text()
    (tiny_export / "participants.csv").write_text("participant,group,skill\nP01,nope,2\n")
    with pytest.raises(ValueError, match=r"participants\.csv"):
        analyze(tiny_export, out, CFG)
    assert (out / "stats.json").read_text() == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
