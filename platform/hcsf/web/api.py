"""The JSON API under /api/v1, described by its OpenAPI schema at /api/v1/openapi.json.

Two callers, two credentials:

- the **tablet** (static/tablet.js): `Authorization: Bearer <tablet token>`; it reads and
  writes only its participant's questionnaire after its session. A header is not sent by
  other sites' pages, so these routes need no CSRF token.
- the **dashboard's read views**: the experimenter's login cookie; the one route that
  changes something (opening a tablet link) also wants the login's CSRF token in
  `X-CSRF-Token`.

Every refusal is a 4xx with `{"detail": "<one line saying what is wrong>"}` (hcsf.web.app
turns validation errors, malformed JSON and oversized bodies into the same shape), and a
refused request writes nothing.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from fastapi import APIRouter, Depends, HTTPException, Path, Query, Request
from fastapi.responses import JSONResponse
from fastapi.security import APIKeyCookie, APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from pydantic import BaseModel, Field

from hcsf.errors import HcsfError
from hcsf.services import questionnaires
from hcsf.services.overview import audit_page, study_overview
from hcsf.services.participants import tablet_link
from hcsf.services.replay import RunNotFound, replay_header, replay_window
from hcsf.store.accounts import Login, aware, find_login
from hcsf.store.answers import ANSWER_ID, AnswerConflict, AnswerError, questionnaire_state
from hcsf.store.base import utcnow
from hcsf.store.db import read_only
from hcsf.store.studies import ProtocolMismatch
from hcsf.store.tablets import DeviceError, TabletError, TabletScope, new_device_id, tablet_scope
from hcsf.web.deps import Db, Proto
from hcsf.web.security import LOGIN_COOKIE, same_token

PREFIX = "/api/v1"
AUDIT_LIMIT = 1000


class Problem(BaseModel):
    """Every 4xx: what is wrong, in one line."""

    detail: str


class Unfinished(Problem):
    """Finishing refused: the items still unanswered, in the protocol's order."""

    missing: list[str]


def describe_items(schema: dict, item_ids: list[str]) -> dict:
    """The OpenAPI schema with the protocol's item ids as the values `item_id` may take."""
    for path in schema.get("paths", {}).values():
        for operation in path.values():
            for parameter in operation.get("parameters", []):
                if parameter.get("name") == "item_id":
                    parameter["schema"]["enum"] = item_ids
    return schema


def _problems(*codes: int) -> dict[int | str, dict]:
    return {code: {"model": Problem} for code in codes}


router = APIRouter(prefix=PREFIX, responses=_problems(400, 413, 415, 422))
tablet_auth = HTTPBearer(auto_error=False, description="the token of a tablet link (/t/TOKEN)")
login_cookie = APIKeyCookie(name=LOGIN_COOKIE, auto_error=False, description="a dashboard login")
csrf_header = APIKeyHeader(
    name="X-CSRF-Token", auto_error=False, description="the login's CSRF token"
)


# --- credentials -----------------------------------------------------------------------------


def tablet(
    db: Db, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(tablet_auth)]
) -> TabletScope:
    """The tablet link of the bearer token; 401 when it is missing, unknown or expired."""
    if credentials is None or credentials.scheme.lower() != "bearer":
        raise HTTPException(401, "a tablet link's token is needed (Authorization: Bearer TOKEN)",
                            headers={"WWW-Authenticate": "Bearer"})  # fmt: skip
    try:
        with read_only(db) as s:
            return tablet_scope(s, credentials.credentials[:200])
    except TabletError as e:
        raise HTTPException(401, str(e), headers={"WWW-Authenticate": "Bearer"}) from None


def experimenter(db: Db, cookie: Annotated[str | None, Depends(login_cookie)]) -> Login:
    """The logged-in experimenter; 401 without a live login."""
    login = None
    if cookie:
        with read_only(db) as s:
            login = find_login(s, cookie[:200])
    if login is None:
        raise HTTPException(401, "no live experimenter login: log in on the dashboard first")
    return login


def checked_experimenter(
    login: Annotated[Login, Depends(experimenter)],
    csrf: Annotated[str | None, Depends(csrf_header)],
) -> Login:
    """The login of a request that changes something, once its X-CSRF-Token matches."""
    if not same_token(csrf, login.csrf_token):
        raise HTTPException(403, "the X-CSRF-Token header is missing or wrong; reload the page")
    return login


async def arrival() -> datetime:
    """When the request reached the app (on the event loop, before any queue): a tap's age is
    counted back from here."""
    return utcnow()


