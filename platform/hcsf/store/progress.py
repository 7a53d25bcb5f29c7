"""Each participant's progress through the protocol's sessions and questionnaires."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from hcsf.protocol import Protocol
from hcsf.store.base import is_driven
from hcsf.store.participants import get_participant
from hcsf.store.session_models import QuestionnaireFinish, QuestionnaireResponse, SessionRun


@dataclass(frozen=True)
class SessionProgress:
    """One session of one participant: its run (if any) and its questionnaire's answers."""

    number: int
    status: str  # "not started", or the run's status
    condition: str | None
    duration_s: float | None
    answered: int
    asked: int
    finished: bool = False
    """The participant finished the questionnaire (every item answered; answers final)."""

    @property
    def questionnaire_done(self) -> bool:
        return self.finished

    @property
    def driven(self) -> bool:
        """The session has been driven (`hcsf.store.base.is_driven`)."""
        return is_driven(self.status)


def participant_progress(
    session: Session, protocol: Protocol, study_id: str, code: str
) -> list[SessionProgress]:
    """The protocol's sessions in order, each with its run's status and answers so far."""
    participant = get_participant(session, study_id, code)
    runs = {
        r.session: r
        for r in session.scalars(
            select(SessionRun).where(SessionRun.participant_id == participant.id)
        )
    }
    answered = dict(
        session.execute(
            select(QuestionnaireResponse.session, func.count())
            .where(QuestionnaireResponse.participant_id == participant.id)
            .group_by(QuestionnaireResponse.session)
        ).all()
    )
    finished = set(
        session.scalars(
            select(QuestionnaireFinish.session).where(
                QuestionnaireFinish.participant_id == participant.id
            )
        )
    )
    out = []
    for s in protocol.sessions:
        run = runs.get(s.number)
        asked = len(protocol.questionnaire.items_for(s.questionnaire))
        out.append(
            SessionProgress(
                number=s.number,
                status=run.status if run else "not started",
                condition=run.condition if run else None,
                duration_s=run.duration_s if run else None,
                answered=answered.get(s.number, 0),
                asked=asked,
                finished=s.number in finished,
            )
        )
    return out
