"""The experimenter's dashboard: overview, participants (register, assign, balance), each
participant's progress and tablet links, export download and the audit log.

Every page needs a login; every form that changes something carries the login's CSRF token
and is one transaction through the same functions the CLI calls, audited with the
logged-in experimenter as actor.
"""

from __future__ import annotations

import shutil
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import FileResponse, RedirectResponse, Response
from starlette.background import BackgroundTask

from hcsf.errors import HcsfError
from hcsf.services.overview import audit_page, study_overview
from hcsf.services.participants import assign, tablet_link
from hcsf.services.participants import register as register_participant
from hcsf.store.db import read_only
from hcsf.store.participants import list_participants
from hcsf.store.studies import ProtocolMismatch
from hcsf.web.deps import CheckedLogin, CurrentLogin, Db, Proto
from hcsf.web.pages import render

router = APIRouter()
AUDIT_PAGE = 200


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
    request: Request, db, protocol, login, status_code: int = 200, **values
) -> Response:
    from hcsf.study.balance import study_balance

    with read_only(db) as s:
        people = list_participants(s, protocol.study.id)
        balance = study_balance(s, protocol)
    labels = {c.code: c.label for c in protocol.conditions}
    return _page(request, "participants.html", login, status_code, people=people,
                 balance=balance, labels=labels, protocol=protocol, **values)  # fmt: skip


@router.get("/participants")
def participants(request: Request, db: Db, protocol: Proto, login: CurrentLogin) -> Response:
    return _participants_page(request, db, protocol, login)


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
    request: Request, db: Db, protocol: Proto, login: CheckedLogin, code: str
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
    request: Request, db: Db, protocol: Proto, login: CurrentLogin, code: str, tablet: str = ""
) -> Response:
    """One participant: group, the protocol's sessions and questionnaires, tablet links."""
    from hcsf.store.participants import get_participant
    from hcsf.store.progress import participant_progress

    with read_only(db) as s:
        person = get_participant(s, protocol.study.id, code)
        group = next(p.group for p in list_participants(s, protocol.study.id) if p.code == code)
        progress = participant_progress(s, protocol, protocol.study.id, code)
    labels = {c.code: c.label for c in protocol.conditions}
    live = request.app.state.live.running()
    return _page(request, "participant.html", login, person=person, group=group,
                 progress=progress, labels=labels, tablet=tablet, due=next_due(progress),
                 live=live)  # fmt: skip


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
    request: Request, db: Db, protocol: Proto, login: CheckedLogin, code: str, number: int
) -> Response:
    """A new tablet link for this participant's questionnaire after session `number`."""
    token = tablet_link(db, protocol, code, number, login.username)
    return RedirectResponse(f"/participants/{code}?tablet={token}", status_code=303)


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
def audit_log(request: Request, db: Db, login: CurrentLogin) -> Response:
    """The newest audit rows, newest first."""
    rows = audit_page(db, AUDIT_PAGE)
    return _page(request, "audit.html", login, rows=rows, limit=AUDIT_PAGE)
