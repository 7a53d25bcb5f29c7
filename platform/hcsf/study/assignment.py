"""Concealed, balanced assignment of participants to groups, with an append-only audit trail.

Nothing here previews an allocation: the next arm exists only once `assign`
has stored it. Every allocation and override is one row of the append-only
`assignment` table plus an `audit_log` row, in the same transaction.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.protocol import ASSIGNED, Protocol
from hcsf.store import audit
from hcsf.store.models import Assignment, AuditLog, Participant, Study
from hcsf.store.participants import current_arms, get_participant
from hcsf.study.randomization import ALGORITHMS, Caps, allocate, draw_for


class AssignmentError(HcsfError):
    """An assignment or override is refused."""


def _lock_study(session: Session, study: Study) -> None:
    """Serialise assignments of one study (PostgreSQL row lock; SQLite's BEGIN IMMEDIATE already does)."""
    session.get(Study, study.id, with_for_update=True, populate_existing=True)


@dataclass(frozen=True)
class _Ledger:
    """What the study's assignment rows say, read in one query (each distinct query costs a
    command its SQL compilation: `hcsf assign` runs once per process)."""

    arms: dict[int, str]
    """Participant id → current arm (their latest row), in order of first assignment."""
    history: list[tuple[str, int]]
    """(current arm, skill) of every assigned participant, in order of first assignment."""
    allocations: int
    """Allocation rows so far: the index of the next allocation's draw."""
    next_sequence: int


def _ledger(session: Session, study_id: str) -> _Ledger:
    """The study's assignment rows, in sequence order, summed up."""
    rows = session.execute(
        select(
            Assignment.participant_id,
            Assignment.sequence,
            Assignment.kind,
            Assignment.arm,
            Participant.skill,
        )
        .join(Participant, Participant.id == Assignment.participant_id)
        .where(Assignment.study_id == study_id)
        .order_by(Assignment.sequence)
    ).all()
    arms: dict[int, str] = {}
    skills: dict[int, int] = {}
    for pid, _, _, arm, skill in rows:
        arms[pid] = arm  # a later row replaces the arm and keeps the first row's place
        skills[pid] = skill
    return _Ledger(
        arms=arms,
        history=[(arm, skills[pid]) for pid, arm in arms.items()],
        allocations=sum(kind == "allocation" for _, _, kind, _, _ in rows),
        next_sequence=rows[-1].sequence + 1 if rows else 1,
    )


def _next_sequence(session: Session, study_id: str) -> int:
    last = session.scalar(
        select(func.max(Assignment.sequence)).where(Assignment.study_id == study_id)
    )
    return (last or 0) + 1


def caps_of(protocol: Protocol) -> Caps:
    """The minimization caps the protocol sets."""
    spec = protocol.assignment
    return Caps(size=spec.size_cap, mean_skill=spec.mean_skill_cap, after=spec.cap_after)


def assign(session: Session, protocol: Protocol, study: Study, code: str, actor: str) -> Assignment:
    """Allocate participant `code` to an arm by the protocol's method; refuse a second allocation."""
    _lock_study(session, study)
    participant = get_participant(session, study.id, code)
    ledger = _ledger(session, study.id)
    existing = ledger.arms.get(participant.id)
    if existing is not None:
        raise AssignmentError(f"participant {code!r} is already assigned to {existing!r}")
    spec = protocol.assignment
    k = ledger.allocations
    draw = draw_for(study.allocation_seed, k)
    result = allocate(
        spec.method,
        protocol.condition_codes,
        ledger.history,
        participant.skill,
        draw,
        p_best=spec.p_best,
        caps=caps_of(protocol),
        block_size=spec.block_size,
    )
    row = Assignment(
        study_id=study.id,
        participant_id=participant.id,
        sequence=ledger.next_sequence,
        kind="allocation",
        arm=result.arm,
        algorithm=spec.method,
        algorithm_version=ALGORITHMS[spec.method][1],
        seed=study.allocation_seed,
        covariate=spec.covariate,
        covariate_value=participant.skill,
        imbalance=result.imbalance,
        probability=result.probability,
        draw=result.draw,
        operator=actor,
    )
    session.add(row)
    session.flush()
    audit.record(
        session,
        "assignment",
        actor,
        study_id=study.id,
        participant_id=participant.id,
        assignment_id=row.id,
        arm=row.arm,
        allocation_number=k,
        probabilities=result.probabilities,
    )
    return row


def override(
    session: Session, protocol: Protocol, study: Study, code: str, arm: str, reason: str, actor: str
) -> Assignment:
    """Put participant `code` in `arm` by hand, with a reason; refused once they drove that arm."""
    from hcsf.store.session_models import SessionRun  # mapped only when an override needs it

    if not reason.strip():
        raise AssignmentError("an override needs a reason (--reason)")
    _lock_study(session, study)
    protocol.condition(arm)
    participant = get_participant(session, study.id, code)
    previous = current_arms(session, study.id).get(participant.id)
    if previous == arm:
        raise AssignmentError(f"participant {code!r} is already in {arm!r}")
    assigned_sessions = [s.number for s in protocol.sessions if s.condition == ASSIGNED]
    started = session.scalar(
        select(func.count()).where(
            SessionRun.participant_id == participant.id, SessionRun.session.in_(assigned_sessions)
        )
    )
    if started:
        raise AssignmentError(
            f"participant {code!r} has already driven an assisted session; the group cannot change"
        )
    row = Assignment(
        study_id=study.id,
        participant_id=participant.id,
        sequence=_next_sequence(session, study.id),
        kind="override",
        arm=arm,
        algorithm="manual",
        algorithm_version="1",
        covariate=protocol.assignment.covariate,
        covariate_value=participant.skill,
        reason=reason.strip(),
        operator=actor,
    )
    session.add(row)
    session.flush()
    audit.record(
        session,
        "assignment_override",
        actor,
        study_id=study.id,
        participant_id=participant.id,
        assignment_id=row.id,
        previous_arm=previous,
        arm=arm,
        reason=reason.strip(),
    )
    return row


AUDIT_ACTIONS = {"allocation": "assignment", "override": "assignment_override"}
"""The audit action that every assignment row of each kind is written with."""


def verify_allocations(session: Session, protocol: Protocol, study: Study) -> list[str]:
    """Every disagreement, one line each naming the participant: allocations that do not replay
    from the seed, and assignment rows without their audit row or audit rows without theirs."""
    rows = session.scalars(
        select(Assignment).where(Assignment.study_id == study.id).order_by(Assignment.sequence)
    ).all()
    people = session.execute(
        select(Participant.id, Participant.code, Participant.skill).where(
            Participant.study_id == study.id
        )
    ).all()
    codes = {pid: code for pid, code, _ in people}
    skills = {pid: skill for pid, _, skill in people}
    return _replay_problems(rows, protocol, skills, codes) + _audit_problems(
        session, study, rows, codes
    )


def _who(codes: dict[int, str], participant_id: int | None) -> str:
    return codes.get(participant_id, f"participant #{participant_id}")  # type: ignore[arg-type]


def _replay_problems(
    rows: list[Assignment], protocol: Protocol, skills: dict[int, int], codes: dict[int, str]
) -> list[str]:
    """One line per stored allocation that the seed and the rows before it do not reproduce."""
    order: list[int] = []
    arms: dict[int, str] = {}
    problems: list[str] = []
    k = 0
    for row in rows:
        if row.kind == "allocation":
            history = [(arms[p], skills[p]) for p in order]
            draw = draw_for(row.seed, k)
            who = _who(codes, row.participant_id)
            try:
                again = allocate(
                    row.algorithm,
                    protocol.condition_codes,
                    history,
                    skills[row.participant_id],
                    draw,
                    p_best=protocol.assignment.p_best,
                    caps=caps_of(protocol),
                    block_size=protocol.assignment.block_size,
                    version=row.algorithm_version,
                )
            except (ValueError, KeyError) as err:
                problems.append(f"{who}: allocation {row.sequence}: cannot replay: {err}")
            else:
                if again.arm != row.arm or abs(draw - (row.draw or 0.0)) > 1e-12:
                    problems.append(
                        f"{who}: allocation {row.sequence}: stored {row.arm!r}, "
                        f"replay gives {again.arm!r}"
                    )
            k += 1
        if row.participant_id not in arms:
            order.append(row.participant_id)
        arms[row.participant_id] = row.arm
    return problems


def _audit_problems(
    session: Session, study: Study, rows: list[Assignment], codes: dict[int, str]
) -> list[str]:
    """Assignment rows and their audit rows, matched one to one by assignment id."""
    audits = session.scalars(
        select(AuditLog)
        .where(AuditLog.study_id == study.id, AuditLog.action.in_(AUDIT_ACTIONS.values()))
        .order_by(AuditLog.id)
    ).all()
    by_id = {row.id: row for row in rows}
    problems: list[str] = []
    seen: set[int] = set()
    for audit_row in audits:
        ref = (audit_row.detail or {}).get("assignment_id")
        who = _who(codes, audit_row.participant_id)
        row = by_id.get(ref)
        kind = "allocation" if audit_row.action == "assignment" else "override"
        if row is None or ref in seen:
            problems.append(
                f"{who}: the audit log (row {audit_row.id}) records an {kind} to "
                f"{(audit_row.detail or {}).get('arm')!r} that the assignment table does not hold "
                "(deleted?)"
            )
            continue
        seen.add(ref)
        if (
            AUDIT_ACTIONS[row.kind] != audit_row.action
            or row.arm != (audit_row.detail or {}).get("arm")
            or row.participant_id != audit_row.participant_id
        ):
            problems.append(
                f"{who}: {row.kind} {row.sequence} stores {_who(codes, row.participant_id)} in "
                f"{row.arm!r}, its audit row {audit_row.id} says {kind} to "
                f"{(audit_row.detail or {}).get('arm')!r}"
            )
    for row in rows:
        if row.id not in seen:
            problems.append(
                f"{_who(codes, row.participant_id)}: {row.kind} {row.sequence} to {row.arm!r} has "
                "no audit row (added outside hcsf?)"
            )
    return problems
