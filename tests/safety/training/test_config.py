"""The training config: paper defaults, TOML loading, refusal of unknown keys and bad values."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcsf.safety.training.config import (
    DEVIATIONS,
    ConfigError,
    TrainConfig,
    departures,
    load_config,
    packaged_config,
)


def test_defaults_are_the_papers_values() -> None:
    cfg = TrainConfig()
    # Table "Hyperparameters for SAC Training".
    assert (cfg.learning_rate, cfg.discount, cfg.batch_size, cfg.tau) == (3e-4, 0.992, 256, 0.005)
    assert cfg.hidden == (256, 256, 256)
    # Table "Hyperparameters for the Warmup & Initialization Phases".
    assert cfg.warmup_max_s == 25.0
    assert (cfg.warmup_p_overtake, cfg.warmup_p_opponent) == (0.6, 0.25)
    assert (cfg.warmup_d_opponent_min, cfg.warmup_d_opponent_max) == (6.0, 36.0)
    assert (cfg.warmup_p_brake_episode, cfg.warmup_p_brake_step) == (0.4, 0.25)
    assert (cfg.warmup_brake_threshold, cfg.warmup_brake_speed) == (0.6, 40.0)
    assert (cfg.init_p_term, cfg.init_q_term, cfg.init_p_full_throttle) == (0.2, 2.0, 0.4)
    assert (cfg.init_p_adversarial, cfg.init_p_random, cfg.init_p_mixed) == (0.3, 0.3, 0.4)


def test_every_departure_from_the_paper_has_a_reason() -> None:
    for key in ("replay_size", "grad_steps_per_batch_step", "n_cars", "total_env_steps"):
        assert key in DEVIATIONS and len(DEVIATIONS[key]) > 20
    assert set(DEVIATIONS) <= set(TrainConfig().to_dict())


def test_the_departures_name_the_update_ratio_a_run_had() -> None:
    assert (
        "here 2 per batched step of n_cars = 32 cars (1/16 per environment step)"
        in (departures()["grad_steps_per_batch_step"])
    )
    shipped = departures({"grad_steps_per_batch_step": 4, "n_cars": 32})
    assert (
        "here 4 per batched step of n_cars = 32 cars (1/8 per environment step)"
        in (shipped["grad_steps_per_batch_step"])
    )
    assert departures()["replay_size"] == DEVIATIONS["replay_size"]


def test_packaged_configs_load() -> None:
    default = load_config(packaged_config("default"))
    smoke = load_config(packaged_config("smoke"))
    assert default.hidden == (256, 256, 256) and default.n_cars == 32
    assert smoke.total_env_steps < default.total_env_steps


def test_the_training_length_has_one_source() -> None:
    """train_default.toml takes TrainConfig's length: the shipped run's 6 M-step target."""
    import tomllib

    text = packaged_config("default").read_text(encoding="utf-8")
    assert "total_env_steps" not in tomllib.loads(text)
    assert load_config(packaged_config("default")).total_env_steps == TrainConfig().total_env_steps
    assert TrainConfig().total_env_steps == 6_000_000


def test_gamma_is_annealed_to_the_papers_value() -> None:
    cfg = TrainConfig(discount_start=0.9, discount=0.992, discount_anneal_env_steps=1000)
    assert cfg.discount_at(0) == 0.9
    assert cfg.discount_at(500) == pytest.approx(0.946)
    assert cfg.discount_at(10_000) == 0.992


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "train.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("batch_sise = 256\n", "'batch_sise'"),
        ("batch_size = 0\n", "'batch_size'"),
        ("discount = 1.5\n", "'discount'"),
        ("warmup_p_overtake = -0.1\n", "'warmup_p_overtake'"),
        ("n_cars = 'many'\n", "'n_cars'"),
        ("hidden = [256, 0]\n", "'hidden'"),
        ("device = 'tpu'\n", "'device'"),
        ("init_p_random = 0.5\n", "'init_p_adversarial'"),
        ("monitor_average_checkpoints = 0\n", "'monitor_average_checkpoints'"),
        ("monitor_average_checkpoints = 3\n", "must not exceed 'checkpoints_kept' (2)"),
    ],
)
def test_bad_configs_are_refused_naming_the_key(tmp_path: Path, text: str, named: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert named in str(err.value) and str(path) in str(err.value)


def test_invalid_toml_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(_write(tmp_path, "seed = \n"))


def test_cli_refuses_a_bad_config_with_one_line(tmp_path: Path, run_cli) -> None:
    path = _write(tmp_path, "tau = 2.0\n")
    code, _, err = run_cli("train", "--config", path, "--out", tmp_path / "run")
    assert code == 2
    assert "'tau'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_novice_warmup_keys_are_read_and_checked(tmp_path) -> None:
    path = tmp_path / "novice.toml"
    path.write_text("warmup_p_novice = 0.3\nwarmup_novice_skills = [1, 2, 3]\n")
    cfg = load_config(path)
    assert (cfg.warmup_p_novice, cfg.warmup_novice_skills) == (0.3, (1, 2, 3))
    assert cfg.to_dict()["warmup_novice_skills"] == [1, 2, 3]
    assert TrainConfig().warmup_p_novice == 0.0  # the paper: experts only
    for bad in (
        "warmup_novice_skills = [0]\n",
        "warmup_novice_skills = []\n",
        "warmup_novice_skills = [2, 6]\n",
    ):
        path.write_text(bad)
        with pytest.raises(ConfigError, match="'warmup_novice_skills'"):
            load_config(path)
