"""The analysis report of the current data, made on request and opened in the browser.

**Make the report** runs `hcsf analyze --from-db` (the same command a lab runs in the shell)
as a separate process from a worker thread, so the server keeps answering while the
statistics run and the web app never imports the analysis package. Reports are kept under
the data folder's `reports/`, one folder per *state* of the data (a fingerprint of the
participants, allocations, session runs and answers): asking again while nothing changed
opens the report already made. Each report keeps the export it analysed beside it
(``reports/<state>.export``, named in its provenance with the database). The report's
files are served only from inside its folder.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import threading
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, RedirectResponse, Response
from sqlalchemy import Engine, func, select

from hcsf.context import AppContext
from hcsf.store.db import read_only
from hcsf.store.models import Assignment, Participant
from hcsf.store.session_models import (
    AnswerTap,
    QuestionnaireFinish,
    QuestionnaireResponse,
    SessionRun,
)
from hcsf.web.deps import CheckedLogin, CurrentLogin, Db
from hcsf.web.pages import render

router = APIRouter()
STATE_LENGTH = 16
REPORT_TIMEOUT_S = 900
KEPT = 3
"""Report folders kept: the newest ones; older states are removed when a new one is made."""
REPORT_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; frame-ancestors 'none'"
)
"""The report's figures are plotly pages with inline scripts (and plotly.min.js beside them)."""


def data_state(db: Engine, study_id: str) -> str:
    """A fingerprint of what the analysis reads; it changes whenever the report would."""
    with read_only(db) as s:
        parts: list[object] = [study_id]
        for model, key in ((Participant, Participant.id), (Assignment, Assignment.id)):
            parts += s.execute(
                select(func.count(), func.max(key)).where(model.study_id == study_id)
            ).one()
        parts += s.execute(
            select(SessionRun.id, SessionRun.status, SessionRun.duration_s)
            .where(SessionRun.study_id == study_id)
            .order_by(SessionRun.id)
        ).all()
        parts += s.execute(
            select(func.count(), func.max(QuestionnaireResponse.answered_at)).where(
                QuestionnaireResponse.study_id == study_id
            )
        ).one()
        for model in (AnswerTap, QuestionnaireFinish):
            parts.append(s.scalar(select(func.count()).where(model.study_id == study_id)))
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:STATE_LENGTH]


@dataclass
class Job:
    """One run of `hcsf analyze` for one state of the data."""

    state: str
    started_at: datetime
    error: str | None = None
    done: bool = False


