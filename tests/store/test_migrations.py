"""Alembic owns the schema: round trips, agreement with the models, upgrades that keep data."""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, select, text
from sqlalchemy.exc import IntegrityError

from hcsf.store import migrate
from hcsf.store.db import DatabaseError, make_engine, sqlite_path, transaction
from hcsf.store.models import Participant, Study, all_models
from hcsf.store.participants import add_participant
from hcsf.store.steps import StepWriter
from hcsf.store.studies import ensure_study
from tests.store.helpers import make_run, old_study, step_row

TABLES = {
    "study", "protocol_session", "condition", "questionnaire_item", "participant", "assignment",
    "experimenter", "audit_log", "session_run", "step", "event", "questionnaire_response",
    "login_session", "tablet_token", "answer_tap", "questionnaire_finish",
}  # fmt: skip


def _tables(engine) -> set[str]:
    return set(inspect(engine).get_table_names()) - {"alembic_version"}


def test_upgrade_downgrade_round_trip(db_url):
    engine = make_engine(db_url)
    migrate.upgrade(engine)
    assert migrate.current_revision(engine) == migrate.head_revision() == "0008"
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
        diff = compare_metadata(MigrationContext.configure(conn), all_models().metadata)
    assert diff == []


def test_an_older_database_is_upgraded_keeping_its_rows(db_url, protocol):
    engine = make_engine(db_url)
    migrate.upgrade(engine, "0001")
    with transaction(engine) as s:
        add_participant(s, old_study(s, protocol), "P001", 3, "tester")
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
        study_id = old_study(s, protocol)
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


def _driven_study(engine, protocol) -> None:
    """One participant with a session run of 90 steps: rows that 0002's downgrade would drop."""
    from hcsf.store.steps import StepWriter
    from tests.store.helpers import make_run, step_row

    with transaction(engine) as s:
        ensure_study(s, protocol, "t")
    run = make_run(engine, protocol.study.id)
    with StepWriter(engine, run) as writer:
        for i in range(90):
            writer.append(step_row(i))


def test_a_downgrade_that_drops_rows_is_refused_without_confirm(db_url, protocol):
    engine = make_engine(db_url)
    migrate.upgrade(engine)
    _driven_study(engine, protocol)
    head = migrate.head_revision()
    with pytest.raises(migrate.DowngradeRefused) as refused:
        migrate.downgrade(engine, "0001")
    message = str(refused.value)
    assert (
        "to 0001 would delete session_run (1 rows), step (90 rows); nothing was changed" in message
    )
    assert "rerun with --yes" in message
    if engine.dialect.name == "sqlite":
        assert f"copied to {sqlite_path(engine)}.pre-downgrade-<UTC time>" in message
        assert (
            sorted(p.name for p in sqlite_path(engine).parent.iterdir() if "pre-" in p.name) == []
        )
    else:
        assert "no automatic backup of a PostgreSQL database" in message
    assert migrate.current_revision(engine) == head and {"step", "session_run"} <= _tables(engine)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM step")).scalar() == 90

    backup = migrate.downgrade(engine, "0001", confirm=True)
    assert migrate.current_revision(engine) == "0001" and "step" not in _tables(engine)
    if engine.dialect.name == "sqlite":
        with make_engine(f"sqlite:///{backup}").connect() as conn:
            assert conn.execute(text("SELECT count(*) FROM step")).scalar() == 90
    else:
        assert backup is None


def test_a_downgrade_that_loses_nothing_needs_no_confirm(db_url, protocol):
    engine = make_engine(db_url)
    migrate.upgrade(engine)
    with transaction(engine) as s:
        add_participant(s, ensure_study(s, protocol, "t").id, "P001", 2, "t")
    migrate.downgrade(engine, "0001")  # drops only empty tables: participant rows stay
    with transaction(engine) as s:
        assert [p.code for p in s.query(Participant)] == ["P001"]


def _insert_codes(engine, protocol, codes: list[str]) -> None:
    """Participants written as an older version could (0002 compared codes exactly)."""
    with transaction(engine) as s:
        study_id = old_study(s, protocol)
        s.add_all(Participant(study_id=study_id, code=c, skill=2) for c in codes)


