"""What every entry point needs, built one way: settings, and from them the protocol and an engine.

The CLI builds one `AppContext` per invocation; the web app will build one when it starts
and hand it to its routes with FastAPI's ``Depends``. The protocol and the engine are made
on first use, so a command that needs neither pays for neither (nor for their imports).
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

from hcsf.settings import Settings

if TYPE_CHECKING:
    from sqlalchemy import Engine

    from hcsf.protocol import Protocol


def settings_from(
    database_url: str | None = None, protocol_dir: Path | None = None, operator: str | None = None
) -> Settings:
    """Settings from the environment (HCSF_*), where a value given here (a command-line
    option, say) wins; None leaves the environment's or the default."""
    given = {"database_url": database_url, "protocol_dir": protocol_dir, "operator": operator}
    return Settings(**{key: value for key, value in given.items() if value is not None})


class AppContext:
    """Settings, and lazily the protocol they name and an engine on their database.

    Example::

        ctx = AppContext(settings_from(database_url="sqlite:///study.sqlite"))
        ctx.protocol.study.id   # 'hcsf-racing': loaded and validated on first use
        ctx.ready_engine()      # DatabaseError unless the database is at the newest revision
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings

    @cached_property
    def protocol(self) -> Protocol:
        """The study protocol of ``settings.protocol_dir`` (else the default), validated."""
        from hcsf.protocol import load_protocol

        return load_protocol(self.settings.protocol_dir)

    @cached_property
    def engine(self) -> Engine:
        """An engine on ``settings.url``, whatever revision its schema is at (for `hcsf db`)."""
        from hcsf.store.db import make_engine

        return make_engine(self.settings.url)

    def ready_engine(self) -> Engine:
        """The engine, once its database is known to exist at the newest revision (else a
        `DatabaseError` saying what to run)."""
        from hcsf.store.migrate import require_head

        require_head(self.engine)
        return self.engine

    def close(self) -> None:
        """Release the engine's pooled connections, if an engine was made."""
        engine = self.__dict__.pop("engine", None)
        if engine is not None:
            engine.dispose()
