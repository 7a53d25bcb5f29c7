"""The tablet's questionnaire use cases (read it, answer an item, answer a page, finish it),
each one transaction, shared by the tablet page and the API.

Two requests racing to store the same answer (a retry overtaking its original on
PostgreSQL) meet at a unique constraint; the loser is rolled back and run once more, when it
finds the winner's row and becomes a repeat. SQLite serialises writers, so it never races;
there the server's own writers queue on a lock in the process instead of on SQLite's busy
handler, which sleeps up to 100 ms between tries (50 tablets at once would feel that).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from contextlib import nullcontext
from datetime import datetime
from typing import TypeVar

from sqlalchemy import Engine
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from hcsf.protocol import Protocol
from hcsf.store.answers import (
    QuestionnaireState,
    SavedAnswer,
    Tap,
    check_answer,
    finish_questionnaire,
    questionnaire_state,
    save_answer,
    tap_made_at,
)
from hcsf.store.db import read_only, transaction
from hcsf.store.tablets import TabletScope, check_device

T = TypeVar("T")
ACTOR = "tablet"
_SQLITE_WRITER = threading.Lock()


def _once_more_on_a_race(db: Engine, work: Callable[[Session], T]) -> T:
    queue = _SQLITE_WRITER if db.url.get_backend_name() == "sqlite" else nullcontext()
    with queue:
        try:
            with transaction(db) as s:
                return work(s)
        except IntegrityError:
            with transaction(db) as s:
                return work(s)


def state(db: Engine, protocol: Protocol, scope: TabletScope) -> QuestionnaireState:
    """What the tablet's questionnaire asks and holds now."""
    with read_only(db) as s:
        return questionnaire_state(s, protocol, scope.study_id, scope.code, scope.session)


def answer(
    db: Engine,
    protocol: Protocol,
    scope: TabletScope,
    item_id: str,
    rating: int,
    answer_id: str,
    device_id: str,
    age_ms: int,
    received: datetime,
) -> SavedAnswer:
    """Store one tapped answer (idempotent by `answer_id`), made `age_ms` before it was sent
    by device `device_id` and received at `received`: the last tap by time wins."""
    check_device(scope, device_id)
    check_answer(protocol, scope.session, item_id, rating)
    tap = Tap(device_id, tap_made_at(received, age_ms, scope.opened_at))

    def work(s: Session) -> SavedAnswer:
        return save_answer(s, protocol, scope.study_id, scope.code, scope.session, item_id,
                           rating, answer_id, ACTOR, tap)  # fmt: skip

    return _once_more_on_a_race(db, work)


def answer_page(
    db: Engine, protocol: Protocol, scope: TabletScope, ratings: dict[str, int]
) -> QuestionnaireState:
    """Store a whole page (the form without script) in one transaction: every answer is
    checked first, so a page with one bad answer stores none; then finish it if complete."""
    for item_id, rating in ratings.items():
        check_answer(protocol, scope.session, item_id, rating)

    def work(s: Session) -> QuestionnaireState:
        for item_id, rating in ratings.items():
            save_answer(s, protocol, scope.study_id, scope.code, scope.session, item_id, rating,
                        None, ACTOR)  # fmt: skip
        now = questionnaire_state(s, protocol, scope.study_id, scope.code, scope.session)
        if not now.missing and not now.finished:
            finish_questionnaire(s, protocol, scope.study_id, scope.code, scope.session, ACTOR)
            return questionnaire_state(s, protocol, scope.study_id, scope.code, scope.session)
        return now

    return _once_more_on_a_race(db, work)


def finish(db: Engine, protocol: Protocol, scope: TabletScope) -> QuestionnaireState:
    """Finish the questionnaire (refused while items are unanswered); again is a no-op."""

    def work(s: Session) -> QuestionnaireState:
        finish_questionnaire(s, protocol, scope.study_id, scope.code, scope.session, ACTOR)
        return questionnaire_state(s, protocol, scope.study_id, scope.code, scope.session)

    return _once_more_on_a_race(db, work)
