"""The study row, the protocol it is pinned to, and the protocol tables (sessions, conditions,
items) it constrains data with.

A study is pinned to the protocol it was created with: its JSON, sha256 and source (the
folder it was read from, or "packaged"). While the study has no participants it follows the
protocol it is given (each change an audit row); once it has one, a different protocol is
refused (`ProtocolMismatch`) until the experimenter adopts it (`adopt_protocol`, audited).
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol, fingerprint, folder_of, stored_protocol
from hcsf.store import audit
from hcsf.store.models import Condition, Participant, ProtocolSession, QuestionnaireItem, Study


class ProtocolMismatch(HcsfError):
    """A protocol other than the one a study with participants is pinned to."""


@dataclass(frozen=True)
class Adoption:
    """What `adopt_protocol` changed: the study, the fingerprints and sources before and after."""

    study_id: str
    participants: int
    old_sha256: str | None
    old_source: str | None
    new_sha256: str
    new_source: str
    changed: bool
    """Whether the pin was written: another fingerprint, or a stored copy that no longer
    matches its own fingerprint (edited in the database) repaired."""


@dataclass(frozen=True)
class Pin:
    """A study in the database and the protocol it is pinned to (read, then detached)."""

    study_id: str
    sha256: str
    source: str
    protocol: dict
    participants: int


def study_pins(session: Session) -> list[Pin]:
    """Every study in the database with its pinned protocol and its number of participants."""
    counts = dict(
        session.execute(
            select(Participant.study_id, func.count()).group_by(Participant.study_id)
        ).all()
    )
    return [
        Pin(s.id, s.protocol_sha256, s.protocol_source, s.protocol, counts.get(s.id, 0))
        for s in session.scalars(select(Study).order_by(Study.id))
    ]


def pinned_sha256(session: Session, study_id: str) -> str | None:
    """The fingerprint of the protocol the study is pinned to (None: no such study yet)."""
    return session.scalar(select(Study.protocol_sha256).where(Study.id == study_id))


def participant_count(session: Session, study_id: str) -> int:
    """How many participants the study has registered."""
    query = select(func.count()).select_from(Participant).where(Participant.study_id == study_id)
    return session.scalar(query) or 0


def pinned_protocol(pin: Pin) -> Protocol:
    """The protocol a study is pinned to, rebuilt from its row, validated and checked against
    the fingerprint stored beside it."""
    protocol = stored_protocol(pin.protocol, pin.source)
    if protocol.sha256() != pin.sha256:
        raise HcsfError(
            f"the protocol stored with study {pin.study_id!r} no longer matches its fingerprint "
            f"{fingerprint(pin.sha256)} in this version of hcsf; pin the study again with "
            f"`hcsf protocol adopt {folder_of(pin.source)} --yes`"
        )
    return protocol


def mismatch_message(pin: Pin, protocol: Protocol) -> str:
    """One line naming both fingerprints, where each came from, and what to do."""
    return (
        f"study {pin.study_id!r} ({pin.participants} participants) is pinned to protocol "
        f"{fingerprint(pin.sha256)} (from {pin.source}), but protocol "
        f"{fingerprint(protocol.sha256())} (from {protocol.source}) was loaded; refused, nothing "
        f"was changed: to change the study's protocol run `hcsf protocol adopt "
        f"{folder_of(protocol.source)} --yes`, else leave out --protocol and HCSF_PROTOCOL_DIR to use the "
        "pinned one"
    )


def refuse_other_protocol(pin: Pin | None, protocol: Protocol) -> None:
    """Refuse `protocol` for a study with participants that is pinned to another one."""
    if pin is not None and pin.participants and pin.sha256 != protocol.sha256():
        raise ProtocolMismatch(mismatch_message(pin, protocol))


def _pin_of(session: Session, study: Study) -> Pin:
    return Pin(study.id, study.protocol_sha256, study.protocol_source, study.protocol,
               participant_count(session, study.id))  # fmt: skip


def ensure_study(
    session: Session, protocol: Protocol, actor: str, *, allocation_seed: int | None = None
) -> Study:
    """The study of `protocol`, created on first use and pinned to it; its protocol tables kept
    in step with the protocol.

    A study without participants follows a changed protocol (a `protocol_changed` audit row);
    one with participants refuses it (`ProtocolMismatch`): only `adopt_protocol` changes it.
    Sessions, conditions and items that the protocol adds are inserted and changed ones
    updated; one that it removes while data still refers to it is refused, naming it. A study
    created here takes the protocol's allocation seed, else `allocation_seed` (a simulated
    study's, derived from its seed), else a secret random one.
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
            protocol_source=protocol.source,
            allocation_seed=seed,
        )
        session.add(study)
        session.flush()
        audit.record(session, "study_created", actor, study_id=study.id, protocol_sha256=sha,
                     source=protocol.source)  # fmt: skip
    elif study.protocol_sha256 == sha:
        return study
    else:
        refuse_other_protocol(_pin_of(session, study), protocol)
        audit.record(session, "protocol_changed", actor, study_id=study.id,
                     old_sha256=study.protocol_sha256, new_sha256=sha,
                     old_source=study.protocol_source, source=protocol.source)  # fmt: skip
        _pin(study, protocol)
    sync_protocol_tables(session, protocol)
    return study


def adopt_protocol(session: Session, protocol: Protocol, actor: str) -> Adoption:
    """Pin the study of `protocol` to it, participants or not: the experimenter's explicit act,
    one `protocol_adopted` audit row (old and new fingerprint and source). The protocol tables
    follow; a removal that recorded data refers to is refused and nothing changes."""
    study = session.get(Study, protocol.study.id)
    if study is None:
        study = ensure_study(session, protocol, actor)
        return Adoption(study.id, 0, None, None, study.protocol_sha256, study.protocol_source,
                        changed=True)  # fmt: skip
    participants = participant_count(session, study.id)
    changed = study.protocol_sha256 != protocol.sha256() or study.protocol != protocol.to_json()
    adoption = Adoption(study.id, participants, study.protocol_sha256, study.protocol_source,
                        protocol.sha256(), protocol.source, changed)  # fmt: skip
    if not changed:
        return adoption
    audit.record(session, "protocol_adopted", actor, study_id=study.id,
                 old_sha256=adoption.old_sha256, new_sha256=adoption.new_sha256,
                 old_source=adoption.old_source, source=adoption.new_source,
                 participants=participants)  # fmt: skip
    _pin(study, protocol)
    sync_protocol_tables(session, protocol)
    return adoption


def _pin(study: Study, protocol: Protocol) -> None:
    study.protocol, study.protocol_sha256 = protocol.to_json(), protocol.sha256()
    study.protocol_source, study.title = protocol.source, protocol.study.title


def sync_protocol_tables(session: Session, protocol: Protocol) -> None:
    """Insert, update and delete the sessions, conditions and items rows to match `protocol`."""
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
