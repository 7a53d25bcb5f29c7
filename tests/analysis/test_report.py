"""The whole report from export folders: complete, partial and empty ones."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest

from hcsf_analysis.hypotheses import CLAIMS
from hcsf_analysis.labels import FILTER_METRICS, LIKERT_METRICS
from hcsf_analysis.load import load_export
from hcsf_analysis.procedure import RECORD_KEYS, ProcedureConfig
from hcsf_analysis.report import ReportConfig, analyze, build_report
from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study, write_export

pytestmark = pytest.mark.filterwarnings("ignore")

SMALL = {"hcsf": 8, "lrsf": 8, "unassisted": 7}
CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="module")
def export(tmp_path_factory: pytest.TempPathFactory) -> Path:
    study = synthetic_study(
        SyntheticConfig(sizes=SMALL, minutes=(1.0, 2.0, 1.0), lap_m=200.0, seed=3)
    )
    return write_export(study, tmp_path_factory.mktemp("export"))


# A lab's own names for the questionnaire's metrics (questionnaire.toml's [[metrics]] label).
PROTOCOL_LABELS = {
    "robustness": "Feeling safe",
    "agency": "Sense of control",
    "comfort": "Smooth ride",
    "satisfaction": "Happy with the race",
    "trustworthiness": "Trust in the assistant",
    "predictability": "Foreseeable assistant",
    "interpretability": "Understandable assistant",
    "competence": "Capable assistant",
}


def _relabelled(export: Path, folder: Path, labels: dict[str, str]) -> Path:
    """A copy of ``export`` whose study.json's questionnaire labels the metrics ``labels``."""
    shutil.copytree(export, folder)
    study = json.loads((folder / "study.json").read_text(encoding="utf-8"))
    for metric in study["protocol"]["questionnaire"]["metrics"]:
        metric["label"] = labels[metric["id"]]
    (folder / "study.json").write_text(json.dumps(study), encoding="utf-8")
    return folder


def _words(html: str) -> str:
    """What a reader of index.html sees, less the paper's hypotheses (its own words)."""
    text = re.sub(r"<[^>]+>", " ", html)
    for claim in CLAIMS:
        text = text.replace(claim.text.removeprefix("HCSF "), "")
    return text


def _links(index: Path) -> list[str]:
    return re.findall(r"(?:href|src)='([^']+)'", index.read_text(encoding="utf-8"))


@pytest.mark.slow  # a whole report
def test_full_report_without_static_images(export: Path, tmp_path: Path) -> None:
    result = analyze(export, tmp_path / "r", ReportConfig(static=False, progress=False))
    stats = json.loads((tmp_path / "r" / "stats.json").read_text())["records"]
    assert len(stats) == len(result.records) > 50
    assert all(set(RECORD_KEYS) <= set(r) for r in stats)
    assert {r["test"] for r in stats} >= {"mixed_anova", "anova", "cronbach_alpha"}
    assert {r["ss_type"] for r in stats if r["test"] == "mixed_anova"} == {3}
    expected = {
        "out_of_track_per_min",
        "collisions_per_min_near_opponent",
        "failures_per_min",
        "likert_robustness",
        "likert_agency",
        "likert_comfort",
        "likert_satisfaction",
        "filter_specific",
        "im_histogram",
        "im_ecdf",
        "id_ecdf",
        "jerk_ecdf",
        "im_box",
        "id_box",
        "jerk_box",
        "final_lap_time",
    }
    assert expected <= set(result.figures)
    for link in _links(tmp_path / "r" / "index.html"):
        assert (tmp_path / "r" / link).is_file(), link
    # One plotly.js beside the figures, loaded by every figure (no copy per figure, no CDN).
    figures = tmp_path / "r" / "figures"
    assert (figures / "plotly.min.js").stat().st_size > 1_000_000
    for name in result.figures:
        html = (figures / f"{name}.html").read_text()
        assert '<script charset="utf-8" src="plotly.min.js"></script>' in html, name
        assert '<script src="http' not in html and len(html) < 500_000, name
    tables = tmp_path / "r" / "tables"
    for name in (
        "group_sizes.csv",
        "group_sizes_display.tex",
        "cronbach_alpha.csv",
        "cronbach_alpha_display.tex",
        "results.csv",
        "results_agency.tex",
        "session_metrics.csv",
        "likert_scores.csv",
    ):
        assert (tables / name).is_file(), name
    assert "\\begin{tabular}" in (tables / "cronbach_alpha_display.tex").read_text()
    assert set(result.hypotheses) == {"H1", "H2"}
    index = (tmp_path / "r" / "index.html").read_text()
    assert "H1 (HCSF against no filter) is" in index and "Type III" in index
    assert "HCSF: 8, LRSF: 8, None: 7" in index  # labels from the protocol, not codes
    assert "Agency: Likert score per group" in index  # the questionnaire's label of agency
    assert not re.search(r"\blikert_change\b|Likert: agency|>likert_agency<", index)
    assert not re.search(r"p = [0-9.]+e-|p = 0\*", index)  # "p < .001", never 6.88e-15
    assert any("ablation.csv" in n for n in result.notes)
    # Verdicts: every piece beside its claim with the test that carried it (issue 29).
    body = json.loads((tmp_path / "r" / "stats.json").read_text())
    assert body["metric_table"]["source"] == "study.json"
    assert body["metric_table"]["metrics"]["im_mean"]["filters"] == ["hcsf", "lrsf"]
    assert [v["claim"] for v in body["verdicts"]] == [c.text for c in CLAIMS]
    assert "Pieces of evidence and the test that carried each" in index
    assert "TOST ±0.5 points" in index and "Holm p" in index
    assert {r["family"] for r in stats if r["test"] in ("difference", "tost")} == {"H1", "H2"}
    im = [r for r in stats if r["measure"] == "im_mean" and r["test"] in ("anova", "tukey")]
    assert im and all(r["groups"] == ["hcsf", "lrsf"] for r in im)
    import pandas as pd

    results = pd.read_csv(tables / "results.csv", keep_default_na=False)
    assert {"family", "p_holm", "np2", "d", "d_ci_low", "d_ci_high", "margin"} <= set(results)
    tukey = results[results["test"] == "tukey"]
    assert (tukey["d"] != "").all() and (tukey["d_ci_low"] != "").all()
    alpha = pd.read_csv(tables / "cronbach_alpha.csv", keep_default_na=False)
    agency = alpha[alpha["metric"] == "agency"]
    assert agency["session"].tolist() == ["1", "2", "3", "pooled"]
    assert agency["ci_method"].iloc[-1].startswith("participant-clustered percentile bootstrap")


