"""The models: the session tables are mapped on first use, and reachable from hcsf.store.models."""

from __future__ import annotations

import pytest

from hcsf.store import models, session_models


def test_the_session_tables_are_reachable_from_models() -> None:
    from hcsf.store.models import QuestionnaireResponse, SessionRun, Step

    assert SessionRun is session_models.SessionRun and Step is session_models.Step
    assert QuestionnaireResponse.__table__.name == "questionnaire_response"
    assert set(models.SESSION_MODELS) == {
        name for name, value in vars(session_models).items()
        if isinstance(value, type) and issubclass(value, models.Base) and value is not models.Base
    }  # fmt: skip
    with pytest.raises(AttributeError, match="has no attribute 'Sessionrun'"):
        models.Sessionrun  # noqa: B018


def test_all_models_puts_every_table_on_the_metadata() -> None:
    tables = set(models.all_models().metadata.tables)
    assert {"study", "participant", "assignment", "audit_log"} <= tables
    assert {"session_run", "step", "event", "questionnaire_response", "tablet_token"} <= tables


def test_registering_and_assigning_map_only_the_study_tables(modules_after, tmp_path) -> None:
    env = {"HCSF_DATABASE_URL": f"sqlite:///{tmp_path / 'study.sqlite'}", "HCSF_OPERATOR": "t"}
    modules_after("from hcsf.cli import main\nassert main(['db', 'upgrade']) == 0", env)
    for command in (["participant", "add", "P001", "--skill", "2"], ["assign", "P001"]):
        loaded = modules_after(f"from hcsf.cli import main\nassert main({command!r}) == 0", env)
        assert "hcsf.store.models" in loaded and "hcsf.store.session_models" not in loaded
    modules_after("from hcsf.cli import main\nassert main(['participant', 'add', 'P002', "
                  "'--skill', '3']) == 0", env)  # fmt: skip
    override = ["assign", "P002", "--override", "lrsf", "--reason", "pilot"]
    loaded = modules_after(f"from hcsf.cli import main\nassert main({override!r}) == 0", env)
    assert "hcsf.store.session_models" in loaded  # an override checks the sessions driven
