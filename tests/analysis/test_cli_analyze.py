"""`hcsf analyze EXPORT_DIR --out REPORT_DIR` (or `--from-db`) through the real entry point."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hcsf.cli import main
from hcsf_analysis.provenance import export_hash
from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study, write_export

pytestmark = pytest.mark.filterwarnings("ignore")


@pytest.mark.slow  # a whole report through the CLI
def test_analyze_writes_the_report(tmp_path: Path, capsys) -> None:
    cfg = SyntheticConfig(sizes={"hcsf": 5, "lrsf": 5, "unassisted": 5}, minutes=(0.5, 1, 0.5))
    export = write_export(synthetic_study(cfg), tmp_path / "export")
    code = main(
        ["analyze", str(export), "--out", str(tmp_path / "report"), "--no-static", "--quiet"]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    assert "H1:" in out and "H2:" in out
    assert (tmp_path / "report" / "index.html").is_file()
    assert (tmp_path / "report" / "stats.json").is_file()


def test_analyze_from_the_study_database(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("HCSF_DATABASE_URL", f"sqlite:///{tmp_path / 'study.sqlite'}")
    main(["db", "upgrade"])
    for i, skill in enumerate([1, 2, 3, 2, 2, 3], start=1):
        main(["participant", "add", f"P{i}", "--skill", str(skill)])
        main(["assign", f"P{i}"])
    capsys.readouterr()
    code = main(
        ["analyze", "--from-db", "--out", str(tmp_path / "report"), "--no-static", "--quiet"]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert (tmp_path / "report" / "index.html").is_file()
    origin = json.loads((tmp_path / "report" / "stats.json").read_text())["provenance"]
    database = str(tmp_path / "study.sqlite")
    assert origin["source"] == f"study database {database} (its export deleted after the analysis)"
    code = main(["analyze", "--from-db", "--out", str(tmp_path / "kept-report"), "--no-static",
                 "--quiet", "--keep-export", str(tmp_path / "kept")])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    origin = json.loads((tmp_path / "kept-report" / "stats.json").read_text())["provenance"]
    assert origin["source"] == f"study database {database}"
    assert origin["export"] == str((tmp_path / "kept").resolve())
    assert (tmp_path / "kept" / "participants.csv").is_file()
    assert origin["export_hash"] == export_hash(tmp_path / "kept")
    index = (tmp_path / "kept-report" / "index.html").read_text()
    assert str(tmp_path / "kept") in index and database in index


def test_keep_export_without_from_db_is_one_line_and_exit_2(tmp_path: Path, capsys) -> None:
    (tmp_path / "e").mkdir()
    code = main(["analyze", str(tmp_path / "e"), "--out", str(tmp_path / "r"), "--quiet",
                 "--keep-export", str(tmp_path / "k")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "--keep-export goes with --from-db" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--ss-type", "1"], "--ss-type must be 2 or 3"),
        ([], "participants.csv: column 'group', line 2"),
    ],
)
def test_bad_export_or_option_is_one_line_and_exit_2(tmp_path: Path, capsys, args, message) -> None:
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "participants.csv").write_text("participant,group,skill\nP1,None,2\n")
    code = main(["analyze", str(tmp_path / "e"), "--out", str(tmp_path / "r"), "--quiet", *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_unwritable_report_folder_is_one_line_and_exit_2(tmp_path: Path, capsys) -> None:
    (tmp_path / "e").mkdir()
    (tmp_path / "blocker").write_text("a file where the report folder should go")
    code = main(["analyze", str(tmp_path / "e"), "--out", str(tmp_path / "blocker"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "blocker" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        ("missing", "nowhere: does not exist"),
        ("empty", "an empty export"),
        ("header only", "nothing to analyse"),
    ],
)
def test_nothing_to_analyse_is_one_line_and_exit_2(tmp_path: Path, capsys, setup, message) -> None:
    export = tmp_path / ("nowhere" if setup == "missing" else "e")
    if setup != "missing":
        export.mkdir()
    if setup == "header only":
        (export / "participants.csv").write_text("participant,group,skill\n")
    code = main(["analyze", str(export), "--out", str(tmp_path / "r"), "--quiet", "--no-static"])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "r").exists()


def test_a_folder_that_is_no_report_is_refused_exit_2(tmp_path: Path, capsys) -> None:
    cfg = SyntheticConfig(sizes={"hcsf": 3, "lrsf": 3, "unassisted": 3}, minutes=(0.5, 1, 0.5))
    export = write_export(synthetic_study(cfg), tmp_path / "export")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "paper.tex").write_text("keep me")
    for out, message in ((tmp_path / "docs", "not an earlier report"),
                         (export, "may not be the export folder")):  # fmt: skip
        code = main(["analyze", str(export), "--out", str(out), "--no-static", "--quiet"])
        err = capsys.readouterr().err
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert (tmp_path / "docs" / "paper.tex").read_text() == "keep me"


def test_no_progress_bar_into_a_redirected_stderr(tmp_path: Path, capsys) -> None:
    cfg = SyntheticConfig(sizes={"hcsf": 3, "lrsf": 3, "unassisted": 3}, minutes=(0.5, 1, 0.5))
    export = write_export(synthetic_study(cfg), tmp_path / "export")
    code = main(["analyze", str(export), "--out", str(tmp_path / "r"), "--no-static"])
    err = capsys.readouterr().err
    assert code == 0 and "\r" not in err and "analysis" not in err, err
