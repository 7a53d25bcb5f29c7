"""The participant's questionnaire tablet, reached by a per-participant-session link.

The link's token (in the path) is the only credential: it reads and writes that
participant's answers after that session and nothing else. A page is saved whole, in one
transaction, when it is submitted: an incomplete page saves nothing and comes back with
the taps kept and the missing statements marked; a resubmitted page (a reload, a double
tap) is a no-op through `record_answers`, so nothing is lost or duplicated.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import RedirectResponse, Response
from sqlalchemy import select

from hcsf.protocol import Protocol
from hcsf.store import audit
from hcsf.store.db import read_only, transaction
from hcsf.store.models import QuestionnaireResponse, Study
from hcsf.store.participants import get_participant
from hcsf.store.sessions import SessionError, record_answers
from hcsf.store.tablets import TabletScope
from hcsf.web.deps import Db, Proto, Tablet
from hcsf.web.security import same_token

router = APIRouter()


def _items(protocol: Protocol, scope: TabletScope):
    return protocol.questionnaire.items_for(protocol.session(scope.session).questionnaire)


def _stored(db, scope: TabletScope) -> dict[str, int]:
    with read_only(db) as s:
        person = get_participant(s, scope.study_id, scope.code)
        rows = s.scalars(
            select(QuestionnaireResponse).where(
                QuestionnaireResponse.participant_id == person.id,
                QuestionnaireResponse.session == scope.session,
            )
        )
        return {r.item_id: r.rating for r in rows}


def _page(request: Request, protocol: Protocol, scope: TabletScope, token: str,
          chosen: dict[str, int], status_code: int = 200, **values) -> Response:  # fmt: skip
    from hcsf.web.app import render

    items = _items(protocol, scope)
    if status_code == 200 and all(i.id in chosen for i in items):
        return render(request, "tablet_done.html")
    return render(request, "tablet.html", status_code, items=items, chosen=chosen,
                  labels=protocol.questionnaire.scale.labels, token=token,
                  csrf=scope.csrf_token, **values)  # fmt: skip


@router.get("/t/{token}")
def questionnaire(request: Request, token: str, db: Db, protocol: Proto, scope: Tablet) -> Response:
    """The statements still to answer (answered ones shown as given), or the done screen."""
    return _page(request, protocol, scope, token, _stored(db, scope))


@router.post("/t/{token}")
async def submit(request: Request, token: str, db: Db, protocol: Proto, scope: Tablet) -> Response:
    """Save the whole page in one transaction; every statement is required."""
    form = await request.form()
    if not same_token(str(form.get("csrf", "")), scope.csrf_token):
        raise HTTPException(403, "the form's CSRF token is missing or wrong; reload the page")
    ratings: dict[str, int] = {}
    for key, value in form.multi_items():
        if key == "csrf":
            continue
        if not str(value).isdigit():
            raise HTTPException(400, f"the answer to {key[:40]!r} must be a number 1–5")
        ratings[key] = int(str(value))
    missing = [i.id for i in _items(protocol, scope) if i.id not in ratings]
    stored = _stored(db, scope)
    if [m for m in missing if m not in stored]:
        return _page(request, protocol, scope, token, {**stored, **ratings}, 400,
                     missing=set(missing) - set(stored),
                     error="Please answer every statement (marked below).")  # fmt: skip
    try:
        with transaction(db) as s:
            study = s.get(Study, scope.study_id)
            new = record_answers(s, protocol, study, scope.code, scope.session, ratings)
            if new:
                person = get_participant(s, scope.study_id, scope.code)
                audit.record(s, "questionnaire_answered", "tablet", study_id=study.id,
                             participant_id=person.id, session_number=scope.session,
                             answers=new)  # fmt: skip
    except SessionError as e:
        raise HTTPException(409 if "already answered" in str(e) else 400, str(e)) from None
    return RedirectResponse(f"/t/{token}", status_code=303)
