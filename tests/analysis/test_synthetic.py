"""The synthetic export generator writes valid, reproducible exports."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from hcsf_analysis.load import load_export
from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study, write_export

SMALL = {"hcsf": 4, "lrsf": 4, "unassisted": 3}


def test_written_export_loads_without_notes(tmp_path: Path) -> None:
    study = synthetic_study(SyntheticConfig(sizes=SMALL, minutes=(0.5, 1.0, 0.5), seed=2))
    data = load_export(write_export(study, tmp_path / "e"))
    assert data.notes == []
    assert data.participants.groupby("group").size().to_dict() == SMALL
    assert len(data.sessions) == 33
    assert len(data.steps) == 11 * 2 * 60 * 30
    s2 = data.sessions[data.sessions["session"] == 2].merge(data.participants, on="participant")
    assert (s2["condition"] == s2["group"]).all()
    assert set(data.sessions.loc[data.sessions["session"] != 2, "condition"]) == {"unassisted"}
    assert set(data.events["kind"]) <= {"out_of_track", "collision", "reset", "lap"}
    assert len(data.responses) == 11 * (3 * 4 + 4) * 2


def test_same_seed_same_study() -> None:
    cfg = SyntheticConfig(sizes=SMALL, minutes=(0.2, 0.4, 0.2), seed=5)
    a, b = synthetic_study(cfg), synthetic_study(cfg)
    pd.testing.assert_frame_equal(a.steps, b.steps)
    pd.testing.assert_frame_equal(a.responses, b.responses)
    c = synthetic_study(SyntheticConfig(sizes=SMALL, minutes=(0.2, 0.4, 0.2), seed=6))
    assert not a.responses["rating"].equals(c.responses["rating"])


def test_filters_change_the_input_only_in_the_assisted_session() -> None:
    study = synthetic_study(SyntheticConfig(sizes=SMALL, minutes=(0.2, 0.4, 0.2), seed=1))
    steps = study.steps.merge(study.participants[["participant", "group"]], on="participant")
    changed = (steps["steer"] - steps["human_steer"]).abs() > 1e-12
    assert not changed[steps["session"] != 2].any()
    assert not changed[steps["group"] == "unassisted"].any()
    assert changed[(steps["session"] == 2) & (steps["group"] == "lrsf")].any()
    assert (changed <= steps["intervened"]).all()  # a change is always flagged


def test_null_config_plants_nothing() -> None:
    cfg = SyntheticConfig.null()
    assert all(v == 0.0 for shifts in cfg.likert_shift.values() for v in shifts.values())
    assert len(set(cfg.failures_per_min.values())) == 1
    assert cfg.filters["hcsf"] == cfg.filters["lrsf"]
    assert synthetic_study(SyntheticConfig.null(sizes=SMALL, steps=False)).steps is None


def test_in_memory_study_data_matches_the_written_export(tmp_path: Path) -> None:
    from hcsf_analysis.metrics import session_metrics

    study = synthetic_study(SyntheticConfig(sizes=SMALL, minutes=(0.2, 0.4, 0.2), seed=8))
    loaded = session_metrics(load_export(write_export(study, tmp_path / "e")))
    direct = session_metrics(study.to_study_data())
    pd.testing.assert_frame_equal(loaded, direct, check_dtype=False, check_categorical=False)
