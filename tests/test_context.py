"""AppContext: the one way the CLI and the web app build settings, protocol and engine."""

from __future__ import annotations

import pytest

from hcsf.context import AppContext, settings_from
from hcsf.protocol import ProtocolError, packaged_protocol_dir
from hcsf.store import migrate
from hcsf.store.db import DatabaseError


def test_given_values_win_over_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("HCSF_DATABASE_URL", "sqlite:///from-env.sqlite")
    monkeypatch.setenv("HCSF_OPERATOR", "env-operator")
    settings = settings_from(database_url=f"sqlite:///{tmp_path / 'given.sqlite'}")
    assert settings.url == f"sqlite:///{tmp_path / 'given.sqlite'}"
    assert settings.operator == "env-operator"  # not given: the environment's
    assert settings_from(protocol_dir=tmp_path).protocol_dir == tmp_path


def test_protocol_and_engine_are_made_on_first_use(tmp_path, protocol_dir):
    (protocol_dir / "protocol.toml").write_text("not = [toml", encoding="utf-8")
    ctx = AppContext(
        settings_from(
            database_url=f"sqlite:///{tmp_path / 'study.sqlite'}", protocol_dir=protocol_dir
        )
    )
    assert ctx.engine is ctx.engine  # one engine per context; the broken protocol is not read
    with pytest.raises(ProtocolError, match=r"protocol\.toml"):
        _ = ctx.protocol


def test_ready_engine_needs_a_database_at_the_newest_revision(tmp_path):
    ctx = AppContext(settings_from(database_url=f"sqlite:///{tmp_path / 'study.sqlite'}"))
    with pytest.raises(DatabaseError, match="hcsf db upgrade"):
        ctx.ready_engine()
    migrate.upgrade(ctx.engine)
    assert ctx.ready_engine() is ctx.engine
    first = ctx.engine
    ctx.close()
    assert ctx.engine is not first  # closed: the next use makes a fresh engine
    ctx.close()


def test_the_context_module_does_not_load_typer_or_the_database_layer(modules_after):
    """The web app imports it too: no CLI framework, and nothing heavy until first use."""
    loaded = modules_after("import hcsf.context")
    assert "hcsf.context" in loaded
    assert not {"typer", "click", "sqlalchemy", "hcsf.protocol"} & loaded


def test_the_protocol_in_use_is_the_named_folder_else_the_pin_else_the_package(
    tmp_path, protocol_dir
):
    from hcsf.store.db import transaction
    from hcsf.store.participants import add_participant
    from hcsf.store.studies import ProtocolMismatch, ensure_study

    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    fresh = AppContext(settings_from(database_url=url)).protocol_in_use
    assert (fresh.chosen_by, fresh.protocol.source, fresh.pin) == ("packaged", "packaged", None)
    assert not (tmp_path / "study.sqlite").exists()  # looking created no database
    toml = protocol_dir / "protocol.toml"
    toml.write_text(toml.read_text().replace("duration_min = 10", "duration_min = 12"))
    ctx = AppContext(settings_from(database_url=url, protocol_dir=protocol_dir))
    migrate.upgrade(ctx.engine)
    with transaction(ctx.engine) as s:
        add_participant(s, ensure_study(s, ctx.protocol, "t").id, "P001", 2, "t")
    pinned = AppContext(settings_from(database_url=url)).protocol_in_use
    assert pinned.chosen_by == "pinned" and pinned.protocol.source == str(protocol_dir.resolve())
    assert pinned.protocol.sha256() == ctx.protocol.sha256() == pinned.pin.sha256
    assert pinned.protocol.session(2).duration_min == 12
    with pytest.raises(ProtocolMismatch, match=r"\(from packaged\) was loaded"):
        _ = AppContext(
            settings_from(database_url=url, protocol_dir=packaged_protocol_dir())
        ).protocol
