"""Margin shaping in training: the config keys, the target reads T(g'), the rest stays raw."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hcsf.safety.loading import monitor_expectation
from hcsf.safety.monitor import SafetyMonitor
from hcsf.safety.shaping import MarginShaping, monitor_shaping
from hcsf.safety.training.checkpoint import load_latest_good
from hcsf.safety.training.config import ConfigError, TrainConfig, load_config, packaged_config
from hcsf.safety.training.logs import read_log
from hcsf.safety.training.sac import SafetySAC, train
from hcsf.sim.observation import OBS_DIM
from hcsf.sim.track_io import default_circuit

#: One setting per shaping; Q_term below the cap, as the config requires for ``capped``.
SHAPED = {
    "raw": {},
    "capped": {"margin_shaping": "capped", "margin_cap_m": 0.5, "init_q_term": 0.25},
    "normalised": {"margin_shaping": "normalised", "margin_scale_m": 1.5, "init_q_term": 1.0},
}


def test_the_default_is_the_papers_raw_margin_and_the_shipped_run_is_capped() -> None:
    assert TrainConfig().shaping == MarginShaping("raw")
    # The shipped monitor's config departs from the paper (issue 16, docs/training.md).
    shipped = load_config(packaged_config("default"))
    assert shipped.shaping == MarginShaping("capped", cap_m=0.5, failure_value=-1.0)
    assert shipped.init_q_term < shipped.margin_cap_m


@pytest.mark.parametrize(
    "overrides, named",
    [
        ({"margin_shaping": "clipped"}, "margin_shaping"),
        ({"margin_cap_m": 0.0}, "margin_cap_m"),
        ({"margin_scale_m": -2.0}, "margin_scale_m"),
        ({"margin_failure_value": 0.0}, "margin_failure_value"),
        ({"margin_shaping": "capped", "margin_cap_m": 1.0}, "init_q_term"),  # Q_term 2 >= cap
    ],
)
def test_bad_shaping_keys_are_refused_naming_the_key(overrides: dict, named: str) -> None:
    with pytest.raises(ConfigError, match=named):
        load_config(None, **overrides)


@pytest.mark.parametrize("kind", SHAPED)
def test_the_critic_target_reads_the_shaped_margin(kind: str) -> None:
    cfg = load_config(packaged_config("smoke"), **SHAPED[kind], margin_failure_value=-0.7)
    agent = SafetySAC(cfg, torch.device("cpu"))
    rng = np.random.default_rng(0)
    # Every row failed: the target is then T(g') itself, so the loss is known exactly.
    g = np.array([-0.05, -0.2, -0.01, -1.5], np.float32)
    batch = {
        "obs": rng.normal(size=(g.size, OBS_DIM)).astype(np.float32),
        "action": rng.uniform(-1, 1, (g.size, 3)).astype(np.float32),
        "g_next": g,
        "next_obs": rng.normal(size=(g.size, OBS_DIM)).astype(np.float32),
        "failed": np.ones(g.size, bool),
    }
    with torch.no_grad():
        q1, q2 = agent.critic(torch.as_tensor(batch["obs"]), torch.as_tensor(batch["action"]))
    q1, q2 = q1.numpy(), q2.numpy()

    def mse_loss(y: np.ndarray) -> float:
        return float(((q1 - y) ** 2).mean() + ((q2 - y) ** 2).mean())

    loss = agent.update(batch, discount=0.992)["critic_loss"]
    assert loss == pytest.approx(mse_loss(cfg.shaping.apply(g)), rel=1e-5)
    if kind == "raw":
        assert np.array_equal(cfg.shaping.apply(g), g)
    else:  # a failure is worth the configured value, not its overshoot
        assert np.allclose(cfg.shaping.apply(g), -0.7)
        assert loss != pytest.approx(mse_loss(g), rel=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("kind", SHAPED)
def test_a_smoke_training_runs_with_each_shaping(kind: str, tmp_path: Path) -> None:
    cfg = load_config(
        packaged_config("smoke"),
        total_env_steps=1600,
        learning_starts=400,
        log_every_env_steps=400,
        **SHAPED[kind],
    )
    result = train(cfg, tmp_path / kind, echo=lambda _: None)
    rows = read_log(result.log_path)
    assert rows[-1]["env_steps"] == 1600 and all(np.isfinite(r["critic_loss"]) for r in rows[1:])
    monitor = SafetyMonitor.load(result.monitor_path, **monitor_expectation(default_circuit()))
    assert monitor_shaping(monitor.info.training) == cfg.shaping
    # The buffer keeps the raw margin, and a failure is still g' < 0 of that raw margin.
    buffer = load_latest_good(tmp_path / kind / "checkpoints").payload["buffer"]
    g, failed = buffer["g_next"].numpy(), buffer["failed"].numpy()
    assert g.max() > cfg.margin_cap_m  # a capped target never reads these; the buffer does
    assert np.array_equal(failed, g < 0) and failed.any()
