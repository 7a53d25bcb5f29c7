"""The study row and the protocol tables (sessions, conditions, items) it constrains data with."""

from __future__ import annotations

import secrets

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.store import audit
from hcsf.store.models import Condition, ProtocolSession, QuestionnaireItem, Study


def ensure_study(
    session: Session, protocol: Protocol, actor: str, *, allocation_seed: int | None = None
) -> Study:
    """The study of `protocol`, created on first use; its protocol tables kept in step with the file.

    Sessions, conditions and items that the protocol adds are inserted and changed ones updated;
    one that it removes while data still refers to it is refused, naming it. A study created
    here takes the protocol's allocation seed, else `allocation_seed` (a simulated study's,
    derived from its seed), else a secret random one.
    """
    study = session.get(Study, protocol.study.id)
    sha = protocol.sha256()
    if study is None:
        seed = protocol.study.allocation_seed or allocation_seed or secrets.randbits(31)
        study = Study(
            id=protocol.study.id,
            title=protocol.study.title,
            protocol=protocol.to_json(),
            protocol_sha256=sha,
            allocation_seed=seed,
        )
        session.add(study)
        session.flush()
        audit.record(session, "study_created", actor, study_id=study.id, protocol_sha256=sha)
    elif study.protocol_sha256 == sha:
        return study
    else:
        audit.record(
            session,
            "protocol_changed",
            actor,
            study_id=study.id,
            old_sha256=study.protocol_sha256,
            new_sha256=sha,
        )
        study.protocol, study.protocol_sha256, study.title = (
            protocol.to_json(),
            sha,
            protocol.study.title,
        )
    _sync_protocol_tables(session, protocol)
    return study


def _sync_protocol_tables(session: Session, protocol: Protocol) -> None:
    sid = protocol.study.id
    wanted = {
        ProtocolSession: {
            (s.number,): {"duration_s": s.duration_s, "condition_rule": s.condition}
            for s in protocol.sessions
        },
        Condition: {(c.code,): {"label": c.label, "filter": c.filter} for c in protocol.conditions},
        QuestionnaireItem: {
            (i.id,): {"metric": i.metric, "polarity": i.polarity, "text": i.text}
            for i in protocol.questionnaire.items
        },
    }
    keys = {ProtocolSession: ("number",), Condition: ("code",), QuestionnaireItem: ("item_id",)}
    for model, rows in wanted.items():
        key_cols = keys[model]
        existing = {
            tuple(getattr(r, k) for k in key_cols): r
            for r in session.scalars(select(model).where(model.study_id == sid))
        }
        for key, values in rows.items():
            row = existing.pop(key, None)
            if row is None:
                session.add(model(study_id=sid, **dict(zip(key_cols, key, strict=True)), **values))
            else:
                for name, value in values.items():
                    setattr(row, name, value)
        for key, row in existing.items():
            session.delete(row)
            try:
                session.flush()
            except IntegrityError:
                raise HcsfError(
                    f"the protocol removes {model.__tablename__} {key[0]!r}, but recorded data "
                    "refers to it; keep it in the protocol"
                ) from None
    session.flush()
