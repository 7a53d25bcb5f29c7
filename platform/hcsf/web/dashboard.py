"""The experimenter's dashboard: overview, participants (register, assign, balance), each
participant's progress and tablet links, export download and the audit log.

Every page needs a login; every form that changes something carries the login's CSRF token
and is one transaction through the same functions the CLI calls, audited with the
logged-in experimenter as actor.
"""

from __future__ import annotations

import shutil
import tempfile
from datetime import UTC, date, datetime
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import FileResponse, RedirectResponse, Response
from starlette.background import BackgroundTask

from hcsf.errors import HcsfError
from hcsf.services.board import FILTERS, BoardFilterError, study_board
from hcsf.services.overview import audit_entries, study_overview
from hcsf.services.participants import assign, tablet_link
from hcsf.services.participants import register as register_participant
from hcsf.store.db import read_only
from hcsf.store.participants import list_participants
from hcsf.store.replay import run_ids
from hcsf.store.studies import ProtocolMismatch
from hcsf.web.deps import CheckedLogin, CurrentLogin, Db, KnownCode, Proto
from hcsf.web.pages import render

router = APIRouter()
AUDIT_PAGE = 100


def _page(request: Request, name: str, login, status_code: int = 200, **values) -> Response:
    return render(request, name, status_code, login=login, **values)


@router.get("/")
def overview(request: Request, db: Db, protocol: Proto, login: CurrentLogin) -> Response:
    """The study at a glance: participants per group, sessions driven, questionnaires answered."""
    o = study_overview(db, protocol)
    return _page(request, "overview.html", login, protocol=protocol, study=o.study,
                 participants=o.participants, groups=o.groups, runs=o.runs,
                 answers=o.answers)  # fmt: skip


def _participants_page(
    request: Request, db, protocol, login, status_code: int = 200, show: str = "all", **values
) -> Response:
    from hcsf.study.balance import study_balance

    try:
        board = study_board(db, protocol, show)
    except BoardFilterError as e:
        board, status_code, values["error"] = study_board(db, protocol), 400, str(e)
    with read_only(db) as s:
        balance = study_balance(s, protocol)
    labels = {c.code: c.label for c in protocol.conditions}
    return _page(request, "participants.html", login, status_code, board=board, show=show,
                 filters=FILTERS, balance=balance, labels=labels, protocol=protocol,
                 **values)  # fmt: skip


@router.get("/participants")
def participants(
    request: Request, db: Db, protocol: Proto, login: CurrentLogin, show: str = "all"
) -> Response:
    """The study-day board: each participant's sessions, questionnaires and next step."""
    return _participants_page(request, db, protocol, login, show=show)


@router.post("/participants")
def register(
    request: Request,
    db: Db,
    protocol: Proto,
    login: CheckedLogin,
    code: Annotated[str, Form()] = "",
    skill: Annotated[str, Form()] = "",
) -> Response:
    """Register a participant (hcsf participant add): one transaction and its audit row."""
    code = code.strip()
    try:
        level = int(skill)
    except ValueError:
        return _participants_page(request, db, protocol, login, 400, code=code,
                                  error=f"skill {skill[:10]!r} must be a whole number "
                                        f"{protocol.skill_scale.span()}")  # fmt: skip
    try:
        register_participant(db, protocol, code, level, login.username)
    except ProtocolMismatch:
        raise  # the study's protocol changed under this server: 409 (app.py)
    except HcsfError as e:
        return _participants_page(request, db, protocol, login, 400, code=code, error=str(e))
    return RedirectResponse(f"/participants?registered={code}", status_code=303)


@router.post("/participants/{code}/assign")
def assign_participant(
    request: Request, db: Db, protocol: Proto, login: CheckedLogin, code: KnownCode
) -> Response:
    """Allocate a participant by the protocol's method (hcsf assign): concealed until done."""
    try:
        assign(db, protocol, code, login.username)
    except ProtocolMismatch:
        raise  # the study's protocol changed under this server: 409 (app.py)
    except HcsfError as e:
        return _participants_page(request, db, protocol, login, 400, error=str(e))
    return RedirectResponse(f"/participants/{code}", status_code=303)


@router.get("/participants/{code}")
def participant(
    request: Request,
    db: Db,
    protocol: Proto,
    login: CurrentLogin,
    code: str,
    tablet: str = "",
    session: int = 0,
) -> Response:
    """One participant: group, the protocol's sessions and questionnaires, tablet links (the
    one just opened as a QR code, until its questionnaire is finished)."""
    return _participant_page(request, db, protocol, login, code, tablet=tablet, session=session)


