"""`hcsf analyze EXPORT_DIR --out REPORT_DIR` (or `--from-db`) through the real entry point."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcsf.cli import main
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
