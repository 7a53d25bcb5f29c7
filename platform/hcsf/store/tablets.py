"""Tablet links: one participant's questionnaire after one session, without an experimenter login.

An experimenter opens a link from the dashboard once that session has been driven; its
random token (stored only as a SHA-256) reads and writes that participant's answers for
that session and nothing else, and expires at the end of the visit.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.store import audit
from hcsf.store.accounts import aware, sha256
from hcsf.store.models import Participant, SessionRun, Study, TabletToken, utcnow
from hcsf.store.participants import get_participant

TABLET_LIFETIME = timedelta(hours=3)
"""A visit's length, with room to spare: three sessions and their questionnaires."""


class TabletError(HcsfError):
    """A tablet link is refused: unknown, expired, or its questionnaire is not due."""


@dataclass(frozen=True)
class TabletScope:
    """What one tablet token may touch: this participant's questionnaire after this session."""

    study_id: str
    code: str
    session: int
    csrf_token: str


def open_tablet(
    session: Session, protocol: Protocol, study: Study, code: str, number: int, actor: str
) -> str:
    """A new tablet link token for participant `code`'s questionnaire after session `number`;
    refused until that session has been driven (its run is no longer running)."""
    protocol.session(number)
    participant = get_participant(session, study.id, code)
    run = session.scalar(
        select(SessionRun).where(
            SessionRun.participant_id == participant.id, SessionRun.session == number
        )
    )
    if run is None or run.status == "running":
        state = "not started" if run is None else "still running"
        raise TabletError(
            f"the questionnaire after session {number} of {code!r} is not due: the session is {state}"
        )
    token = secrets.token_urlsafe(24)
    now = utcnow()
    session.add(
        TabletToken(
            token_sha256=sha256(token),
            study_id=study.id,
            participant_id=participant.id,
            session=number,
            csrf_token=secrets.token_urlsafe(32),
            created_by=actor,
            created_at=now,
            expires_at=now + TABLET_LIFETIME,
        )
    )
    audit.record(session, "tablet_opened", actor, study_id=study.id,
                 participant_id=participant.id, session_number=number)  # fmt: skip
    return token


_TABLET, _PERSON = TabletToken.__table__.c, Participant.__table__.c
_SCOPE = (
    select(_TABLET.study_id, _PERSON.code, _TABLET.session, _TABLET.csrf_token, _TABLET.expires_at)
    .join_from(TabletToken.__table__, Participant.__table__, _PERSON.id == _TABLET.participant_id)
    .where(_TABLET.token_sha256 == bindparam("token_sha256"))
)
"""Every tap asks it: one Core statement on the tables, built once (no ORM objects loaded)."""


def tablet_scope(session: Session, token: str, now: datetime | None = None) -> TabletScope:
    """The participant and session a token is for; an unknown or expired token is refused."""
    row = session.execute(_SCOPE, {"token_sha256": sha256(token)}).first()
    if row is None:
        raise TabletError("this tablet link is not valid; ask the experimenter for a new one")
    study_id, code, number, csrf_token, expires_at = row
    if aware(expires_at) <= (now or utcnow()):
        raise TabletError("this tablet link has expired; ask the experimenter for a new one")
    return TabletScope(study_id, code, number, csrf_token)