TabletToken = Annotated[TabletScope, Depends(tablet)]
Arrival = Annotated[datetime, Depends(arrival)]
Experimenter = Annotated[Login, Depends(experimenter)]
CheckedExperimenter = Annotated[Login, Depends(checked_experimenter)]
Session = Annotated[int, Path(ge=1, le=99, description="a protocol session number")]
Code = Annotated[str, Path(min_length=1, max_length=40, description="a participant code")]


# --- the tablet ------------------------------------------------------------------------------


class Item(BaseModel):
    id: str
    text: str


class Questionnaire(BaseModel):
    """The questionnaire after one session: its statements in order, the scale's labels
    (rating k is label k), the answers stored so far, and whether it is finished (then no
    answers are shown: a finished link reads nothing), and a fresh device id of this link
    for a tablet that has none yet."""

    session: int
    items: list[Item]
    labels: list[str]
    answers: dict[str, int]
    missing: list[str]
    finished: bool
    device_id: str


class AnswerIn(BaseModel):
    rating: int = Field(ge=1, le=5, description="1–5: the k-th label of the scale")
    answer_id: str = Field(
        pattern=ANSWER_ID.pattern,
        description="the tablet's own id for this tap: a retry sends the same id, and an id "
        "is stored once",
    )
    device_id: str = Field(
        max_length=64, description="this tablet's device id of the link (GET /api/v1/tablet)"
    )
    age_ms: int = Field(
        description="how long ago the tap was made, in ms, measured on the tablet's own clock "
        "when this request is sent (so tablets whose clocks disagree are ordered alike); "
        "negative, or older than the link, is refused"
    )


class AnswerOut(BaseModel):
    item_id: str
    rating: int = Field(description="the item's stored rating now")
    outcome: Literal["new", "changed", "unchanged", "older", "repeat"] = Field(
        description="`older`: a newer tap was stored before this one arrived, which is kept "
        "in the history only; show `rating`"
    )
    answered: int
    asked: int
    answers: dict[str, int] = Field(description="every stored answer: what the screen shows")


def _questionnaire(protocol, state, scope: TabletScope) -> Questionnaire:
    items = protocol.questionnaire.items_for(protocol.session(state.session).questionnaire)
    shown = {} if state.finished else state.ratings
    return Questionnaire(session=state.session, items=[Item(id=i.id, text=i.text) for i in items],
                         labels=list(protocol.questionnaire.scale.labels), answers=shown,
                         missing=[] if state.finished else state.missing,
                         finished=state.finished, device_id=new_device_id(scope))  # fmt: skip


def _own_session(scope: TabletScope, session: int) -> None:
    if session != scope.session:
        raise HTTPException(
            403,
            f"this tablet link is for the questionnaire after session {scope.session}, "
            f"not session {session}; ask the experimenter for that session's link",
        )


@router.get("/tablet", responses=_problems(401), tags=["tablet"])
def tablet_questionnaire(db: Db, protocol: Proto, scope: TabletToken) -> Questionnaire:
    """The tablet link's questionnaire, with the answers stored so far (none once finished)."""
    return _questionnaire(protocol, questionnaires.state(db, protocol, scope), scope)


@router.put(
    "/tablet/questionnaires/{session}/answers/{item_id}",
    responses=_problems(401, 403, 404, 409),
    tags=["tablet"],
)
def put_answer(
    received: Arrival,
    db: Db,
    protocol: Proto,
    scope: TabletToken,
    session: Session,
    item_id: Annotated[str, Path(min_length=1, max_length=40)],
    body: AnswerIn,
) -> AnswerOut:
    """Save one tapped answer. Until the questionnaire is finished the last tap by time wins: a
    tap replaces the stored rating (audited) unless it was made before the tap that gave it
    (`older`, kept in the history only); the same `answer_id` again is a no-op (`repeat`).
    After Finish every tap is refused (409)."""
    _own_session(scope, session)
    try:
        saved = questionnaires.answer(db, protocol, scope, item_id, body.rating, body.answer_id,
                                     body.device_id, body.age_ms, received)  # fmt: skip
    except DeviceError as e:
        raise HTTPException(403, str(e)) from None
    except AnswerConflict as e:
        raise HTTPException(409, str(e)) from None
    except AnswerError as e:
        status = 404 if "is not asked" in str(e) else 400
        raise HTTPException(status, str(e)) from None
    return AnswerOut(item_id=saved.item_id, rating=saved.rating, outcome=saved.outcome,
                     answered=saved.answered, asked=saved.asked,
                     answers=saved.ratings)  # fmt: skip


