"""Loading export folders: typed frames, notes for missing files, clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcsf_analysis.load import ExportError, load_export

from .exports import PARTICIPANTS, sessions_csv, steps_frame, write_export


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


def test_empty_folder_loads_with_only_notes(tmp_path: Path) -> None:
    (tmp_path / "e").mkdir()
    data = load_export(tmp_path / "e")
    assert data.participants.empty and data.sessions.empty
    assert len(data.notes) == 6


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
        (PARTICIPANTS.replace("P03,unassisted", "P03,None"), "not 'None'"),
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
    stray = sessions_csv() + "P99,1,unassisted,completed,,,300\n"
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


def test_not_a_folder(tmp_path: Path) -> None:
    with pytest.raises(ExportError, match="not a folder"):
        load_export(tmp_path / "nowhere")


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
