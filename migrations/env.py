"""Alembic environment: runs revisions on the connection `hcsf db` hands over, or on HCSF_DATABASE_URL."""

from __future__ import annotations

from alembic import context

from hcsf.settings import Settings
from hcsf.store.db import make_engine
from hcsf.store.models import all_models

config = context.config
target_metadata = all_models().metadata  # every table, session tables included


def run_migrations(connection) -> None:
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        render_as_batch=connection.dialect.name == "sqlite",
        transaction_per_migration=True,
    )
    with context.begin_transaction():
        context.run_migrations()


def main() -> None:
    connection = config.attributes.get("connection")
    if connection is not None:
        run_migrations(connection)
        return
    engine = make_engine(Settings().url)
    with engine.connect() as conn:
        run_migrations(conn)
    engine.dispose()


if context.is_offline_mode():
    raise SystemExit("offline (--sql) migrations are not supported; run against a database")
main()
