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
    assert migrate.current_revision(engine) == migrate.head_revision() == "0002"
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


def test_the_cheap_revision_check_agrees_with_alembic(db_url):
    """`require_head` reads alembic_version and the revision headers without Alembic: the same
    answers as Alembic's ScriptDirectory and MigrationContext, at every revision."""
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    config = Config()
    config.set_main_option("script_location", str(migrate.migrations_dir()))
    assert migrate.head_revision() == ScriptDirectory.from_config(config).get_current_head()
    engine = make_engine(db_url)
    for revision in ("0001", "head", "base"):
        if revision == "base":
            migrate.downgrade(engine, "base")
        else:
            migrate.upgrade(engine, revision)
        with engine.connect() as conn:
            expected = MigrationContext.configure(conn).get_current_revision()
        assert migrate.current_revision(engine) == expected
    assert expected is None
    engine.dispose()


def test_revision_files_with_two_heads_are_refused(tmp_path, monkeypatch):
    versions = tmp_path / "versions"
    versions.mkdir()
    for name in ("0001_core.py", "0002_sessions.py"):
        (versions / name).write_text(
            (migrate.migrations_dir() / "versions" / name).read_text(), encoding="utf-8"
        )
    (versions / "0003_branch.py").write_text(
        'revision: str = "0003"\ndown_revision = "0001"\n', encoding="utf-8"
    )
    monkeypatch.setattr(migrate, "migrations_dir", lambda: tmp_path)
    assert migrate.revision_graph() == {"0001": None, "0002": "0001", "0003": "0001"}
    with pytest.raises(DatabaseError, match=r"2 heads \(0002, 0003\)"):
        migrate.head_revision()
