"""`transaction` and `read_only`: one session factory per engine, made once, never shared
between databases."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import text

from hcsf.store import migrate
from hcsf.store.db import make_engine, read_only, transaction


def test_each_engine_reaches_its_own_database_through_both_kinds_of_session(tmp_path: Path):
    engines = [make_engine(f"sqlite:///{tmp_path / f'{name}.sqlite'}") for name in "ab"]
    try:
        for engine in engines:
            migrate.upgrade(engine)
        for k, engine in enumerate(engines):
            with transaction(engine) as s:
                s.execute(text("INSERT INTO audit_log (at, actor, action, detail) "
                               "VALUES ('2026-12-16 00:00:00', :actor, 'test', '{}')"),
                          {"actor": f"engine-{k}"})  # fmt: skip
        for k, engine in enumerate(engines):
            for session in (transaction, read_only):
                with session(engine) as s:
                    actors = s.scalars(text("SELECT actor FROM audit_log WHERE action = 'test'"))
                    assert list(actors) == [f"engine-{k}"]
    finally:
        for engine in engines:
            engine.dispose()


def test_a_read_only_session_reads_a_snapshot_that_a_writer_does_not_wait_for(tmp_path: Path):
    engine = make_engine(f"sqlite:///{tmp_path / 'study.sqlite'}")
    count = text("SELECT count(*) FROM audit_log WHERE action = 'test'")
    try:
        migrate.upgrade(engine)
        for n in range(2):  # the second time through the factories the first time made
            with read_only(engine) as reader:
                assert reader.scalar(count) == n
                with transaction(engine) as writer:  # not blocked by the open reader
                    writer.execute(text("INSERT INTO audit_log (at, actor, action, detail) "
                                        "VALUES ('2026-12-16 00:00:00', 't', 'test', '{}')"))  # fmt: skip
                assert reader.scalar(count) == n  # still its snapshot
        with read_only(engine) as s:
            assert s.scalar(count) == 2
    finally:
        engine.dispose()