def test_0003_refuses_codes_that_differ_only_by_case_and_lists_them(db_url, protocol):
    engine = make_engine(db_url)
    migrate.upgrade(engine, "0002")
    _insert_codes(engine, protocol, ["P001", "p001", "P002", "x7", "X7", "P003"])
    with pytest.raises(DatabaseError) as refused:
        migrate.upgrade(engine)
    assert "these codes differ only by case: study 'hcsf-racing': P001, p001; study " in str(
        refused.value
    )
    assert "'hcsf-racing': X7, x7. Nothing was changed" in str(refused.value)
    assert migrate.current_revision(engine) == "0002"
    with engine.begin() as conn:
        conn.execute(text("UPDATE participant SET code = 'P101' WHERE code = 'p001'"))
        conn.execute(text("UPDATE participant SET code = 'X8' WHERE code = 'x7'"))
    migrate.upgrade(engine)
    assert migrate.current_revision(engine) == migrate.head_revision()
    with pytest.raises(IntegrityError), transaction(engine) as s:  # the database itself refuses
        s.add(Participant(study_id=protocol.study.id, code="p002", skill=2))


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


def test_0005_adds_the_web_tables_keeping_every_row_and_its_downgrade_guards_logins(
    db_url, protocol
):
    from hcsf.store.accounts import add_experimenter, start_login

    engine = make_engine(db_url)
    migrate.upgrade(engine, "0004")
    with transaction(engine) as s:
        add_participant(s, old_study(s, protocol), "P001", 3, "tester")
    migrate.upgrade(engine, "0005")
    assert {"login_session", "tablet_token"} <= _tables(engine)
    with transaction(engine) as s:
        assert [p.code for p in s.query(Participant)] == ["P001"]
        start_login(s, add_experimenter(s, "alice", "correct horse battery", "tester"))
    with pytest.raises(DatabaseError, match=r"login_session \(1 rows\)"):
        migrate.downgrade(engine, "0004")
    assert migrate.current_revision(engine) == "0005"
    migrate.downgrade(engine, "0004", confirm=True)
    assert migrate.current_revision(engine) == "0004"
    assert not {"login_session", "tablet_token"} & _tables(engine)
    with transaction(engine) as s:
        assert [p.code for p in s.query(Participant)] == ["P001"]


def test_0006_adds_the_tap_tables_keeping_every_row_and_its_downgrade_guards_taps(db_url, protocol):
    from hcsf.store.answers import asked_items

    engine = make_engine(db_url)
    migrate.upgrade(engine, "0005")
    with transaction(engine) as s:
        study_id = old_study(s, protocol)
        add_participant(s, study_id, "P001", 3, "tester")
    migrate.upgrade(engine, "0006")
    assert {"answer_tap", "questionnaire_finish"} <= _tables(engine)
    with transaction(engine) as s:
        assert [p.code for p in s.query(Participant)] == ["P001"]
    _tap_as_0006_stored_it(engine, protocol, asked_items(protocol, 1)[0], 4, None)
    with pytest.raises(DatabaseError, match=r"answer_tap \(1 rows\)"):
        migrate.downgrade(engine, "0005")
    assert migrate.current_revision(engine) == "0006"
    migrate.downgrade(engine, "0005", confirm=True)
    assert not {"answer_tap", "questionnaire_finish"} & _tables(engine)
    with transaction(engine) as s:
        assert [p.code for p in s.query(Participant)] == ["P001"]


def test_the_protocol_source_revision_keeps_each_study_reading_unrecorded(db_url, protocol):
    revision, before = _revision_named("protocol_source")
    engine = make_engine(db_url)
    migrate.upgrade(engine, before)
    with transaction(engine) as s:
        add_participant(s, old_study(s, protocol), "P001", 3, "tester")
    migrate.upgrade(engine, revision)
    with transaction(engine) as s:
        study = s.get(Study, protocol.study.id)
        assert (study.protocol_sha256, study.protocol_source) == (protocol.sha256(), "unrecorded")
        assert [p.code for p in s.query(Participant)] == ["P001"]
    migrate.downgrade(engine, before)  # drops a column, no row: no --yes needed
    assert "protocol_source" not in [c["name"] for c in inspect(engine).get_columns("study")]
    with engine.connect() as conn:
        rows = conn.execute(text("SELECT id, protocol_sha256 FROM study")).all()
    assert [tuple(r) for r in rows] == [(protocol.study.id, protocol.sha256())]


