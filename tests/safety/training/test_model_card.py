"""The model card names a shaped monitor's departures from the paper, and the shipped monitor
was trained with the shipped config's shaping."""

from __future__ import annotations

import tomllib
from importlib import resources

from hcsf.safety.loading import load_monitor
from hcsf.safety.shaping import monitor_shaping
from hcsf.safety.training.config import TrainConfig, load_config, packaged_config
from hcsf.safety.training.model_card import (
    _averaging_departures,
    _novice_departures,
    _shaping_departures,
)


def _shipped_config() -> dict[str, object]:
    text = resources.files("hcsf.data.safety").joinpath("train_default.toml").read_text()
    return tomllib.loads(text)


def test_the_shipped_monitor_was_trained_with_the_shipped_configs_shaping() -> None:
    config = _shipped_config()
    training = load_monitor().info.training
    shaping = monitor_shaping(training)
    assert shaping.kind == config["margin_shaping"] == "capped"
    assert shaping.cap_m == config["margin_cap_m"]
    assert shaping.failure_value == config["margin_failure_value"]
    assert training["config"]["init_q_term"] == config["init_q_term"]
    assert training["config"]["max_wall_seconds"] == config["max_wall_seconds"]
    assert float(training["wall_s"]) <= 3 * 3600 + 60  # issue 16: within 3 h of training


def test_the_shipped_monitor_was_trained_with_the_shipped_config_key_for_key() -> None:
    shipped = load_config(packaged_config("default")).to_dict()
    # Keys added since the run (e.g. the novice warmups) take their defaults, as on resume.
    training = load_monitor().info.training
    recorded = TrainConfig().to_dict() | training["config"]
    differ = {k for k in shipped | recorded if _plain(shipped.get(k)) != _plain(recorded.get(k))}
    # The keys that decide which checkpoints are kept and averaged into the monitor file came
    # after the run, whose checkpoints were kept aside and averaged with `hcsf export-monitor`
    # (docs/model-card.md): the file's own record shows the average the config asks for.
    assert differ <= {"checkpoints_kept", "monitor_average_checkpoints"}
    assert len(training.get("averaged_from", [None])) == shipped["monitor_average_checkpoints"]


def _plain(value: object) -> object:
    """Tuples as lists, as a config reads back from the monitor's JSON."""
    return list(value) if isinstance(value, tuple) else value


def test_a_shaped_run_lists_its_shaping_among_the_departures_and_a_raw_one_does_not() -> None:
    raw = {"config": {"init_q_term": 2.0}}
    assert _shaping_departures(raw) == []
    capped = {
        "config": {"init_q_term": 0.25},
        "margin_shaping": {"kind": "capped", "cap_m": 0.5, "scale_m": 0.5, "failure_value": -0.5},
    }
    lines = _shaping_departures(capped)
    assert lines[0].startswith("- `margin_shaping`: paper: the plain margin")
    assert "`capped` (cap 0.5 m, failure value -0.5)" in lines[0]
    assert (
        lines[1]
        == "- `init_q_term`: the initialization phase's Q_term in V's shaped units, 0.25 (2 on the plain margin)."
    )


def test_a_run_with_novice_warmups_lists_them_among_the_departures() -> None:
    assert _novice_departures({"config": {}}) == []  # a run before the key: the paper's
    assert _novice_departures({"config": {"warmup_p_novice": 0.0}}) == []
    (line,) = _novice_departures(
        {"config": {"warmup_p_novice": 0.5, "warmup_novice_skills": [1, 2]}}
    )
    assert line.startswith("- `warmup_p_novice`: paper: the warmup is driven by its two experts")
    assert "50% of the warmups by a synthetic novice of skill 1 or 2" in line


def test_an_averaged_monitor_lists_the_average_among_the_departures() -> None:
    assert _averaging_departures({}) == []  # one checkpoint's networks: the paper's
    assert _averaging_departures({"exported_from": "ckpt-000000000800.json"}) == []
    names = ["ckpt-000000000800.json", "ckpt-000000001600.json"]
    (line,) = _averaging_departures({"averaged_from": names})
    assert line.startswith("- `monitor_average_checkpoints`: paper: the monitor is the trained")
    assert "of the run's 2 newest checkpoints (ckpt-000000000800.json to" in line
