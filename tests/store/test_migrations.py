"""Alembic owns the schema: round trips, agreement with the models, upgrades that keep data."""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, text

from hcsf.store import migrate
from hcsf.store.db import DatabaseError, make_engine, transaction
from hcsf.store.models import Base, Participant
from hcsf.store.participants import add_participant
from hcsf.store.steps import StepWriter
from hcsf.store.studies import ensure_study
from tests.store.helpers import make_run, step_row

TABLES = {
    "study", "protocol_session", "condition", "questionnaire_item", "participant", "assignment",
    "experimenter", "audit_log", "session_run", "step", "event", "questionnaire_response",
}  # fmt: skip


def _tables(engine) -> set[str]:
    return set(inspect(engine).get_table_names()) - {"alembic_version"}


def test_upgrade_downgrade_round_trip(db_url):
    engine = make_engine(db_url)
    migrate.upgrade(engine)
    assert migrate.current_revision(engine) == migrate.head_revision() == "0004"
    assert _tables(engine) == TABLES
    migrate.downgrade(engine, "0001")
    assert "step" not in _tables(engine) and "participant" in _tables(engine)
    migrate.downgrade(engine, "base")
    assert _tables(engine) == set() and migrate.current_revision(engine) is None
    migrate.upgrade(engine)
    assert _tables(engine) == TABLES


def test_models_match_the_migrated_schema(engine):
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    assert diff == []


def test_an_older_database_is_upgraded_keeping_its_rows(db_url, protocol):
    engine = make_engine(db_url)
    migrate.upgrade(engine, "0001")
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "tester")
        add_participant(s, study.id, "P001", 3, "tester")
    with pytest.raises(DatabaseError, match=r"revision 0001.*hcsf db upgrade"):
        migrate.require_head(engine)
    migrate.upgrade(engine)
    migrate.require_head(engine)
    with transaction(engine) as s:
        assert [(p.code, p.skill) for p in s.query(Participant)] == [("P001", 3)]


DECISION_COLUMNS = ("candidate_index", "constraint_met", "fault")
OLD_STEP = (
    "session_run_id, step, t, human_steer, human_throttle, human_brake, steer, throttle, brake, "
    "intervened, q_human, v, lam, latency_ms, margin, x, y, z, speed, opponent_distance, lap"
)


def _step_columns(engine) -> list[str]:
    return [c["name"] for c in inspect(engine).get_columns("step")]


def test_steps_recorded_before_0004_are_kept_with_empty_decision_fields(db_url, protocol):
    engine = make_engine(db_url)
    migrate.upgrade(engine, "0002")
    with transaction(engine) as s:
        study_id = ensure_study(s, protocol, "tester").id
    run_id = make_run(engine, study_id)
    marks = ", ".join(f":{c}" for c in OLD_STEP.split(", "))
    with engine.begin() as conn:  # as a 0002 database holds them: without the decision columns
        conn.execute(
            text(f"INSERT INTO step ({OLD_STEP}) VALUES ({marks})"),
            [{**step_row(i), "session_run_id": run_id} for i in range(3)],
        )
    assert not set(DECISION_COLUMNS) & set(_step_columns(engine))
    migrate.upgrade(engine)
    assert _step_columns(engine)[-3:] == list(DECISION_COLUMNS)
    with StepWriter(engine, run_id) as writer:
        writer.append(step_row(3, candidate_index=7, constraint_met=False, fault="overflow"))
    with engine.connect() as conn:
        rows = conn.execute(
            text("SELECT step, lam, candidate_index, constraint_met, fault FROM step ORDER BY step")
        ).all()
    assert [tuple(r) for r in rows] == [
        (0, 0.25, None, None, None),
        (1, 0.25, None, None, None),
        (2, 0.25, None, None, None),
        (3, 0.25, 7, False, "overflow"),
    ]
    migrate.downgrade(engine, "0002")
    assert _step_columns(engine) == OLD_STEP.split(", ")
    with engine.connect() as conn:
        kept = conn.execute(text("SELECT step, margin FROM step ORDER BY step")).all()
    assert [tuple(r) for r in kept] == [(i, 3.5) for i in range(4)]


def test_a_sqlite_downgrade_keeps_a_backup(sqlite_url, protocol):
    engine = make_engine(sqlite_url)
    migrate.upgrade(engine)
    with transaction(engine) as s:
        add_participant(s, ensure_study(s, protocol, "t").id, "P001", 2, "t")
    backup = migrate.downgrade(engine, "base")
    saved = make_engine(f"sqlite:///{backup}")
    with saved.connect() as conn:
        assert conn.execute(text("SELECT code FROM participant")).scalars().all() == ["P001"]


def test_a_missing_or_empty_database_asks_for_upgrade(tmp_path):
    with pytest.raises(DatabaseError, match=r"no study database at .*hcsf db upgrade"):
        migrate.require_head(make_engine(f"sqlite:///{tmp_path / 'absent.sqlite'}"))
    empty = make_engine(f"sqlite:///{tmp_path / 'empty.sqlite'}")
    with empty.connect() as conn:
        conn.execute(text("SELECT 1"))
    with pytest.raises(DatabaseError, match="no schema yet"):
        migrate.require_head(empty)


def test_sqlite_connections_are_safe(sqlite_url):
    engine = make_engine(sqlite_url)
    with engine.connect() as conn:
        pragmas = {p: conn.exec_driver_sql(f"PRAGMA {p}").scalar() for p in
                   ("journal_mode", "synchronous", "foreign_keys", "busy_timeout")}  # fmt: skip
    assert pragmas == {
        "journal_mode": "wal",
        "synchronous": 2,
        "foreign_keys": 1,
        "busy_timeout": 10000,
    }
