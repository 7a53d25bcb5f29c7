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
from hcsf.store.studies import ensure_study

TABLES = {
    "study", "protocol_session", "condition", "questionnaire_item", "participant", "assignment",
    "experimenter", "audit_log", "session_run", "step", "event", "questionnaire_response",
}  # fmt: skip


def _tables(engine) -> set[str]:
    return set(inspect(engine).get_table_names()) - {"alembic_version"}


def test_upgrade_downgrade_round_trip(db_url):
    engine = make_engine(db_url)
    migrate.upgrade(engine)
    assert migrate.current_revision(engine) == migrate.head_revision()
    assert _tables(engine) == TABLES
    migrate.downgrade(engine, "0001")
    assert "step" not in _tables(engine) and "participant" in _tables(engine)
    migrate.downgrade(engine, "base")
    assert _tables(engine) == set() and migrate.current_revision(engine) is None
    migrate.upgrade(engine)
    assert _tables(engine) == TABLES


# SQLite cannot reflect the index on lower(code); PostgreSQL compares it (and test_codes checks it).
@pytest.mark.filterwarnings("ignore:.*expression-based index")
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


def test_a_sqlite_downgrade_keeps_a_backup(sqlite_url, protocol):
    engine = make_engine(sqlite_url)
    migrate.upgrade(engine)
    with transaction(engine) as s:
        add_participant(s, ensure_study(s, protocol, "t").id, "P001", 2, "t")
    backup = migrate.downgrade(engine, "base", confirm=True)
    saved = make_engine(f"sqlite:///{backup}")
    with saved.connect() as conn:
        assert conn.execute(text("SELECT code FROM participant")).scalars().all() == ["P001"]


def test_a_missing_or_empty_database_asks_for_upgrade(tmp_path):
    with pytest.raises(DatabaseError, match=r"no study database at .*hcsf db upgrade"):
        migrate.require_head(make_engine(f"sqlite:///{tmp_path / 'absent.sqlite'}"))
    (tmp_path / "empty.sqlite").touch()
    empty = make_engine(f"sqlite:///{tmp_path / 'empty.sqlite'}")
    with pytest.raises(DatabaseError, match="no schema yet"):
        migrate.require_head(empty)


def test_sqlite_connections_are_safe(sqlite_url):
    engine = make_engine(sqlite_url)
    migrate.upgrade(engine)
    with engine.connect() as conn:
        pragmas = {p: conn.exec_driver_sql(f"PRAGMA {p}").scalar() for p in
                   ("journal_mode", "synchronous", "foreign_keys", "busy_timeout")}  # fmt: skip
    assert pragmas == {
        "journal_mode": "wal",
        "synchronous": 2,
        "foreign_keys": 1,
        "busy_timeout": 60000,
    }
