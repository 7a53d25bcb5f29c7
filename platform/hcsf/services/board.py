"""The study-day board (/participants): per participant the group, each session's state with
its driven time, each questionnaire's k / n and the one next action, in four queries for the
whole study (83 participants render in milliseconds: docs/benchmarks.md, issue 30).

Example::

    board = study_board(engine, protocol)
    row = board.rows[0]
    row.code, row.group, [c.state for c in row.sessions]   # "P001", "hcsf", ["completed", "due", ...]
    row.action.label                                       # "Start session 2"
    study_board(engine, protocol, show="waiting").rows     # only those the experimenter owes a step
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

from sqlalchemy import Engine, func, select

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.store.db import read_only
from hcsf.store.participants import list_participants
from hcsf.store.session_models import QuestionnaireFinish, QuestionnaireResponse, SessionRun

FILTERS = ("all", "waiting", "running", "done")
"""waiting: the experimenter owes a step (assign, start, a tablet); running: a session is on the
rig; done: every session driven and every questionnaire finished."""


@dataclass(frozen=True)
class SessionCell:
    """One session of one participant as the board shows it."""

    number: int
    state: str  # "not started", "due", "running", "interrupted" or "completed"
    status: str | None  # the run's own status ("aborted" shows as interrupted), None unstarted
    driven_s: float | None
    answered: int
    asked: int
    finished: bool


@dataclass(frozen=True)
class NextAction:
    """The one button the board offers: what it says and where its form posts (None: a link)."""

    label: str
    kind: str  # "assign", "start", "tablet", "resume", "watch"
    post: str | None
    href: str | None = None


@dataclass(frozen=True)
class BoardRow:
    code: str
    skill: int
    group: str | None
    sessions: list[SessionCell]
    action: NextAction | None

    @property
    def status(self) -> str:
        """Which filter the row falls under: running, waiting or done."""
        if any(c.state == "running" for c in self.sessions):
            return "running"
        return "waiting" if self.action is not None else "done"


@dataclass(frozen=True)
class Board:
    rows: list[BoardRow]
    counts: dict[str, int]
    """How many participants each filter shows (the unfiltered board's)."""
    running: bool


class BoardFilterError(HcsfError):
    """A board filter that does not exist."""


def study_board(engine: Engine, protocol: Protocol, show: str = "all") -> Board:
    """Every participant's row (only those under ``show``), with the counts per filter."""
    if show not in FILTERS:
        raise BoardFilterError(f"board filter {show[:20]!r} is not one of {', '.join(FILTERS)}")
    sid = protocol.study.id
    with read_only(engine) as s:
        people = list_participants(s, sid)
        ids = dict(s.execute(_ids(sid)).all())
        runs = {(r.participant_id, r.session): r for r in s.scalars(
            select(SessionRun).where(SessionRun.study_id == sid))}  # fmt: skip
        answered = {(p, n): k for p, n, k in s.execute(
            select(QuestionnaireResponse.participant_id, QuestionnaireResponse.session, func.count())
            .where(QuestionnaireResponse.study_id == sid)
            .group_by(QuestionnaireResponse.participant_id, QuestionnaireResponse.session))}  # fmt: skip
        finished = {tuple(r) for r in s.execute(select(QuestionnaireFinish.participant_id,
                                        QuestionnaireFinish.session)
                                 .where(QuestionnaireFinish.study_id == sid))}  # fmt: skip
    asked = {x.number: len(protocol.questionnaire.items_for(x.questionnaire))
             for x in protocol.sessions}  # fmt: skip
    rows = []
    for p in people:
        pid = ids[p.code]
        cells = _cells(protocol, p.group, pid, runs, answered, finished, asked)
        rows.append(BoardRow(p.code, p.skill, p.group, cells, _action(p.code, p.group, cells)))
    counts: dict[str, int] = defaultdict(int, all=len(rows))
    for r in rows:
        counts[r.status] += 1
    shown = rows if show == "all" else [r for r in rows if r.status == show]
    return Board(shown, {f: counts[f] for f in FILTERS}, counts["running"] > 0)


def _ids(study_id: str):
    from hcsf.store.models import Participant

    return select(Participant.code, Participant.id).where(Participant.study_id == study_id)


def _cells(protocol: Protocol, group: str | None, pid: int, runs: dict, answered: dict,
           finished: set, asked: dict[int, int]) -> list[SessionCell]:  # fmt: skip
    """The protocol's sessions of one participant; the first unstarted one after driven ones
    is due (once a group is assigned)."""
    cells, blocked = [], group is None
    for x in protocol.sessions:
        run = runs.get((pid, x.number))
        if run is None:
            state = "not started" if blocked else "due"
            blocked = True
        else:
            state = {"completed": "completed", "running": "running"}.get(run.status, "interrupted")
            blocked = blocked or run.status == "running"
        cells.append(SessionCell(x.number, state, run.status if run else None,
                                 run.duration_s if run else None,
                                 answered.get((pid, x.number), 0), asked[x.number],
                                 (pid, x.number) in finished))  # fmt: skip
    return cells


def _action(code: str, group: str | None, cells: list[SessionCell]) -> NextAction | None:
    """The one next step: assign, watch the running session, a questionnaire owed (open or
    resume the tablet), or start the due session; None when the participant is done."""
    if group is None:
        return NextAction("Assign to a group", "assign", f"/participants/{code}/assign")
    for c in cells:
        if c.state == "running":
            return NextAction("Watch session live", "watch", None, "/live")
    for c in cells:
        if c.status is not None and c.state != "running" and not c.finished:
            label, kind = (("Resume the questionnaire", "resume") if c.answered
                           else (f"Open tablet (session {c.number})", "tablet"))  # fmt: skip
            return NextAction(label, kind, f"/participants/{code}/tablet/{c.number}")
    for c in cells:
        if c.state == "due":
            return NextAction(f"Start session {c.number}", "start",
                              f"/participants/{code}/sessions/{c.number}/start")  # fmt: skip
    return None