@pytest.mark.slow  # a whole report
def test_type2_on_request_is_recorded(export: Path, tmp_path: Path) -> None:
    from hcsf_analysis.procedure import ProcedureConfig

    cfg = ReportConfig(static=False, progress=False, procedure=ProcedureConfig(ss_type=2))
    result = analyze(export, tmp_path / "r", cfg)
    assert {r["ss_type"] for r in result.records if r["test"] == "mixed_anova"} == {2}


def test_partial_export_is_skipped_with_notes(export: Path, tmp_path: Path) -> None:
    part = tmp_path / "part"
    part.mkdir()
    for name in ("participants.csv", "sessions.csv", "events.csv"):
        (part / name).write_bytes((export / name).read_bytes())
    result = analyze(part, tmp_path / "r", ReportConfig(static=False, progress=False))
    # Each missing file is one note saying what it cost; the untested measures one per reason.
    missing = [n.split(" is missing")[0] for n in result.notes if " is missing" in n]
    assert missing == ["study.json", "steps.parquet", "responses.csv"]
    assert (
        "responses.csv is missing: Likert figures skipped; Cronbach's alpha table skipped."
        in result.notes
    )
    assert not [n for n in result.notes if n.startswith(("No steps", "No Likert"))]
    untested = [n for n in result.notes if "not tested" in n.lower()]
    assert [n.split(":")[0] for n in untested] == [
        "Not tested (no data)",
        "Not tested (no responses)",
    ]
    assert len(result.notes) == len(set(result.notes))
    assert "failures_per_min" in result.figures and "im_box" not in result.figures
    assert "likert_agency" not in result.figures
    assert "not" in " ".join(result.hypotheses.values())  # some claims not testable


def test_an_export_with_nothing_to_analyse_writes_no_report(tmp_path: Path) -> None:
    from hcsf_analysis.report import NothingToAnalyse

    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "participants.csv").write_text("participant,group,skill\n")
    with pytest.raises(NothingToAnalyse, match="nothing to analyse"):
        build_report(
            load_export(tmp_path / "e"), tmp_path / "r", ReportConfig(static=False, progress=False)
        )
    assert not (tmp_path / "r").exists()


def test_the_over_reliance_tests_reach_stats_json_and_index(export: Path, tmp_path: Path) -> None:
    result = analyze(export, tmp_path / "r", ReportConfig(static=False, progress=False))
    reliance = [r for r in result.records if r["metric"] == "over_reliance"]
    measures = {r["measure"] for r in reliance}
    assert {"final_lap_time", "failures_per_min", "final_lap_time_change"} <= measures
    assert all(r["sessions"] == [1, 3] for r in reliance)
    assert {r["effect"] for r in reliance if r["test"] == "mixed_anova"} >= {"interaction"}
    assert "Over-reliance" in (tmp_path / "r" / "index.html").read_text(encoding="utf-8")
    assert (tmp_path / "r" / "tables" / "results_over_reliance.tex").is_file()


