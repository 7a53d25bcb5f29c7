"""Loading export folders: typed frames, notes for missing files, clear errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hcsf_analysis.load import ExportError, load_export
from hcsf_analysis.questionnaire import NO_QUESTIONNAIRE

from .exports import (
    CONDITIONS,
    PARTICIPANTS,
    QUESTIONNAIRE,
    SESSIONS_ROWS,
    sessions_csv,
    steps_frame,
    write_export,
)

G09 = {"code": "hcsf_g09", "label": "HCSF (gamma 0.9)", "filter": "hcsf", "gamma": 0.9}


def study_json(conditions: list[dict] | None) -> str:
    protocol = {} if conditions is None else {"conditions": conditions}
    return json.dumps({"study": "tiny", "protocol": protocol, "software": {}})


def test_loads_every_file_with_documented_types(tiny_export: Path) -> None:
    data = load_export(tiny_export)
    assert data.study["study"] == "tiny"
    assert list(data.participants["group"]) == ["hcsf", "lrsf", "unassisted"]
    assert data.participants["skill"].dtype == "int64"
    assert data.participants["notes"].tolist() == ["left-handed", "", ""]  # extra column kept
    assert data.sessions["duration_s"].dtype == "float64"
    assert len(data.sessions) == 9
    lap = data.events[data.events["kind"] == "lap"]
    assert lap["value"].tolist() == [95.5, 88.0]
    assert data.events[data.events["kind"] == "reset"]["value"].isna().all()
    assert data.steps["intervened"].dtype == bool
    assert len(data.steps) == 270
    assert "extra_column" not in data.steps.columns  # steps reads documented columns only
    assert data.responses["rating"].between(1, 5).all()
    assert data.notes == []


def test_unassisted_group_survives_as_a_string(tmp_path: Path) -> None:
    data = load_export(write_export(tmp_path / "e"))
    assert (data.participants["group"] == "unassisted").sum() == 1
    assert data.participants["group"].isna().sum() == 0


def test_missing_files_give_empty_frames_and_notes(tmp_path: Path) -> None:
    folder = write_export(
        tmp_path / "e", **{"steps.parquet": None, "responses_csv": None, "study_json": None}
    )
    data = load_export(folder)
    assert data.steps.empty and "t" in data.steps.columns
    assert data.responses.empty and "rating" in data.responses.columns
    assert any("steps.parquet is missing" in n for n in data.notes)
    assert any("responses.csv is missing" in n for n in data.notes)
    assert any("study.json is missing" in n for n in data.notes)


def test_an_empty_folder_is_no_export(tmp_path: Path) -> None:
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "notes.txt").write_text("not an export file")
    with pytest.raises(ExportError, match=r"e: an empty export: none of study\.json, .*nothing"):
        load_export(tmp_path / "e")


def test_a_folder_with_one_export_file_loads_with_notes(tmp_path: Path) -> None:
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "participants.csv").write_text(PARTICIPANTS)
    data = load_export(tmp_path / "e")
    assert len(data.participants) == 3 and data.sessions.empty
    assert len(data.notes) == 6  # study.json, 4 missing files, conditions from the data


def test_groups_are_inferred_from_sessions_without_participants(tmp_path: Path) -> None:
    data = load_export(write_export(tmp_path / "e", participants_csv=None))
    assert data.group_of().to_dict() == {"P01": "hcsf", "P02": "lrsf", "P03": "unassisted"}
    assert any("groups inferred" in n for n in data.notes)


@pytest.mark.parametrize(
    ("participants", "message"),
    [
        (
            PARTICIPANTS.replace("P02,lrsf,3", "P02,lrsf,three"),
            "column 'skill', line 3: not a number",
        ),
        (
            PARTICIPANTS.replace("P02,lrsf,3", "P02,lrsf,7"),
            "column 'skill', line 3: above the maximum 5",
        ),
        (PARTICIPANTS.replace("P02,lrsf,3", "P02,lrsf,2.5"), "line 3: not an integer"),
        (
            PARTICIPANTS.replace("P03,unassisted", "P03,None"),
            "line 4: not one of the study's conditions ['hcsf', 'lrsf', 'unassisted'] "
            "(study.json); 'None' is the label of condition 'unassisted', the files hold codes",
        ),
        (PARTICIPANTS.replace("P02,lrsf", "P02,shield"), "column 'group', line 3: not one of"),
        (PARTICIPANTS.replace("P02,lrsf,3", "P02,lrsf,"), "column 'skill', line 3: empty value"),
        (PARTICIPANTS.replace("P02,", "P01,"), "line 3: duplicate participant='P01'"),
        ("participant,skill\nP01,2\n", "missing required column(s) ['group']"),
    ],
)
def test_bad_participants_name_file_column_and_line(
    tmp_path: Path, participants: str, message: str
) -> None:
    with pytest.raises(ExportError, match=r"participants\.csv") as info:
        load_export(write_export(tmp_path / "e", participants_csv=participants))
    assert message in str(info.value)


def test_bad_session_condition_and_unknown_participant(tmp_path: Path) -> None:
    bad = sessions_csv().replace("P02,2,lrsf", "P02,2,LRSF")
    with pytest.raises(ExportError, match=r"sessions.csv: column 'condition', line 6"):
        load_export(write_export(tmp_path / "a", sessions_csv=bad))
    stray = sessions_csv() + "P99,1,unassisted,completed,300\n"
    with pytest.raises(ExportError, match=r"sessions.csv: line 11: participant 'P99'"):
        load_export(write_export(tmp_path / "b", sessions_csv=stray))


def test_bad_event_kind_and_rows_for_unknown_sessions(tmp_path: Path) -> None:
    from .exports import EVENTS

    with pytest.raises(ExportError, match=r"events.csv: column 'kind', line 2"):
        load_export(
            write_export(tmp_path / "a", events_csv=EVENTS.replace("out_of_track", "crash", 1))
        )
    no_p01_s1 = "".join(
        line for line in sessions_csv().splitlines(keepends=True) if not line.startswith("P01,1,")
    )
    folder = write_export(tmp_path / "b", sessions_csv=no_p01_s1, **{"steps.parquet": None})
    with pytest.raises(
        ExportError, match=r"events.csv: line 2: participant 'P01', session 1 is not"
    ):
        load_export(folder)


def test_bad_steps_name_column_and_row(tmp_path: Path) -> None:
    steps = steps_frame()
    steps.loc[100, "steer"] = 1.5
    with pytest.raises(
        ExportError, match=r"steps.parquet: column 'steer', row 100: above the maximum 1"
    ):
        load_export(write_export(tmp_path / "a", **{"steps.parquet": steps}))
    steps = steps_frame()
    steps.loc[5, "step"] = 4
    with pytest.raises(ExportError, match="repeats step 4"):
        load_export(write_export(tmp_path / "b", **{"steps.parquet": steps}))
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "steps.parquet").write_text("not parquet")
    with pytest.raises(ExportError, match=r"steps\.parquet: cannot be read as Parquet"):
        load_export(tmp_path / "c")


def test_a_missing_folder_says_it_does_not_exist(tmp_path: Path) -> None:
    with pytest.raises(ExportError, match=r"nowhere: does not exist"):
        load_export(tmp_path / "nowhere")


def test_a_file_is_not_a_folder(tmp_path: Path) -> None:
    (tmp_path / "export.zip").write_bytes(b"PK")
    with pytest.raises(ExportError, match=r"export\.zip: not a folder"):
        load_export(tmp_path / "export.zip")


def _answers(*rows: str) -> str:
    return "participant,session,item,metric,polarity,rating,answered_at\n" + "\n".join(rows) + "\n"


def test_the_same_statement_answered_twice_differently_is_refused(tmp_path: Path) -> None:
    responses = _answers(
        "P01,1,agency_a,agency,affirmative,3,",
        "P01,1,agency_n,agency,negated,2,",
        "P01,1,agency_a,agency,affirmative,5,",
    )
    write_export(tmp_path / "e", responses_csv=responses)
    with pytest.raises(
        ExportError,
        match=r"responses\.csv: lines 2, 4: participant 'P01' session 1 answered the "
        r"affirmative agency statement 2 times with different ratings \(3, 5\)",
    ):
        load_export(tmp_path / "e")


def test_an_identical_repeat_is_counted_once_with_a_note(tmp_path: Path) -> None:
    responses = _answers(
        "P01,1,agency_a,agency,affirmative,4,",
        "P01,1,agency_n,agency,negated,2,",
        "P01,1,agency_a,agency,affirmative,4,",
    )
    data = load_export(write_export(tmp_path / "e", responses_csv=responses))
    assert len(data.responses) == 2
    assert any("1 repeated answer(s) with the same rating" in n for n in data.notes)


def test_an_item_under_two_metrics_is_refused(tmp_path: Path) -> None:
    # An export whose study.json declares no questionnaire: its items agree with each other.
    responses = _answers("P01,1,q1,agency,affirmative,4,", "P01,2,q1,comfort,affirmative,4,")
    write_export(tmp_path / "e", responses_csv=responses, study_json=study_json(CONDITIONS))
    with pytest.raises(ExportError, match=r"item 'q1' is recorded under several metrics"):
        load_export(tmp_path / "e")


def test_a_session_driven_with_another_groups_filter_is_noted(tmp_path: Path) -> None:
    text = sessions_csv().replace("P01,2,hcsf", "P01,2,lrsf")
    data = load_export(write_export(tmp_path / "e", sessions_csv=text))
    assert any("P01 s2 ran lrsf (group hcsf)" in n for n in data.notes)


def test_spreadsheet_quirks_bom_and_padded_headers(tmp_path: Path) -> None:
    folder = write_export(tmp_path / "e")
    text = (folder / "participants.csv").read_text(encoding="utf-8")
    padded = text.replace("participant,group,skill", "participant , group,skill", 1)
    (folder / "participants.csv").write_bytes(b"\xef\xbb\xbf" + padded.encode("utf-8"))
    data = load_export(folder)
    assert data.participants["participant"].tolist() == ["P01", "P02", "P03"]


def test_unsorted_steps_are_sorted(tmp_path: Path) -> None:
    steps = steps_frame().sample(frac=1.0, random_state=0)
    data = load_export(write_export(tmp_path / "e", **{"steps.parquet": steps}))
    assert data.steps["session"].is_monotonic_increasing
    assert (data.steps.groupby("session")["step"].diff().dropna() == 1).all()


def test_the_groups_are_the_conditions_study_json_declares(tmp_path: Path) -> None:
    # A lab's fourth condition is a group like any other once its protocol lists it.
    people = PARTICIPANTS + "P04,hcsf_g09,2,2026-01-01T13:00:00Z,\n"
    sessions = sessions_csv() + "".join(
        f"P04,{s},{c},completed,{d}\n"
        for s, c, d in ((1, "unassisted", 300), (2, "hcsf_g09", 600), (3, "unassisted", 300))
    )
    four = [*CONDITIONS, G09]
    data = load_export(
        write_export(tmp_path / "a", study_json=study_json(four), participants_csv=people,
                     sessions_csv=sessions)
    )  # fmt: skip
    assert data.conditions.codes == ("hcsf", "lrsf", "unassisted", "hcsf_g09")
    assert data.conditions.label("hcsf_g09") == "HCSF (gamma 0.9)"
    assert data.group_of()["P04"] == "hcsf_g09"
    assert not any("differs" in n for n in data.notes)
    # The same files against the shipped three conditions: the fourth group is refused.
    with pytest.raises(ExportError, match=r"participants.csv: column 'group', line 5: not one"):
        load_export(write_export(tmp_path / "b", participants_csv=people, sessions_csv=sessions))
    # Without participants.csv the group is the condition driven besides the no-filter one.
    inferred = load_export(
        write_export(tmp_path / "c", study_json=study_json(four), participants_csv=None,
                     sessions_csv=sessions)
    )  # fmt: skip
    assert inferred.group_of()["P04"] == "hcsf_g09"


def test_an_export_without_declared_conditions_takes_its_codes_from_the_data(
    tmp_path: Path,
) -> None:
    data = load_export(write_export(tmp_path / "a", study_json=study_json(None)))
    assert data.conditions.codes == ("hcsf", "lrsf", "unassisted") and not data.conditions.declared
    assert data.conditions.label("unassisted") == "unassisted"
    assert any("declares no conditions" in n for n in data.notes)
    bad = PARTICIPANTS.replace("P03,unassisted", "P03,NA")
    with pytest.raises(ExportError, match=r"column 'group', line 4: reads as missing in pandas"):
        load_export(write_export(tmp_path / "b", study_json=study_json(None), participants_csv=bad))


@pytest.mark.parametrize(
    ("conditions", "message"),
    [
        ([{"code": "hcsf", "label": "HCSF"}], r"protocol.conditions\[0\].filter: must be"),
        ([{"code": "x", "label": "X", "filter": "mpc"}], r"'mpc' is not one of"),
        ([{"code": "None", "label": "None", "filter": "none"}], "reads as missing in pandas"),
        ([CONDITIONS[0], CONDITIONS[0]], r"conditions\[1\].code: duplicate code 'hcsf'"),
        ([], "must be a non-empty list"),
    ],
)
def test_malformed_conditions_in_study_json_are_refused(
    tmp_path: Path, conditions: list, message: str
) -> None:
    with pytest.raises(ExportError, match=rf"^study.json: .*{message}"):
        load_export(write_export(tmp_path / "e", study_json=study_json(conditions)))


@pytest.mark.parametrize(
    ("row", "message"),
    [
        # The negated agency statement filed as affirmative: its rating would not be reversed.
        ("P01,1,agency_n,agency,affirmative,2,", r"line 3: item 'agency_n' is recorded as "
         r"agency/affirmative, but the questionnaire has it as agency/negated"),
        ("P01,1,agency_n,comfort,negated,2,", r"line 3: item 'agency_n' is recorded as comfort/"),
        ("P01,1,q9,agency,negated,2,", r"line 3: item 'q9' is not in study.json's questionnaire"),
        ("P01,1,,satisfaction,negated,2,", r"line 3: no item of study.json's questionnaire is "
         r"the negated satisfaction statement"),
    ],
)  # fmt: skip
def test_answers_are_checked_against_the_protocols_questionnaire(
    tmp_path: Path, row: str, message: str
) -> None:
    responses = _answers("P01,1,agency_a,agency,affirmative,4,", row)
    with pytest.raises(ExportError, match=rf"^responses\.csv: {message}"):
        load_export(write_export(tmp_path / "e", responses_csv=responses))


def test_an_export_without_a_questionnaire_is_read_with_a_note(tmp_path: Path) -> None:
    # Hand-built exports (and study.json files without protocol.questionnaire) still load.
    old = load_export(write_export(tmp_path / "old", study_json=study_json(CONDITIONS)))
    assert len(old.responses) == 24
    assert [n for n in old.notes if "declares no questionnaire" in n] == [NO_QUESTIONNAIRE]
    assert load_export(write_export(tmp_path / "new")).notes == []


@pytest.mark.parametrize(
    ("questionnaire", "message"),
    [
        ({"items": []}, r"protocol\.questionnaire\.items must be a non-empty list"),
        ({"items": [{"id": "a", "metric": "agency"}]}, r"items\[0\]: needs the strings id, metric"),
        ({"items": [{"id": "a", "metric": "joy", "polarity": "negated"}]}, r"metric 'joy' is not"),
        ({"items": [{"id": "a", "metric": "agency", "polarity": "reversed"}]}, r"polarity 'rev"),
        ({"items": [{"id": "a", "metric": "agency", "polarity": "negated"}] * 2}, r"duplicate id"),
    ],
)  # fmt: skip
def test_a_malformed_questionnaire_in_study_json_is_refused(
    tmp_path: Path, questionnaire: dict, message: str
) -> None:
    study = json.dumps({"protocol": {"conditions": CONDITIONS, "questionnaire": questionnaire}})
    with pytest.raises(ExportError, match=rf"^study\.json: .*{message}"):
        load_export(write_export(tmp_path / "e", study_json=study))


def test_the_metrics_are_named_by_the_questionnaires_labels(tmp_path: Path) -> None:
    # The protocol names the agency metric "Sense of control" and gives comfort no label.
    metrics = [{"id": "agency", "label": "Sense of control", "group": "core"},
               {"id": "comfort", "label": "", "group": "core"}]  # fmt: skip
    questionnaire = {**QUESTIONNAIRE, "metrics": metrics}
    study = json.dumps({"protocol": {"conditions": CONDITIONS, "questionnaire": questionnaire}})
    data = load_export(write_export(tmp_path / "e", study_json=study))
    names = data.metric_labels
    assert names.label("agency") == "Sense of control"
    assert names.label("comfort") == "Comfort"  # no label: the id in words, and a note says so
    assert data.notes == [
        "No label in study.json (protocol.questionnaire.metrics) for comfort: the report "
        "names them by their ids in words (comfort as 'Comfort')."
    ]


@pytest.mark.parametrize(
    ("metrics", "message"),
    [
        ({"agency": "Agency"}, r"metrics must be a list"),
        ([{"label": "Agency"}], r"metrics\[0\]: needs the string id"),
        ([{"id": "agency", "label": 3}], r"metrics\[0\] \(agency\): label must be a string"),
    ],
)
def test_malformed_metric_labels_in_study_json_are_refused(
    tmp_path: Path, metrics: object, message: str
) -> None:
    questionnaire = {**QUESTIONNAIRE, "metrics": metrics}
    study = json.dumps({"protocol": {"conditions": CONDITIONS, "questionnaire": questionnaire}})
    with pytest.raises(ExportError, match=rf"^study\.json: protocol\.questionnaire\.{message}"):
        load_export(write_export(tmp_path / "e", study_json=study))


def test_a_session_exported_mid_run_is_read_and_a_blank_start_is_refused(tmp_path: Path) -> None:
    """sessions.csv follows the platform's facts: ``running`` with no end and no driven time
    yet is valid; a run always has a start, so a present but empty ``started_at`` is not."""
    header = "participant,session,condition,status,started_at,ended_at,duration_s\n"
    rows = [f"{p},{s},{c},{st},2026-01-01T10:00:00Z,2026-01-01T10:05:00Z,{d}"
            for p, s, c, st, d in SESSIONS_ROWS[:-1]]  # fmt: skip
    running = "P03,3,unassisted,running,2026-01-01T12:20:00Z,,\n"
    data = load_export(
        write_export(tmp_path / "a", sessions_csv=header + "\n".join(rows) + "\n" + running)
    )
    last = data.sessions.iloc[-1]
    assert last["status"] == "running" and last["ended_at"] == "" and np.isnan(last["duration_s"])
    blank = header + "P01,1,unassisted,completed,,,300\n"
    with pytest.raises(
        ExportError, match=r"sessions.csv: column 'started_at', line 2: empty value"
    ):
        load_export(write_export(tmp_path / "b", sessions_csv=blank))


def _with_analysis(analysis: object) -> str:
    return json.dumps(
        {
            "study": "tiny",
            "protocol": {
                "conditions": CONDITIONS,
                "questionnaire": QUESTIONNAIRE,
                "analysis": analysis,
            },
        }
    )


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ({"unit": "action"}, "protocol.analysis.metrics.im_mean: margin missing or not a number"),
        ({"unit": "action", "margin": -0.1},
         "protocol.analysis.metrics.im_mean: margin must be greater than 0, got -0.1"),
        ({"unit": "action", "margin": float("inf")},
         "protocol.analysis.metrics.im_mean: margin must be finite, got inf"),
        ({"unit": "points", "margin": 0.1},
         "protocol.analysis.metrics.im_mean: margin given in 'points', but im_mean is in 'action'"),
        ({"unit": "action", "margin": 0.1, "filters": ["manual"]},
         "protocol.analysis.metrics.im_mean: filters must be a non-empty list"),
    ],
)  # fmt: skip
def test_a_malformed_metric_table_is_refused_naming_the_metric(
    tmp_path: Path, row: dict, message: str
) -> None:
    folder = write_export(tmp_path / "e", study_json=_with_analysis({"metrics": {"im_mean": row}}))
    with pytest.raises(ExportError) as err:
        load_export(folder)
    assert str(err.value).startswith("study.json: " + message)
    assert "\n" not in str(err.value)


def test_the_metric_table_study_json_states_is_the_one_used(tmp_path: Path) -> None:
    from hcsf_analysis.metric_table import DEFAULTS, metric_table

    section = {"equivalence_alpha": 0.025,
               "metrics": {"agency": {"unit": "points", "margin": 0.3},
                           "im_mean": {"unit": "action", "margin": 0.1,
                                       "filters": ["hcsf", "lrsf"]}}}  # fmt: skip
    data = load_export(write_export(tmp_path / "e", study_json=_with_analysis(section)))
    table = metric_table(data.study)
    assert table.declared and table.equivalence_alpha == 0.025
    assert table.rule("agency").margin == 0.3 and table.rule("comfort").margin == 0.5
    assert table.rule("jerk_mean") == DEFAULTS["jerk_mean"]  # left out: its own default
    assert table.rule("jerk_mean").unit == "m/s^3"
    assert table.scope(data.conditions, ["im_mean", "agency"]) == {"im_mean": ("hcsf", "lrsf")}


def test_a_session_driven_with_another_filter_than_the_group_is_noted(tmp_path: Path) -> None:
    """P01 is in the HCSF group but drove session 2 with LRSF: the groups are compared as
    assigned, and a note names the session, what it ran and the group."""
    from .exports import sessions_csv

    text = sessions_csv().replace("P01,2,hcsf,", "P01,2,lrsf,")
    data = load_export(write_export(tmp_path / "e", sessions_csv=text))
    assert (
        "Sessions whose filter differs from the participant's group: P01 s2 ran lrsf "
        "(group hcsf)." in data.notes
    )
    assert data.group_of()["P01"] == "hcsf"
