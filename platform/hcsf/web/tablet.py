"""The participant's questionnaire tablet, reached by a per-participant-session link.

The link's token (in the path) is the only credential: it reads and writes that
participant's answers after that session and nothing else. With script (static/tablet.js)
each tap is saved at once through the JSON API (`hcsf.web.api`), with the device id the page
gives the tablet (`data-device`) and the tap's age, so a reload or a dropped connection loses
nothing and two tablets on the link keep the last tap by time; **Finish** then closes the
questionnaire. Without script the same
page is a form: Submit saves every answer on it (changes included) and finishes the
questionnaire once every statement is answered, or comes back with the missing ones marked.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import RedirectResponse, Response

from hcsf.protocol import Protocol
from hcsf.services import questionnaires
from hcsf.store.answers import AnswerConflict, AnswerError, QuestionnaireState
from hcsf.store.tablets import TabletScope, new_device_id
from hcsf.web.deps import Db, Proto, Tablet
from hcsf.web.pages import render
from hcsf.web.security import same_token

router = APIRouter(include_in_schema=False)


def _page(request: Request, protocol: Protocol, scope: TabletScope, token: str,
          state: QuestionnaireState, chosen: dict[str, int] | None = None,
          status_code: int = 200, **values) -> Response:  # fmt: skip
    if state.finished and status_code == 200:
        return render(request, "tablet_done.html")
    items = protocol.questionnaire.items_for(protocol.session(scope.session).questionnaire)
    return render(request, "tablet.html", status_code, items=items,
                  chosen=chosen if chosen is not None else state.ratings, stored=state.ratings,
                  labels=protocol.questionnaire.scale.labels, token=token,
                  session=scope.session, csrf=scope.csrf_token, device=new_device_id(scope),
                  **values)  # fmt: skip


@router.get("/t/{token}")
def questionnaire_page(
    request: Request, token: str, db: Db, protocol: Proto, scope: Tablet
) -> Response:
    """The statements with the answers stored so far, or the done screen once finished."""
    return _page(request, protocol, scope, token, questionnaires.state(db, protocol, scope))


@router.post("/t/{token}")
async def submit(request: Request, token: str, db: Db, protocol: Proto, scope: Tablet) -> Response:
    """The page without script: save every answer on it, and finish once all are answered."""
    form = await request.form()
    if not same_token(str(form.get("csrf", "")), scope.csrf_token):
        raise HTTPException(403, "the form's CSRF token is missing or wrong; reload the page")
    ratings: dict[str, int] = {}
    for key, value in form.multi_items():
        if key == "csrf":
            continue
        if not str(value).isdigit() or len(str(value)) > 3:
            raise HTTPException(400, f"the answer to {key[:40]!r} must be a number 1–5")
        ratings[key] = int(str(value))
    try:
        state = questionnaires.answer_page(db, protocol, scope, ratings)
    except AnswerConflict as e:
        raise HTTPException(409, str(e)) from None
    except AnswerError as e:
        raise HTTPException(400, str(e)) from None
    if state.missing:
        return _page(request, protocol, scope, token, state, status_code=400,
                     missing=set(state.missing),
                     error="Please answer every statement (marked below).")  # fmt: skip
    return RedirectResponse(f"/t/{token}", status_code=303)
