"""Small builders for store tests: a study as an older schema holds it, a participant with a
session run, and step rows."""

from __future__ import annotations

from sqlalchemy import insert
from sqlalchemy.orm import Session

from hcsf.protocol import Protocol
from hcsf.store.db import transaction
from hcsf.store.models import Participant, Study
from hcsf.store.session_models import SessionRun
from hcsf.store.studies import sync_protocol_tables


def old_study(session: Session, protocol: Protocol) -> str:
    """The study of `protocol` written with the columns every revision has (an older database
    has no `protocol_source`), with its protocol tables; returns its id."""
    row = dict(id=protocol.study.id, title=protocol.study.title, protocol=protocol.to_json(),
               protocol_sha256=protocol.sha256(), allocation_seed=1)  # fmt: skip
    session.execute(insert(Study).values(**row))
    sync_protocol_tables(session, protocol)
    return protocol.study.id


def make_run(
    engine, study_id: str, code: str = "P001", session: int = 1, condition: str = "unassisted"
) -> int:
    """A participant (created if new) with one running session; returns the session run id."""
    with transaction(engine) as s:
        p = s.query(Participant).filter_by(study_id=study_id, code=code).one_or_none()
        if p is None:
            p = Participant(study_id=study_id, code=code, skill=2)
            s.add(p)
            s.flush()
        run = SessionRun(study_id=study_id, participant_id=p.id, session=session, condition=condition,
                         rig="embedded")  # fmt: skip
        s.add(run)
        s.flush()
        return run.id


def step_row(i: int, **overrides: object) -> dict:
    """One plausible 30 Hz step."""
    row = dict(
        step=i, t=i / 30, human_steer=0.1, human_throttle=0.8, human_brake=0.0, steer=0.05,
        throttle=0.6, brake=0.0, intervened=i % 3 == 0, q_human=0.4, v=0.9, lam=0.25,
        latency_ms=0.12, margin=3.5, x=10.0 + i, y=-2.0, z=0.5, speed=40.0 + i * 0.01,
        opponent_distance=25.0, lap=1 + i // 3000, candidate_index=500 if i % 3 == 0 else 0,
        constraint_met=True, fault=None,
    )  # fmt: skip
    row.update(overrides)
    return row