@router.post(
    "/tablet/questionnaires/{session}/finish",
    responses={**_problems(401, 403), 409: {"model": Unfinished}},
    tags=["tablet"],
)
def finish(db: Db, protocol: Proto, scope: TabletToken, session: Session) -> Questionnaire:
    """Finish the questionnaire once every item is answered: its answers become final.
    Finishing again is a no-op; with items unanswered, 409 lists them."""
    _own_session(scope, session)
    try:
        state = questionnaires.finish(db, protocol, scope)
    except AnswerConflict as e:
        missing = questionnaires.state(db, protocol, scope).missing
        return JSONResponse({"detail": str(e), "missing": missing}, status_code=409)
    return _questionnaire(protocol, state, scope)


# --- the dashboard's read views --------------------------------------------------------------


class Overview(BaseModel):
    study_id: str
    title: str
    protocol_sha256: str | None
    participants: int
    groups: dict[str, int]
    sessions: dict[str, int] = Field(description="session runs by status")
    answers: int


class ParticipantOut(BaseModel):
    code: str
    skill: int
    group: str | None


class SessionOut(BaseModel):
    number: int
    status: str
    condition: str | None
    duration_s: float | None
    answered: int
    asked: int
    finished: bool


class ParticipantDetail(ParticipantOut):
    sessions: list[SessionOut]


class Answers(BaseModel):
    code: str
    session: int
    answers: dict[str, int]
    missing: list[str]
    finished: bool


class AuditRow(BaseModel):
    id: int
    at: datetime
    actor: str
    action: str
    participant_id: int | None
    detail: dict


class TabletLink(BaseModel):
    token: str
    path: str
    expires_in_s: int


def _refused(e: HcsfError) -> HTTPException:
    text = str(e)
    missing = "no participant" in text or "unknown session" in text
    conflict = "not due" in text or isinstance(e, ProtocolMismatch)
    return HTTPException(404 if missing else 409 if conflict else 400, text)


@router.get("/study", responses=_problems(401), tags=["dashboard"])
def study(db: Db, protocol: Proto, login: Experimenter) -> Overview:
    """The study at a glance (the dashboard's overview)."""
    o = study_overview(db, protocol)
    return Overview(study_id=protocol.study.id, title=protocol.study.title or "",
                    protocol_sha256=o.study.protocol_sha256 if o.study else None,
                    participants=o.participants, groups=o.groups, sessions=o.runs,
                    answers=o.answers)  # fmt: skip


@router.get("/participants", responses=_problems(401), tags=["dashboard"])
def participants(db: Db, protocol: Proto, login: Experimenter) -> list[ParticipantOut]:
    """Every participant with skill and group."""
    from hcsf.store.participants import list_participants

    with read_only(db) as s:
        people = list_participants(s, protocol.study.id)
    return [ParticipantOut(code=p.code, skill=p.skill, group=p.group) for p in people]


@router.get("/participants/{code}", responses=_problems(401, 404), tags=["dashboard"])
def participant(db: Db, protocol: Proto, login: Experimenter, code: Code) -> ParticipantDetail:
    """One participant's progress through the protocol's sessions and questionnaires."""
    from hcsf.store.participants import list_participants
    from hcsf.store.progress import participant_progress

    try:
        with read_only(db) as s:
            progress = participant_progress(s, protocol, protocol.study.id, code)
            row = next(p for p in list_participants(s, protocol.study.id) if p.code == code)
    except HcsfError as e:
        raise _refused(e) from None
    sessions = [SessionOut(number=p.number, status=p.status, condition=p.condition,
                           duration_s=p.duration_s, answered=p.answered, asked=p.asked,
                           finished=p.finished) for p in progress]  # fmt: skip
    return ParticipantDetail(code=row.code, skill=row.skill, group=row.group, sessions=sessions)


@router.get(
    "/participants/{code}/questionnaires/{session}",
    responses=_problems(401, 404),
    tags=["dashboard"],
)
def answers(db: Db, protocol: Proto, login: Experimenter, code: Code, session: Session) -> Answers:
    """One participant's answers after one session."""
    try:
        protocol.session(session)
        with read_only(db) as s:
            state = questionnaire_state(s, protocol, protocol.study.id, code, session)
    except HcsfError as e:
        raise HTTPException(404, str(e)) from None
    return Answers(code=code, session=session, answers=state.ratings, missing=state.missing,
                   finished=state.finished)  # fmt: skip


