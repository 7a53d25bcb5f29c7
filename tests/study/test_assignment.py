"""Assignment in the database: concealed, audited, overridable with a reason, replayable."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from hcsf.store.db import transaction
from hcsf.store.models import Assignment, AuditLog
from hcsf.store.participants import add_participant, get_participant, list_participants
from hcsf.store.session_models import SessionRun
from hcsf.store.studies import ensure_study
from hcsf.study import assignment
from hcsf.study.assignment import AssignmentError, assign, override, verify_allocations
from hcsf.study.randomization import MINIMIZATION_VERSION, minimization


@pytest.fixture
def registered(engine, protocol):
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "tester")
        for i, skill in enumerate([1, 2, 2, 3, 2, 1, 2, 4, 2, 3, 2, 1], start=1):
            add_participant(s, study.id, f"P{i:03d}", skill, "tester")
    return study.id


def test_each_allocation_is_an_audited_row(engine, protocol, registered):
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "op")
        row = assign(s, protocol, study, "P001", "op")
    with transaction(engine) as s:
        stored = s.scalars(select(Assignment)).one()
        audit = s.scalars(select(AuditLog).where(AuditLog.action == "assignment")).one()
    assert stored.arm == row.arm in protocol.condition_codes
    assert (stored.kind, stored.algorithm, stored.covariate, stored.covariate_value) == (
        "allocation", "minimization", "skill", 1)  # fmt: skip
    assert stored.seed == study.allocation_seed and 0 <= stored.draw < 1
    assert stored.probability == pytest.approx(1 / 3) and set(stored.imbalance) == set(
        protocol.condition_codes
    )
    assert stored.operator == "op" and stored.created_at is not None
    assert (
        audit.detail["assignment_id"] == stored.id and audit.participant_id == stored.participant_id
    )


def test_a_second_allocation_is_refused_and_changes_nothing(engine, protocol, registered):
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "op")
        first = assign(s, protocol, study, "P001", "op").arm
    with (
        pytest.raises(AssignmentError, match=f"already assigned to '{first}'"),
        transaction(engine) as s,
    ):
        assign(s, protocol, ensure_study(s, protocol, "op"), "P001", "op")
    with transaction(engine) as s:
        assert len(s.scalars(select(Assignment)).all()) == 1


def test_override_needs_a_reason_and_is_audited(engine, protocol, registered):
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "op")
        arm = assign(s, protocol, study, "P002", "op").arm
        other = next(c for c in protocol.condition_codes if c != arm)
        with pytest.raises(AssignmentError, match="needs a reason"):
            override(s, protocol, study, "P002", other, "  ", "op")
        override(s, protocol, study, "P002", other, "came with a friend in that group", "lead")
    with transaction(engine) as s:
        rows = list_participants(s, registered)
        audit = s.scalars(select(AuditLog).where(AuditLog.action == "assignment_override")).one()
    assert next(r.group for r in rows if r.code == "P002") == other
    assert audit.detail == {"assignment_id": 2, "previous_arm": arm, "arm": other,
                            "reason": "came with a friend in that group"}  # fmt: skip


def test_no_override_after_the_assisted_session_started(engine, protocol, registered):
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "op")
        arm = assign(s, protocol, study, "P003", "op").arm
        p = get_participant(s, study.id, "P003")
        s.add(
            SessionRun(
                study_id=study.id, participant_id=p.id, session=2, condition=arm, rig="embedded"
            )
        )
    other = next(c for c in protocol.condition_codes if c != arm)
    with (
        pytest.raises(AssignmentError, match="already driven an assisted session"),
        transaction(engine) as s,
    ):
        override(s, protocol, ensure_study(s, protocol, "op"), "P003", other, "mistake", "op")


def test_every_allocation_replays_from_the_stored_seed(engine, protocol, registered):
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "op")
        for i in range(1, 13):
            assign(s, protocol, study, f"P{i:03d}", "op")
            if i == 6:
                arm = list_participants(s, study.id)[0].group
                other = next(c for c in protocol.condition_codes if c != arm)
                override(s, protocol, study, "P001", other, "protocol deviation", "op")
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "op")
        assert verify_allocations(s, protocol, study) == []
        sizes = [
            sum(1 for r in list_participants(s, study.id) if r.group == c)
            for c in protocol.condition_codes
        ]
    assert sum(sizes) == 12 and max(sizes) - min(sizes) <= 2


def test_stored_allocations_replay_under_their_own_algorithm_version(
    engine, protocol, registered, monkeypatch
):
    def assign_as(version: str, code: str) -> None:
        # What a build that wrote `version` stored (the table is append-only).
        monkeypatch.setitem(assignment.ALGORITHMS, "minimization", (minimization, version))
        with transaction(engine) as s:
            assign(s, protocol, ensure_study(s, protocol, "op"), code, "op")

    for i in range(1, 5):
        assign_as("1", f"P{i:03d}")
    assign_as("9", "P005")
    monkeypatch.undo()
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "op")
        assign(s, protocol, study, "P006", "op")
        versions = [r.algorithm_version for r in s.scalars(select(Assignment)).all()]
        problems = verify_allocations(s, protocol, study)
    assert versions == ["1"] * 4 + ["9", MINIMIZATION_VERSION]
    assert problems == ["P005: allocation 5: cannot replay: unknown minimization version '9'"]


def test_assigning_an_unknown_participant_names_them(engine, protocol, registered):
    with pytest.raises(Exception, match="no participant 'P999'"), transaction(engine) as s:
        assign(s, protocol, ensure_study(s, protocol, "op"), "P999", "op")


def test_concurrent_assignments_queue_and_stay_consistent(engine, protocol, registered):
    """Two rigs assigning at once: each allocation sees the other's; sequences stay unique."""
    import threading

    errors: list[BaseException] = []

    def worker(codes: list[str]) -> None:
        try:
            for code in codes:
                with transaction(engine) as s:
                    assign(s, protocol, ensure_study(s, protocol, "op"), code, "op")
        except BaseException as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [
        threading.Thread(target=worker, args=([f"P{i:03d}" for i in range(k, 13, 2)],))
        for k in (1, 2)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    with transaction(engine) as s:
        rows = s.scalars(select(Assignment).order_by(Assignment.sequence)).all()
        study = ensure_study(s, protocol, "op")
        assert [r.sequence for r in rows] == list(range(1, 13))
        assert verify_allocations(s, protocol, study) == []


def _drop_append_only_trigger(engine, verb: str) -> None:
    """What anyone holding the file (or the database's owner) can do."""
    with engine.begin() as conn:
        if engine.dialect.name == "sqlite":
            conn.exec_driver_sql(f"DROP TRIGGER assignment_no_{verb}")
        else:
            conn.exec_driver_sql("DROP TRIGGER assignment_append_only ON assignment")


def _assign_all(engine, protocol, codes: list[str]) -> None:
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "op")
        for code in codes:
            assign(s, protocol, study, code, "op")