class Reports:
    """The report folders of one server, and the one analysis that may be running."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.job: Job | None = None
        self.lock = threading.Lock()

    def path(self, state: str) -> Path:
        return self.folder / state

    def export_path(self, state: str) -> Path:
        """The export the report of ``state`` analysed, kept beside it (its provenance)."""
        return self.folder / f"{state}.export"

    def ready(self, state: str) -> bool:
        return (self.path(state) / "index.html").is_file()

    def made_at(self, state: str) -> datetime:
        """When the report of ``state`` was finished (its index.html written), in UTC."""
        return datetime.fromtimestamp((self.path(state) / "index.html").stat().st_mtime, UTC)

    def start(self, ctx: AppContext, state: str, actor: str) -> Job:
        """Start the analysis of `state` unless it is made or being made; the job either way."""
        with self.lock:
            if self.job is not None and not self.job.done:
                return self.job
            if self.ready(state):
                return Job(state, datetime.now(UTC), done=True)
            self.job = Job(state, datetime.now(UTC))
            threading.Thread(
                target=self._run, args=(ctx, self.job, actor), daemon=True, name="hcsf-report"
            ).start()
            return self.job

    def _run(self, ctx: AppContext, job: Job, actor: str) -> None:
        staging = self.folder / f".{job.state}.partial"
        export = self.export_path(job.state)
        shutil.rmtree(staging, ignore_errors=True)
        shutil.rmtree(export, ignore_errors=True)  # left by a failed run of this state
        self.folder.mkdir(parents=True, exist_ok=True)
        command = [sys.executable, "-m", "hcsf.cli", "--db", ctx.settings.url, "--operator", actor]
        if ctx.settings.protocol_dir is not None:
            command += ["--protocol", str(ctx.settings.protocol_dir)]
        command += ["analyze", "--from-db", "--out", str(staging), "--no-static", "--quiet",
                    "--keep-export", str(export)]  # fmt: skip
        try:
            done = subprocess.run(command, capture_output=True, text=True,
                                  timeout=REPORT_TIMEOUT_S, env=os.environ.copy())  # fmt: skip
            if done.returncode != 0:
                lines = (done.stderr or done.stdout).strip().splitlines()
                job.error = lines[-1] if lines else f"hcsf analyze exited {done.returncode}"
                shutil.rmtree(staging, ignore_errors=True)
                shutil.rmtree(export, ignore_errors=True)
                return
            target = self.path(job.state)
            if target.exists():  # made meanwhile: the export kept is the one beside it
                shutil.rmtree(staging, ignore_errors=True)
            else:
                staging.rename(target)
            self._prune()
        except (OSError, subprocess.SubprocessError) as e:
            job.error = f"the analysis could not run: {e}"
            shutil.rmtree(staging, ignore_errors=True)
            shutil.rmtree(export, ignore_errors=True)
        finally:
            job.done = True

    def _prune(self) -> None:
        """Keep the newest `KEPT` reports, each with the export beside it."""
        made = sorted((p for p in self.folder.iterdir() if p.is_dir() and not p.name.startswith(".")
                       and not p.name.endswith(".export")),
                      key=lambda p: p.stat().st_mtime, reverse=True)  # fmt: skip
        for old in made[KEPT:]:
            shutil.rmtree(old, ignore_errors=True)
            shutil.rmtree(self.export_path(old.name), ignore_errors=True)

    def newest(self) -> str | None:
        """The state of the newest finished report, if any."""
        if not self.folder.is_dir():
            return None
        made = [p for p in self.folder.iterdir() if (p / "index.html").is_file()]
        return max(made, key=lambda p: p.stat().st_mtime).name if made else None


def reports(request: Request) -> Reports:
    return request.app.state.reports


@router.get("/report")
def report_page(request: Request, db: Db, login: CurrentLogin) -> Response:
    """Whether the report of the current data is made, being made, or failed."""
    ctx: AppContext = request.app.state.context
    state = data_state(db, ctx.protocol.study.id)
    cache = reports(request)
    job = cache.job if cache.job is not None and cache.job.state == state else None
    newest, ready = cache.newest(), cache.ready(state)
    return render(request, "report.html", login=login, state=state, ready=ready, job=job,
                  made_at=cache.made_at(state) if ready else None,
                  newest=newest if newest != state else None)  # fmt: skip


@router.post("/report")
def make_report(request: Request, db: Db, login: CheckedLogin) -> Response:
    """Start the analysis of the current data (or find it made), then show its page."""
    ctx: AppContext = request.app.state.context
    reports(request).start(ctx, data_state(db, ctx.protocol.study.id), login.username)
    return RedirectResponse("/report", status_code=303)


@router.get("/report/{state}/{path:path}")
def report_file(request: Request, state: str, path: str, login: CurrentLogin) -> Response:
    """A file of a finished report; nothing outside its folder (no `..`, no link out)."""
    cache = reports(request)
    if len(state) != STATE_LENGTH or not all(c in "0123456789abcdef" for c in state):
        raise HTTPException(404, "no such report")
    root = cache.path(state).resolve()
    file = (root / (path or "index.html")).resolve()
    if not cache.ready(state) or not file.is_relative_to(root) or not file.is_file():
        raise HTTPException(404, f"no file {path[:80]!r} in this report")
    response = FileResponse(file)
    response.headers["Content-Security-Policy"] = REPORT_CSP
    return response