def _tap_as_0006_stored_it(engine, protocol, item, rating, previous, answer_id="tap-00001"):
    """One tap and its answer as revision 0006 wrote them: no device, no instant, no outcome."""
    at = "2026-12-20 10:00:00"
    with engine.begin() as conn:
        person = conn.execute(text("SELECT id FROM participant WHERE code = 'P001'")).scalar()
        keys = {"study": protocol.study.id, "person": person, "item": item, "at": at}
        if previous is None:
            conn.execute(text(
                "INSERT INTO questionnaire_response (study_id, participant_id, session, item_id, "
                "rating, answered_at) VALUES (:study, :person, 1, :item, :rating, :at)"
            ), {**keys, "rating": rating})  # fmt: skip
        conn.execute(text(
            "INSERT INTO answer_tap (answer_id, study_id, participant_id, session, item_id, rating, "
            "previous_rating, tapped_at) VALUES (:id, :study, :person, 1, :item, :rating, :previous, :at)"
        ), {**keys, "id": answer_id, "rating": rating, "previous": previous})  # fmt: skip


def _revision_named(suffix: str) -> tuple[str, str]:
    """The revision, and the one it revises, of the file ending in `suffix` (numbers may be
    renumbered when branches meet, so tests name revisions by what they do)."""
    file = next((migrate.migrations_dir() / "versions").glob(f"*_{suffix}.py"))
    revision = next(r for r in migrate.revision_graph() if file.name.startswith(r))
    return revision, migrate.revision_graph()[revision]


def test_tap_order_gives_existing_taps_sensible_devices_instants_and_outcomes(db_url, protocol):
    from datetime import UTC, datetime

    from hcsf.store.accounts import aware
    from hcsf.store.answers import Tap, asked_items, save_answer
    from hcsf.store.session_models import AnswerTap, QuestionnaireResponse

    revision, before = _revision_named("tap_order")
    engine = make_engine(db_url)
    migrate.upgrade(engine, before)
    with transaction(engine) as s:
        add_participant(s, ensure_study(s, protocol, "tester").id, "P001", 3, "tester")
    item = asked_items(protocol, 1)[0]
    _tap_as_0006_stored_it(engine, protocol, item, 4, None, "tap-00001")
    _tap_as_0006_stored_it(engine, protocol, item, 4, 4, "tap-00002")
    migrate.upgrade(engine, revision)
    at = datetime(2026, 12, 20, 10, tzinfo=UTC)
    with transaction(engine) as s:
        taps = s.scalars(select(AnswerTap).order_by(AnswerTap.answer_id)).all()
        assert [(t.device_id, aware(t.made_at), t.outcome) for t in taps] == [
            ("unrecorded", at, "new"),
            ("unrecorded", at, "unchanged"),
        ]
        assert aware(s.scalars(select(QuestionnaireResponse.made_at)).one()) == at
        older = Tap("dtablet", datetime(2026, 12, 20, 9, tzinfo=UTC))  # made before the kept one
        assert save_answer(s, protocol, protocol.study.id, "P001", 1, item, 2, "tap-00003",
                           "tablet", older).outcome == "older"  # fmt: skip
    migrate.downgrade(engine, before)
    assert "device_id" not in {c["name"] for c in inspect(engine).get_columns("answer_tap")}
    with engine.connect() as conn:
        kept = conn.execute(text("SELECT answer_id, rating FROM answer_tap ORDER BY answer_id"))
        assert [tuple(r) for r in kept] == [("tap-00001", 4), ("tap-00002", 4), ("tap-00003", 2)]
        assert conn.execute(text("SELECT rating FROM questionnaire_response")).scalar() == 4