@pytest.mark.slow
def test_static_png_and_svg_through_chromium(export: Path, tmp_path: Path) -> None:
    assert CHROMIUM.exists(), "Debian's chromium is needed (make system-deps installs it)"
    result = analyze(export, tmp_path / "r", ReportConfig(static=True, progress=False))
    figures = tmp_path / "r" / "figures"
    assert not [n for n in result.notes if "Static images skipped" in n]
    for name in result.figures:
        assert (figures / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert b"<svg" in (figures / f"{name}.svg").read_bytes()[:2000]
    assert "figures/im_box.png" in _links(tmp_path / "r" / "index.html")


def test_gamma_ablation_figures_when_ablation_csv_is_present(export: Path, tmp_path: Path) -> None:
    folder = tmp_path / "with_ablation"
    folder.mkdir()
    for name in ("participants.csv", "sessions.csv", "responses.csv"):
        (folder / name).write_bytes((export / name).read_bytes())
    rows = ["gamma,im_mean,id_mean,jerk_mean"]
    rows += [
        f"{g / 10:.1f},{0.05 + g * 0.02:.3f},{0.2 - g * 0.015:.3f},{9 - g * 0.5:.2f}"
        for g in range(10)
    ]
    (folder / "ablation.csv").write_text("\n".join(rows) + "\n")
    result = analyze(folder, tmp_path / "r", ReportConfig(static=False, progress=False))
    assert {"gamma_metrics", "gamma_combined"} <= set(result.figures)
    assert not any("ablation" in n for n in result.notes)


def test_bad_ablation_file_is_rejected(tmp_path: Path) -> None:
    from hcsf_analysis.load import ExportError

    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "ablation.csv").write_text("gamma,im_mean,id_mean,jerk_mean\n1.5,0.1,0.1,1\n")
    with pytest.raises(ExportError, match=r"ablation\.csv: column 'gamma', line 2: above"):
        load_export(tmp_path / "e")


PDFLATEX = Path("/usr/bin/pdflatex")


