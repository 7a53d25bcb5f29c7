"""`export_study` writes exactly the documented format, and never over an earlier export."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

from hcsf.store.db import transaction
from hcsf.store.export import ExportError, export_study
from hcsf.store.models import AuditLog
from hcsf.store.participants import add_participant, get_participant
from hcsf.store.session_models import Event, QuestionnaireResponse, SessionRun
from hcsf.store.steps import StepWriter
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import assign, override
from tests.store.helpers import step_row

DOC = Path(__file__).resolve().parents[2] / "docs" / "data-format.md"
FILES = ("participants.csv", "sessions.csv", "steps.parquet", "events.csv", "responses.csv")


def documented_columns() -> dict[str, list[str]]:
    """The column names of each file's table in docs/data-format.md."""
    out: dict[str, list[str]] = {}
    current = None
    for line in DOC.read_text(encoding="utf-8").splitlines():
        heading = re.match(r"## (\S+)", line)
        if heading:
            current = heading.group(1)
            out[current] = []
        elif current and line.startswith("| ") and not line.startswith(("| column", "|---")):
            out[current] += [c.strip() for c in line.split("|")[1].split(",")]
    return out


@pytest.fixture
def recorded_study(engine, protocol):
    """Three assigned participants, one of them with a driven, answered session 1."""
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "tester")
        for code, skill in (("P001", 2), ("P002", 1), ("P003", 3), ("P004", 2)):
            add_participant(s, study.id, code, skill, "tester")
        for code in ("P001", "P002"):
            assign(s, protocol, study, code, "tester")
        override(s, protocol, study, "P003", "unassisted", "pilot participant", "tester")
        p1 = get_participant(s, study.id, "P001")
        run = SessionRun(study_id=study.id, participant_id=p1.id, session=1, condition="unassisted",
                         rig="embedded", status="completed", duration_s=300.0)  # fmt: skip
        s.add(run)
        s.flush()
        s.add_all([Event(session_run_id=run.id, t=12.5, kind="out_of_track"),
                   Event(session_run_id=run.id, t=12.5, kind="reset"),
                   Event(session_run_id=run.id, t=95.25, kind="lap", value=95.25)])  # fmt: skip
        for item in protocol.questionnaire.items_for(["core"]):
            s.add(QuestionnaireResponse(study_id=study.id, participant_id=p1.id, session=1,
                                        item_id=item.id, rating=4))  # fmt: skip
        run_id = run.id
    with StepWriter(engine, run_id) as writer:
        writer.extend(
            step_row(i, q_human=None, v=None, lam=None, latency_ms=None) for i in range(90)
        )
    return study.id


def test_export_writes_every_documented_file_and_column(engine, recorded_study, tmp_path):
    summary = export_study(engine, recorded_study, tmp_path / "export", "tester")
    assert (summary.participants, summary.sessions, summary.steps, summary.events, summary.responses) == (
        3, 1, 90, 3, 8)  # fmt: skip
    out = summary.path
    doc = documented_columns()
    for name in FILES:
        if name.endswith(".csv"):
            with (out / name).open() as f:
                header = next(csv.reader(f))
        else:
            header = pq.read_schema(out / name).names
        assert header == doc[name], name
    meta = json.loads((out / "study.json").read_text())
    assert meta["study"] == recorded_study and meta["unassigned_participants"] == 1
    assert meta["protocol"]["sessions"][1]["duration_min"] == 10
    assert {"hcsf", "python", "torch"} <= set(meta["software"])


def test_study_json_carries_the_questionnaire_the_analysis_checks_answers_against(
    engine, recorded_study, protocol, tmp_path
):
    from hcsf_analysis.load import load_export

    out = export_study(engine, recorded_study, tmp_path / "export", "tester").path
    questionnaire = json.loads((out / "study.json").read_text())["protocol"]["questionnaire"]
    assert questionnaire == protocol.to_json()["questionnaire"]
    assert [(i["id"], i["metric"], i["polarity"]) for i in questionnaire["items"]] == [
        (i.id, i.metric, i.polarity) for i in protocol.questionnaire.items
    ]
    data = load_export(out)  # every exported answer is its item's metric and polarity
    assert len(data.responses) == 8
    assert not [n for n in data.notes if "questionnaire" in n]


def test_study_json_carries_the_metric_table_the_analysis_judges_with(
    engine, recorded_study, protocol, tmp_path
):
    from hcsf_analysis.metric_table import metric_table

    out = export_study(engine, recorded_study, tmp_path / "export", "tester").path
    study = json.loads((out / "study.json").read_text())
    assert study["protocol"]["analysis"] == protocol.to_json()["analysis"]
    table = metric_table(study)
    assert table.declared and table.rule("agency").margin == 0.5
    assert table.rule("im_mean").filters == ("hcsf", "lrsf")


def test_exported_values_read_back_as_the_analysis_reads_them(engine, recorded_study, tmp_path):
    out = export_study(engine, recorded_study, tmp_path / "export", "tester").path
    people = pd.read_csv(out / "participants.csv", keep_default_na=False)
    assert people.set_index("participant")["group"].to_dict()["P003"] == "unassisted"
    assert people["assigned_at"].str.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z").all()
    steps = pd.read_parquet(out / "steps.parquet")
    assert steps["step"].tolist() == list(range(90))
    assert steps["intervened"].dtype == bool and steps["q_human"].isna().all()
    assert (steps["participant"] == "P001").all() and (steps["session"] == 1).all()
    events = pd.read_csv(out / "events.csv")
    assert events["kind"].tolist() == ["out_of_track", "reset", "lap"]
    assert events["value"].isna().tolist() == [True, True, False]
    responses = pd.read_csv(out / "responses.csv")
    assert (
        set(responses["polarity"]) == {"affirmative", "negated"}
        and (responses["rating"] == 4).all()
    )
    sessions = pd.read_csv(out / "sessions.csv")
    assert sessions.loc[0, "status"] == "completed" and sessions.loc[0, "duration_s"] == 300.0


def test_an_empty_study_exports_headers_only(engine, study_id, tmp_path):
    out = export_study(engine, study_id, tmp_path / "empty", "tester").path
    doc = documented_columns()
    for name in FILES:
        if name.endswith(".csv"):
            assert (out / name).read_text().splitlines() == [",".join(doc[name])]
        else:
            assert pq.read_table(out / name).num_rows == 0


def test_export_never_overwrites_and_is_audited(engine, recorded_study, tmp_path):
    target = tmp_path / "export"
    export_study(engine, recorded_study, target, "tester")
    before = sorted(p.name for p in target.iterdir())
    with pytest.raises(ExportError, match="already exists"):
        export_study(engine, recorded_study, target, "tester")
    assert sorted(p.name for p in target.iterdir()) == before
    with transaction(engine) as s:
        audits = s.query(AuditLog).filter_by(action="export").all()
    assert len(audits) == 1 and audits[0].detail["steps"] == 90