@router.get("/audit", responses=_problems(401), tags=["dashboard"])
def audit(
    db: Db, login: Experimenter, limit: Annotated[int, Query(ge=1, le=AUDIT_LIMIT)] = 200
) -> list[AuditRow]:
    """The newest audit rows, newest first."""
    rows = audit_page(db, limit)
    return [AuditRow(id=r.id, at=aware(r.at), actor=r.actor, action=r.action,
                     participant_id=r.participant_id, detail=r.detail or {}) for r in rows]  # fmt: skip


@router.post(
    "/participants/{code}/tablet-links/{session}",
    status_code=201,
    responses=_problems(401, 403, 404, 409),
    tags=["dashboard"],
)
def open_tablet_link(
    request: Request, db: Db, protocol: Proto, login: CheckedExperimenter, code: Code,
    session: Session,
) -> TabletLink:  # fmt: skip
    """A new tablet link for the participant's questionnaire after `session`; 409 until that
    session has been driven."""
    from hcsf.store.tablets import TABLET_LIFETIME

    try:
        token = tablet_link(db, protocol, code, session, login.username)
    except HcsfError as e:
        raise _refused(e) from None
    return TabletLink(token=token, path=f"/t/{token}",
                      expires_in_s=int(TABLET_LIFETIME.total_seconds()))  # fmt: skip


# --- replay: a recorded run and its steps in windows -----------------------------------------


class RunMeta(BaseModel):
    id: int
    code: str
    session: int
    condition: str
    label: str = Field(description="the condition's display label")
    status: str = Field(description="running (recorded so far), completed, aborted, interrupted")
    rig: str
    steps: int = Field(description="steps recorded so far")
    duration_s: float | None
    started_at: str
    control_rate_hz: float


class RunEventOut(BaseModel):
    t: float = Field(description="session time (s)")
    step: int = Field(description="the first recorded tick at or after t")
    kind: str = Field(description="lap, out_of_track, collision, reset, pause, resume")
    value: float | None = Field(description="a lap's time (s); else empty")


class RunHeaderOut(BaseModel):
    """A recorded run: who drove which session how, its events, and how to ask for its steps."""

    run: RunMeta
    events: list[RunEventOut]
    columns: list[str] = Field(description="the columns of every window, in order")
    window_max: int = Field(description="the most steps one window may ask for")


class StepWindow(BaseModel):
    """Steps `from` ≤ step < `to` as columns (one list per column, one value per step): time (s),
    the person's and the applied steer/throttle/brake, V(x), λ (empty where not evaluated),
    intervened (0/1), speed (m/s), margin (m), position x/y (m) and heading (rad, the direction
    of travel). Empty lists beyond the recorded steps."""

    run_id: int
    from_: int = Field(alias="from")
    to: int
    count: int
    columns: dict[str, list[float | int | None]]


RunId = Annotated[int, Path(ge=1, description="a session run's id")]


def _replay_refused(e: HcsfError) -> HTTPException:
    return HTTPException(404 if isinstance(e, RunNotFound) else 400, str(e))


@router.get("/sessions/{run_id}", responses=_problems(401, 404), tags=["dashboard"],
            response_model=RunHeaderOut)  # fmt: skip
def run_header(db: Db, protocol: Proto, login: Experimenter, run_id: RunId) -> JSONResponse:
    """A recorded run of this study (also one still running) and its events; 404 for an unknown
    run or another study's."""
    try:
        return JSONResponse(replay_header(db, protocol, run_id))
    except HcsfError as e:
        raise _replay_refused(e) from None


@router.get("/sessions/{run_id}/steps", responses=_problems(401, 404), tags=["dashboard"],
            response_model=StepWindow)  # fmt: skip
def run_steps(
    db: Db,
    protocol: Proto,
    login: Experimenter,
    run_id: RunId,
    start: Annotated[int, Query(alias="from", ge=0, description="the first step")] = 0,
    stop: Annotated[
        int | None,
        Query(alias="to", ge=0, description="the step after the last (default from + 1800)"),
    ] = None,
) -> JSONResponse:
    """A window of the run's stored steps as compact columns; a window beyond the recorded steps
    is empty (a run still running gives what is recorded so far); 400 above the window cap."""
    try:
        return JSONResponse(replay_window(db, protocol, run_id, start, stop))
    except HcsfError as e:
        raise _replay_refused(e) from None