def test_every_latex_table_compiles_in_a_minimal_document(export: Path, tmp_path: Path) -> None:
    """Each .tex table inside \\documentclass{article} + booktabs, through pdflatex.

    Needs Debian's TeX (apt-get install texlive-latex-base texlive-latex-recommended).
    """
    import subprocess

    if not PDFLATEX.exists():
        pytest.skip(f"no {PDFLATEX}: apt-get install texlive-latex-base texlive-latex-recommended")
    analyze(export, tmp_path / "r", ReportConfig(static=False, progress=False))
    tables = sorted((tmp_path / "r" / "tables").glob("*.tex"))
    assert len(tables) > 5
    body = "\n".join(f"\\input{{{t.as_posix()}}}\n\\clearpage" for t in tables)
    doc = tmp_path / "doc.tex"
    doc.write_text(
        "\\documentclass{article}\n\\usepackage[utf8]{inputenc}\n\\usepackage{booktabs}\n"
        "\\usepackage[landscape,margin=1cm]{geometry}\n"
        f"\\begin{{document}}\n{body}\n\\end{{document}}\n",
        encoding="utf-8",
    )
    run = subprocess.run(
        [str(PDFLATEX), "-interaction=nonstopmode", "-halt-on-error", doc.name],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stdout[-3000:]
    assert (tmp_path / "doc.pdf").stat().st_size > 1000
    for t in tables:  # paper-ready: no internal names or blank headers
        text = t.read_text(encoding="utf-8")
        assert "mixed\\_anova" not in text and "np2" not in text and "\\textbf{}" not in text, t


@pytest.mark.slow  # a whole report
def test_the_report_names_the_metrics_by_the_protocols_labels(export: Path, tmp_path: Path) -> None:
    relabelled = _relabelled(export, tmp_path / "export", PROTOCOL_LABELS)
    analyze(relabelled, tmp_path / "r", ReportConfig(static=False, progress=False))
    report = tmp_path / "r"
    words = _words((report / "index.html").read_text(encoding="utf-8"))
    assert "Sense of control: Likert score per group" in words  # a figure, by its title
    assert "Sense of control: the tests" in words  # results_agency.tex, in words
    for metric in LIKERT_METRICS:  # no id where a label was given
        assert not re.search(rf"\b{metric}\b", words), metric
    figures = report / "figures"
    assert (
        "Sense of control: Likert score per group" in (figures / "likert_agency.html").read_text()
    )
    panels = (figures / "filter_specific.html").read_text()
    assert all(PROTOCOL_LABELS[m] in panels for m in FILTER_METRICS)
    tables = report / "tables"
    agency = (tables / "results_agency.tex").read_text()
    assert r"\caption{Sense of control: mixed ANOVA" in agency
    assert "Sense of control score (change)" in agency
    cronbach = (tables / "cronbach_alpha_display.tex").read_text()
    assert all(label in cronbach for label in PROTOCOL_LABELS.values())
    for tex in tables.glob("*.tex"):
        body = re.sub(r"\\label\{[^}]*\}", "", tex.read_text())
        assert not re.search(rf"\b({'|'.join(LIKERT_METRICS)})\b", body), tex.name
    # stats.json keeps the ids in its records and says what each is called.
    stats = json.loads((report / "stats.json").read_text())
    assert stats["labels"]["metrics"]["agency"] == "Sense of control"
    assert stats["labels"]["metrics"]["over_reliance"] == "Over-reliance"
    assert stats["labels"]["conditions"] == {"hcsf": "HCSF", "lrsf": "LRSF", "unassisted": "None"}
    assert "agency" in {r["metric"] for r in stats["records"]}


@pytest.mark.slow  # a whole report
def test_an_export_made_before_the_analysis_section_uses_the_defaults_and_says_so(
    tmp_path: Path,
) -> None:
    from hcsf_analysis.metric_table import NO_SECTION

    cfg = SyntheticConfig(sizes=SMALL, steps=False, analysis=None, seed=3)
    data = synthetic_study(cfg).to_study_data()
    assert "analysis" not in data.study["protocol"]
    result = build_report(data, tmp_path / "r", ReportConfig(static=False, progress=False))
    assert NO_SECTION in result.notes
    body = json.loads((tmp_path / "r" / "stats.json").read_text())
    assert body["metric_table"]["source"] == "defaults (study.json states none)"
    assert body["metric_table"]["count_equivalent_ratio"] == 1.25
    assert body["metric_table"]["metrics"]["agency"]["margin"] == 0.5
    index = (tmp_path / "r" / "index.html").read_text()
    assert "no analysis section" in index
    assert all(v["verdict"] != "supported" or v["kind"] == "improves" or
               all(p.get("test") in ("tost", "difference") for p in v["pieces"])
               for v in body["verdicts"])  # fmt: skip


@pytest.mark.slow  # a whole report
def test_the_incident_counts_are_modelled_beside_the_anova(export: Path, tmp_path: Path) -> None:
    analyze(export, tmp_path / "r", ReportConfig(static=False, progress=False))
    stats = json.loads((tmp_path / "r" / "stats.json").read_text(encoding="utf-8"))
    counts = [r for r in stats["records"] if r["test"] == "gee_poisson"]
    measures = {(r["metric"], r["measure"]) for r in counts}
    assert {("robustness", "failures_per_min"), ("over_reliance", "failures_per_min")} <= measures
    for r in counts:
        assert r["model"].startswith("GEE, Poisson family") and r["effect"] == "interaction"
        assert r["note"] or (r["chi2"] >= 0 and 0 <= r["p"] <= 1 and r["dispersion"] > 0)
    assert stats["provenance"]["options"]["count_models"] is True
    results = pd.read_csv(tmp_path / "r" / "tables" / "results.csv")
    rows = results[results["test"] == "gee_poisson"]
    assert len(rows) == len(counts) and {"chi2", "dispersion"} <= set(results.columns)
    index = (tmp_path / "r" / "index.html").read_text(encoding="utf-8")
    assert "Incidents as counts" in index and "Dispersion" in index
    off = ReportConfig(static=False, progress=False, procedure=ProcedureConfig(count_models=False))
    result = analyze(export, tmp_path / "r2", off)
    assert not [r for r in result.records if r["test"].startswith("gee_")]


def test_a_report_without_skill_data_notes_the_skipped_group_table(tmp_path: Path) -> None:
    data = synthetic_study(SyntheticConfig(sizes=SMALL, minutes=(1.0, 2.0, 1.0), steps=False,
                                           seed=3)).to_study_data()  # fmt: skip
    data.participants["skill"] = pd.NA
    result = build_report(data, tmp_path / "r", ReportConfig(static=False, progress=False))
    assert "No participant skill data: group-size and skill table skipped." in result.notes
    assert not (tmp_path / "r" / "tables" / "group_sizes.csv").exists()


def test_static_images_without_a_chromium_are_skipped_with_a_note(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No BROWSER_PATH, no chromium on PATH, none at the Debian path: one note saying where
    it looked and what to set, and no image."""
    import plotly.graph_objects as go

    from hcsf_analysis import report

    monkeypatch.delenv("BROWSER_PATH", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setattr(report, "CHROMIUM", str(tmp_path / "no-chromium"))
    notes: list[str] = []
    written = report.write_static({"f": go.Figure()}, tmp_path, notes)
    assert written == [] and not list(tmp_path.glob("f.*"))
    assert notes == [
        f"Static images skipped: no Chromium at {tmp_path / 'no-chromium'} (set BROWSER_PATH)."
    ]