def _participant_page(
    request: Request, db, protocol, login, code: str, status_code: int = 200, error: str = "",
    tablet: str = "", session: int = 0,
) -> Response:  # fmt: skip
    """The participant's page; with ``error``, a refusal shown above it (nothing written)."""
    from hcsf.store.participants import ParticipantError, get_participant
    from hcsf.store.progress import participant_progress

    try:
        with read_only(db) as s:
            person = get_participant(s, protocol.study.id, code)
            progress = participant_progress(s, protocol, protocol.study.id, code)
            group = next(p.group for p in list_participants(s, protocol.study.id)
                         if p.code == code)  # fmt: skip
            replays = run_ids(s, protocol.study.id, code)
    except ParticipantError as e:
        return not_found(request, login, str(e))
    labels = {c.code: c.label for c in protocol.conditions}
    live = request.app.state.live.running()
    handover = _handover(request, code, tablet, session, progress)
    return _page(request, "participant.html", login, status_code, person=person, group=group,
                 progress=progress, labels=labels, tablet=tablet, handover=handover,
                 due=next_due(progress), live=live, error=error,
                 replays=replays)  # fmt: skip


def not_found(request: Request, login, message: str) -> Response:
    """The 404 page, with the navigation (the login's header) and a way back."""
    return _page(request, "error.html", login, 404, message=message, title="Not found")


def _handover(request: Request, code: str, token: str, number: int, progress) -> dict | None:
    """The tablet link just opened, its QR code and session; None once that questionnaire is
    finished (or without a link)."""
    from hcsf.web.qr import qr_svg

    if not token:
        return None
    if any(p.number == number and p.finished for p in progress):
        return {"finished": True, "session": number}
    link = f"{request.base_url}t/{token}"
    return {"finished": False, "session": number, "link": link, "qr": qr_svg(link)}


def next_due(progress) -> int | None:
    """The first session not started yet, if every one before it was driven (else None)."""
    for s in progress:
        if s.status == "not started":
            return s.number
        if not s.driven:
            return None
    return None


@router.post("/participants/{code}/tablet/{number}")
def open_tablet_link(
    request: Request, db: Db, protocol: Proto, login: CheckedLogin, code: KnownCode, number: int
) -> Response:
    """A new tablet link for this participant's questionnaire after session `number`; a
    refusal (not driven yet, no such session) is shown on their page."""
    try:
        token = tablet_link(db, protocol, code, number, login.username)
    except ProtocolMismatch:
        raise  # the study's protocol changed under this server: 409 (app.py)
    except HcsfError as e:
        return _participant_page(request, db, protocol, login, code, 400, str(e))
    return RedirectResponse(f"/participants/{code}?tablet={token}&session={number}",
                            status_code=303)  # fmt: skip


@router.get("/export")
def export_page(request: Request, login: CurrentLogin) -> Response:
    return _page(request, "export.html", login)


@router.post("/export")
def export_download(db: Db, protocol: Proto, login: CheckedLogin) -> Response:
    """`hcsf export`'s folder as one zip (the export's audit row names the experimenter)."""
    from hcsf.store.export import export_study

    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    name = f"{protocol.study.id}-export-{stamp}"
    work = Path(tempfile.mkdtemp(prefix="hcsf-web-export-"))
    try:
        export_study(db, protocol.study.id, work / name, login.username)
        archive = shutil.make_archive(str(work / name), "zip", root_dir=work, base_dir=name)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return FileResponse(archive, media_type="application/zip", filename=f"{name}.zip",
                        background=BackgroundTask(shutil.rmtree, work, True))  # fmt: skip


@router.get("/audit")
def audit_log(
    request: Request,
    db: Db,
    protocol: Proto,
    login: CurrentLogin,
    kind: str = "",
    code: str = "",
    day: str = "",
    page: int = 1,
) -> Response:
    """The audit log as sentences, newest first, 100 a page; by kind, participant and day."""
    filters = {"kind": kind, "code": code.strip(), "day": day}
    try:
        when = date.fromisoformat(day) if day else None
    except ValueError:
        return _audit_page(request, login, None, filters, 400,
                           f"day {day[:20]!r} is not a date like 2026-12-22")  # fmt: skip
    try:
        found = audit_entries(db, protocol, kind=kind, code=filters["code"], day=when,
                              page=max(page, 1), size=AUDIT_PAGE)  # fmt: skip
    except HcsfError as e:
        return _audit_page(request, login, None, filters, 400, str(e))
    return _audit_page(request, login, found, filters)


def _audit_page(request: Request, login, found, filters: dict, status_code: int = 200,
                error: str = "") -> Response:  # fmt: skip
    query = {k: v for k, v in filters.items() if v}
    return _page(request, "audit.html", login, status_code, found=found, filters=filters,
                 query=query, error=error, size=AUDIT_PAGE)  # fmt: skip
