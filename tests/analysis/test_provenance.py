"""Every report says which export, which software, which options and when."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from hcsf_analysis import __version__
from hcsf_analysis.provenance import export_hash
from hcsf_analysis.report import ReportConfig, analyze

pytestmark = pytest.mark.filterwarnings("ignore")


def test_the_hash_follows_the_files_not_the_folder(tiny_export: Path, tmp_path: Path) -> None:
    copy = Path(shutil.copytree(tiny_export, tmp_path / "copy"))
    assert export_hash(copy) == export_hash(tiny_export)
    assert export_hash(copy).startswith("sha256:") and len(export_hash(copy)) == 71
    (copy / "responses.csv").write_text((copy / "responses.csv").read_text().replace(",4,", ",5,"))
    assert export_hash(copy) != export_hash(tiny_export)


def test_stats_json_and_index_carry_the_provenance(tiny_export: Path, tmp_path: Path) -> None:
    from hcsf_analysis.procedure import ProcedureConfig

    cfg = ReportConfig(
        static=False,
        progress=False,
        procedure=ProcedureConfig(ss_type=2),
        software={"hcsf": "9.9"},
    )
    analyze(tiny_export, tmp_path / "r", cfg)
    body = json.loads((tmp_path / "r" / "stats.json").read_text(encoding="utf-8"))
    origin = body["provenance"]
    assert origin["export"] == str(tiny_export.resolve())
    assert origin["export_hash"] == export_hash(tiny_export)
    assert origin["study"] == "tiny" and origin["source"] == "export folder"
    assert origin["analysed_with"] == {"hcsf_analysis": __version__, "hcsf": "9.9"}
    assert origin["options"]["ss_type"] == 2 and origin["options"]["static_images"] is False
    assert origin["analysed_at"].endswith("Z") and origin["exclusions"] == []
    assert isinstance(body["records"], list) and body["records"]
    index = (tmp_path / "r" / "index.html").read_text(encoding="utf-8")
    assert export_hash(tiny_export) in index and str(tiny_export.resolve()) in index
    assert "Type II" in index and "hcsf 9.9" in index and origin["analysed_at"] in index
