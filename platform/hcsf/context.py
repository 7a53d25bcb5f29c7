"""What every entry point needs, built one way: settings, and from them the protocol and an engine.

The CLI builds one `AppContext` per invocation; the web app builds one when it starts and
hands it to its routes with FastAPI's ``Depends``. The protocol and the engine are made on
first use, so a command that needs neither pays for neither (nor for their imports).

Which protocol is in use (docs/protocol-format.md): the folder of ``--protocol`` /
HCSF_PROTOCOL_DIR when one is named, else the copy pinned to the study in the database, else
(a fresh database) the protocol shipped in the package. A named folder that differs from the
pin of a study with participants is refused (`ProtocolMismatch`); nothing is ever read from
the working directory.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from hcsf.settings import Settings

if TYPE_CHECKING:
    from sqlalchemy import Engine

    from hcsf.protocol import Protocol
    from hcsf.store.studies import Pin


def settings_from(
    database_url: str | None = None, protocol_dir: Path | None = None, operator: str | None = None
) -> Settings:
    """Settings from the environment (HCSF_*), where a value given here (a command-line
    option, say) wins; None leaves the environment's or the default."""
    given = {"database_url": database_url, "protocol_dir": protocol_dir, "operator": operator}
    return Settings(**{key: value for key, value in given.items() if value is not None})


@dataclass(frozen=True)
class ProtocolInUse:
    """The protocol an entry point works with, how it was chosen, and the study's pin (None
    when the database does not hold its study yet)."""

    protocol: Protocol
    chosen_by: Literal["folder", "pinned", "packaged"]
    pin: Pin | None

    def describe(self) -> str:
        """One line: which protocol is in use, its fingerprint, and how it stands to the pin."""
        from hcsf.protocol import fingerprint

        p, pin = self.protocol, self.pin
        how = {
            "folder": f"the folder named by --protocol / HCSF_PROTOCOL_DIR ({p.source})",
            "pinned": f"the copy pinned to study {p.study.id!r} in the database (from {p.source})",
            "packaged": f"the protocol shipped in the package ({p.source}): no study in the "
            "database yet",
        }[self.chosen_by]
        if pin is None:
            state = "not pinned yet (the first command that writes the study pins it)"
        elif pin.sha256 == p.sha256():
            state = f"the study's pinned protocol ({pin.participants} participants)"
        else:
            state = (
                f"differs from the study's pin {fingerprint(pin.sha256)} (from {pin.source}), "
                "which it replaces at the next write: the study has no participants yet"
            )
        return f"protocol {p.study.id} {p.sha256()} in use: {how}; {state}"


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
        """The protocol in use (see `protocol_in_use`), validated."""
        return self.protocol_in_use.protocol

    @cached_property
    def protocol_in_use(self) -> ProtocolInUse:
        """The protocol of ``settings.protocol_dir``, else the study's pinned copy, else the
        packaged one; a folder that differs from the pin of a study with participants is
        refused (`ProtocolMismatch`), as is a choice among several studies with no folder."""
        from hcsf.protocol import ProtocolError, load_protocol, packaged_protocol_dir
        from hcsf.store.studies import pinned_protocol, refuse_other_protocol

        folder = self.settings.protocol_dir
        if folder is not None:
            protocol = load_protocol(folder)  # validated before the database is read
            pin = next((p for p in self.stored_pins() if p.study_id == protocol.study.id), None)
            refuse_other_protocol(pin, protocol)
            return ProtocolInUse(protocol, "folder", pin)
        pins = self.stored_pins()
        if len(pins) > 1:
            raise ProtocolError(
                f"the database holds {len(pins)} studies ({', '.join(p.study_id for p in pins)})"
                ": name the protocol of the one to work on with --protocol or HCSF_PROTOCOL_DIR"
            )
        if pins:
            return ProtocolInUse(pinned_protocol(pins[0]), "pinned", pins[0])
        return ProtocolInUse(load_protocol(packaged_protocol_dir()), "packaged", None)

    def follow_pin(self) -> None:
        """Choose the protocol again if the study's pin changed since it was chosen (someone
        adopted another protocol while a server ran): the new pin when no folder is named,
        else `ProtocolMismatch` for the named folder."""
        from hcsf.store.db import read_only
        from hcsf.store.studies import pinned_sha256

        chosen = self.protocol
        with read_only(self.engine) as s:
            pinned = pinned_sha256(s, chosen.study.id)
        if pinned is not None and pinned != chosen.sha256():
            self.__dict__.pop("protocol_in_use", None)
            self.__dict__.pop("protocol", None)
            _ = self.protocol

    def stored_pins(self) -> list[Pin]:
        """The studies of the database and their pinned protocols; none when the database is
        missing, empty or not at the newest revision (creating nothing)."""
        from hcsf.store import migrate
        from hcsf.store.db import read_only
        from hcsf.store.studies import study_pins

        if migrate.current_revision(self.engine) != migrate.head_revision():
            return []
        with read_only(self.engine) as s:
            return study_pins(s)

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
