"""The models: the study tables in hcsf.store.models, the session tables in
hcsf.store.session_models (mapped on first use), both on the base of hcsf.store.base."""

from __future__ import annotations

import pytest

from hcsf.store import base, models, session_models


def test_the_two_model_modules_share_the_base_and_neither_imports_the_other() -> None:
    assert models.Study.metadata is base.Base.metadata is session_models.SessionRun.metadata
    assert session_models.QuestionnaireResponse.__table__.name == "questionnaire_response"
    for name in ("SessionRun", "Step", "Event", "QuestionnaireResponse", "TabletToken"):
        assert not hasattr(models, name)  # no re-export: each model has one home
    with pytest.raises(AttributeError, match="has no attribute 'SessionRun'"):
        models.SessionRun  # noqa: B018


def test_a_session_is_driven_once_its_run_has_ended() -> None:
    assert [base.is_driven(s) for s in (None, "running")] == [False, False]
    assert all(base.is_driven(s) for s in ("completed", "aborted", "interrupted"))
    assert set(base.DRIVEN_STATUSES) == set(base.SESSION_STATUSES) - {"running"}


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