def _verify(engine, protocol) -> list[str]:
    with transaction(engine) as s:
        return verify_allocations(s, protocol, ensure_study(s, protocol, "op"))


def test_verify_reports_a_deleted_allocation_by_participant(engine, protocol, registered):
    _assign_all(engine, protocol, [f"P{i:03d}" for i in range(1, 7)])
    _drop_append_only_trigger(engine, "delete")
    with engine.begin() as conn:
        conn.exec_driver_sql("DELETE FROM assignment WHERE sequence = 6")
    problems = _verify(engine, protocol)
    assert len(problems) == 1
    assert problems[0].startswith("P006: the audit log (row ")
    assert "that the assignment table does not hold (deleted?)" in problems[0]


def test_verify_reports_an_added_allocation_and_every_one_that_does_not_replay(
    engine, protocol, registered
):
    _assign_all(engine, protocol, [f"P{i:03d}" for i in range(1, 7)])
    with transaction(engine) as s:  # written straight into the table, not through assign()
        study = ensure_study(s, protocol, "op")
        template = s.scalars(select(Assignment).where(Assignment.sequence == 1)).one()
        for seq, code in ((7, "P007"), (8, "P008")):
            wrong = next(c for c in protocol.condition_codes if c != template.arm)
            s.add(Assignment(
                study_id=study.id, participant_id=get_participant(s, study.id, code).id,
                sequence=seq, kind="allocation", arm=wrong, algorithm=template.algorithm,
                algorithm_version=template.algorithm_version, seed=template.seed,
                covariate="skill", covariate_value=2, draw=0.999, operator="intruder",
            ))  # fmt: skip
    problems = _verify(engine, protocol)
    replay = [p for p in problems if "replay gives" in p]
    unaudited = [p for p in problems if p.endswith("has no audit row (added outside hcsf?)")]
    assert [p.split(":")[0] for p in replay] == ["P007", "P008"]  # every one, not only the first
    assert [p.split(":")[0] for p in unaudited] == ["P007", "P008"]
    assert len(problems) == 4
