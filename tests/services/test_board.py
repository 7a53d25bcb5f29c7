"""The study-day board: each participant's sessions, questionnaires and one next step, read
from a real SQLite study."""

from __future__ import annotations

import pytest

from hcsf.services.board import BoardFilterError, study_board
from hcsf.services.participants import assign, register
from hcsf.store.answers import finish_questionnaire, save_answer
from hcsf.store.db import transaction
from hcsf.store.models import Study
from hcsf.store.sessions import finish_session
from hcsf.study.assignment import override
from hcsf.study.schedule import start_session


def drive(engine, protocol, code: str, number: int, status: str | None = "completed") -> int:
    """Session ``number`` of ``code`` opened, and ended as ``status`` (None: left running)."""
    with transaction(engine) as s:
        study = s.get(Study, protocol.study.id)
        run = start_session(s, protocol, study, code, number, "embedded", "alice")
        if status is not None:
            finish_session(s, run.id, status, 312.4, "alice")
        return run.id


def answer(engine, protocol, code: str, number: int, how_many: int | None = None) -> None:
    """``how_many`` answers of the questionnaire after ``number`` (all of them: finished too)."""
    items = protocol.questionnaire.items_for(protocol.session(number).questionnaire)
    with transaction(engine) as s:
        for item in items[:how_many]:
            save_answer(s, protocol, protocol.study.id, code, number, item.id, 3, None, "tablet")
        if how_many is None:
            finish_questionnaire(s, protocol, protocol.study.id, code, number, "tablet")


@pytest.fixture
def study(engine, protocol):
    """P001 unassigned, P002 due for session 1, P003 owed a questionnaire half answered,
    P004 driving session 2, P005 done with all three."""
    for code in ("P001", "P002", "P003", "P004", "P005"):
        register(engine, protocol, code, 3, "alice")
    with transaction(engine) as s:
        study = s.get(Study, protocol.study.id)
        for code in ("P002", "P003", "P004", "P005"):
            override(s, protocol, study, code, "hcsf", "board test", "alice")
    drive(engine, protocol, "P003", 1)
    answer(engine, protocol, "P003", 1, 5)
    drive(engine, protocol, "P004", 1)
    answer(engine, protocol, "P004", 1)
    drive(engine, protocol, "P004", 2, status=None)
    for number in (1, 2, 3):
        drive(engine, protocol, "P005", number)
        answer(engine, protocol, "P005", number)
    return engine


def _row(board, code: str):
    return next(r for r in board.rows if r.code == code)


def test_each_participant_shows_their_sessions_states_and_the_one_next_step(study, protocol):
    board = study_board(study, protocol)
    states = {r.code: [c.state for c in r.sessions] for r in board.rows}
    assert states == {
        "P001": ["not started"] * 3,
        "P002": ["due", "not started", "not started"],
        "P003": ["completed", "due", "not started"],  # due to drive once the tablet is done
        "P004": ["completed", "running", "not started"],
        "P005": ["completed"] * 3,
    }
    actions = {r.code: r.action.label if r.action else None for r in board.rows}
    assert actions == {"P001": "Assign to a group", "P002": "Start session 1",
                       "P003": "Resume the questionnaire", "P004": "Watch session live",
                       "P005": None}  # fmt: skip
    assert _row(board, "P002").action.post == "/participants/P002/sessions/1/start"
    p3 = _row(board, "P003").sessions[0]
    assert (p3.driven_s, p3.answered, p3.asked, p3.finished) == (312.4, 5, 8, False)
    assert [(c.answered, c.asked, c.finished) for c in _row(board, "P005").sessions] == [
        (8, 8, True), (16, 16, True), (8, 8, True)]  # fmt: skip
    assert board.running and board.counts == {"all": 5, "waiting": 3, "running": 1, "done": 1}


def test_a_driven_session_with_no_answer_yet_opens_the_tablet_and_an_aborted_one_is_interrupted(
    engine, protocol
):
    register(engine, protocol, "P001", 2, "alice")
    assign(engine, protocol, "P001", "alice")
    drive(engine, protocol, "P001", 1, status="aborted")
    row = study_board(engine, protocol).rows[0]
    assert (row.sessions[0].state, row.sessions[0].status) == ("interrupted", "aborted")
    assert row.action.label == "Open tablet (session 1)"
    assert row.action.post == "/participants/P001/tablet/1"
    answer(engine, protocol, "P001", 1)
    row = study_board(engine, protocol).rows[0]
    assert [c.state for c in row.sessions] == ["interrupted", "due", "not started"]
    assert row.action.label == "Start session 2" and not study_board(engine, protocol).running


def test_the_filters_show_only_their_rows_and_an_unknown_one_is_refused(study, protocol):
    assert [r.code for r in study_board(study, protocol, "waiting").rows] == [
        "P001",
        "P002",
        "P003",
    ]
    assert [r.code for r in study_board(study, protocol, "running").rows] == ["P004"]
    assert [r.code for r in study_board(study, protocol, "done").rows] == ["P005"]
    with pytest.raises(BoardFilterError, match="board filter 'late' is not one of all, waiting"):
        study_board(study, protocol, "late")
