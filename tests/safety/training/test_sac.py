"""SAC training end to end on the smoke configuration: learning signal, determinism, resume."""

from __future__ import annotations

import hashlib
import io
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from hcsf.safety.loading import OBS_LAYOUT_ID, monitor_expectation, obs_layout_hash
from hcsf.safety.monitor import MonitorMismatchError, SafetyMonitor
from hcsf.safety.training.checkpoint import CheckpointError, list_checkpoints, read_checkpoint
from hcsf.safety.training.config import load_config
from hcsf.safety.training.logs import read_log
from hcsf.safety.training.sac import export_monitor, train
from hcsf.sim.track_io import default_circuit

pytestmark = pytest.mark.slow


def test_smoke_run_writes_every_output_and_the_critic_loss_falls(smoke_run: Path) -> None:
    for name in ("config.json", "train_log.csv", "report.html", "monitor.safetensors"):
        assert (smoke_run / name).is_file(), name
    assert "plotly" in (smoke_run / "report.html").read_text(encoding="utf-8")[:200_000].lower()
    rows = read_log(smoke_run / "train_log.csv")
    losses = [r["critic_loss"] for r in rows if not np.isnan(r["critic_loss"])]
    assert len(losses) >= 6
    assert np.mean(losses[-3:]) < 0.5 * np.mean(losses[:2])
    assert rows[-1]["env_steps"] == 6000 and rows[-1]["grad_steps"] > 0
    assert all(r["env_steps_per_s"] > 0 and r["alpha"] > 0 for r in rows)
    assert list_checkpoints(smoke_run / "checkpoints")


def test_final_monitor_loads_with_the_right_metadata(smoke_run: Path) -> None:
    track = default_circuit()
    monitor = SafetyMonitor.load(smoke_run / "monitor.safetensors", **monitor_expectation(track))
    info = monitor.info
    assert info.obs_layout_id == OBS_LAYOUT_ID and info.obs_layout_hash == obs_layout_hash()
    assert (info.car_id, info.track_id, info.hidden) == ("gt3", "hcsf-ring", (32, 32))
    assert info.training["env_steps"] == 6000 and info.training["config"]["n_cars"] == 8
    assert np.isfinite(monitor.value(np.zeros(133)))
    with pytest.raises(MonitorMismatchError, match="track_id"):
        SafetyMonitor.load(smoke_run / "monitor.safetensors", track_id="silverstone_gp")


def _table(rows: list[dict[str, float]], skip: tuple[str, ...] = ()) -> np.ndarray:
    """Log rows as an array (NaN-aware comparisons), leaving out timing columns ``skip``."""
    return np.array([[v for k, v in r.items() if k not in skip] for r in rows])


def _tiny(**overrides):
    smoke = Path(__file__).resolve().parents[3] / "platform/hcsf/data/safety/train_smoke.toml"
    values = dict(total_env_steps=1600, learning_starts=400, log_every_env_steps=400)
    values.update(overrides)
    return load_config(smoke, **values)


def test_same_seed_gives_the_same_losses(tmp_path: Path) -> None:
    a = train(_tiny(), tmp_path / "a", echo=lambda _: None)
    b = train(_tiny(), tmp_path / "b", echo=lambda _: None)
    la, lb = read_log(a.log_path), read_log(b.log_path)
    keys = ("critic_loss", "actor_loss", "alpha", "mean_q", "failures", "grad_steps")
    assert [[r[k] for k in keys] for r in la] == [[r[k] for k in keys] for r in lb]
    c = train(_tiny(seed=7), tmp_path / "c", echo=lambda _: None)
    assert [r["critic_loss"] for r in read_log(c.log_path)] != [r["critic_loss"] for r in la]


def _fingerprint(run: Path) -> list[str]:
    """Every checkpoint's payload (its wall-clock seconds left out), then the log without its
    timing columns: what the same seed must reproduce to the bit."""
    digests = []
    for path in sorted(list_checkpoints(run / "checkpoints")):
        payload = read_checkpoint(path)
        payload["counters"].pop("wall_s")
        tensors = {k: v for k, v in payload.items() if isinstance(v, torch.Tensor)}
        rest = {k: v for k, v in payload.items() if k not in tensors}
        blob = io.BytesIO()
        torch.save([sorted(tensors.items()), repr(sorted(rest.items()))], blob)
        digests.append(hashlib.sha256(blob.getvalue()).hexdigest())
    timing = ("wall_s", "env_steps_per_s", "grad_steps_per_s")
    rows = [
        {k: v for k, v in r.items() if k not in timing} for r in read_log(run / "train_log.csv")
    ]
    return [*digests, hashlib.sha256(repr(rows).encode()).hexdigest()]


def test_same_seed_gives_the_same_checkpoints_and_log_resumed_too(tmp_path: Path) -> None:
    """The loop's steps (``_collect``, ``_learn``, ``_checkpoint``) draw from the generators
    in one fixed order: two runs of one seed, each stopped and resumed, agree to the bit in
    every checkpoint (networks, optimisers, buffer, generator states, counters) and log row."""
    for name in ("a", "b"):
        first = _tiny(total_env_steps=1600, checkpoint_every_env_steps=800, checkpoints_kept=5)
        train(first, tmp_path / name, echo=lambda _: None)
        train(_tiny(total_env_steps=2400, checkpoint_every_env_steps=800, checkpoints_kept=5),
              tmp_path / name, resume=True, echo=lambda _: None)  # fmt: skip
    a, b = _fingerprint(tmp_path / "a"), _fingerprint(tmp_path / "b")
    assert len(a) == 4 and a == b  # 800, 1600, 2400 and the log


def test_novice_warmups_train_end_to_end_and_reproducibly(tmp_path: Path) -> None:
    # The trainer's loop with novices driving every warmup (the shipped config's path):
    # same seed, same losses; other data than the paper's expert warmups.
    novice = dict(warmup_p_novice=1.0, warmup_novice_skills=[1])
    a = train(_tiny(**novice), tmp_path / "a", echo=lambda _: None)
    b = train(_tiny(**novice), tmp_path / "b", echo=lambda _: None)
    experts = train(_tiny(), tmp_path / "experts", echo=lambda _: None)
    keys = ("critic_loss", "mean_q", "failures")
    la, lb = read_log(a.log_path), read_log(b.log_path)
    assert [[r[k] for k in keys] for r in la] == [[r[k] for k in keys] for r in lb]
    assert [r["critic_loss"] for r in la] != [r["critic_loss"] for r in read_log(experts.log_path)]
    recorded = SafetyMonitor.load(a.monitor_path).info.training["config"]
    assert (recorded["warmup_p_novice"], recorded["warmup_novice_skills"]) == (1.0, [1])


def test_resume_continues_the_counters_and_the_log(tmp_path: Path) -> None:
    out = tmp_path / "run"
    first = train(_tiny(total_env_steps=2400, checkpoint_every_env_steps=800), out, echo=print)
    before = read_log(first.log_path)
    notes: list[str] = []
    second = train(_tiny(total_env_steps=4000), out, resume=True, echo=notes.append)
    assert second.resumed_from is not None and second.resumed_from.name.endswith("2400.json")
    after = read_log(second.log_path)
    # The log continues; nothing before the checkpoint is rewritten.
    assert np.array_equal(_table(after[: len(before)]), _table(before), equal_nan=True)
    assert [r["env_steps"] for r in after[len(before) :]] == [2800, 3200, 3600, 4000]
    assert after[len(before)]["grad_steps"] > before[-1]["grad_steps"]
    assert not np.isnan(after[len(before)]["critic_loss"])  # learning resumes at once
    assert second.env_steps == 4000 and second.grad_steps > first.grad_steps


def test_resume_skips_a_truncated_checkpoint_and_uses_the_previous(tmp_path: Path) -> None:
    out = tmp_path / "run"
    train(_tiny(total_env_steps=2400, checkpoint_every_env_steps=800), out, echo=print)
    newest = out / "checkpoints" / "ckpt-000000002400.pt"
    newest.write_bytes(newest.read_bytes()[:1000])
    notes: list[str] = []
    result = train(_tiny(total_env_steps=3200), out, resume=True, echo=notes.append)
    assert result.resumed_from is not None and result.resumed_from.name.endswith("1600.json")
    assert [p.name for p, _ in result.refused_checkpoints] == ["ckpt-000000002400.json"]
    assert any("refused checkpoint ckpt-000000002400.json" in n for n in notes)
    assert [r["env_steps"] for r in read_log(result.log_path)][-4:] == [2000, 2400, 2800, 3200]


def test_a_run_folder_is_not_overwritten_without_resume(smoke_run: Path, tmp_path: Path, run_cli):
    copy = tmp_path / "run"
    shutil.copytree(smoke_run, copy)
    code, _, err = run_cli("train", "--config", smoke_run / "config.json", "--out", copy)
    assert code == 2  # config.json is not TOML: refused before anything runs
    code, _, err = run_cli("train", "--out", copy)
    assert code == 2 and "--resume" in err
    assert np.array_equal(
        _table(read_log(copy / "train_log.csv")),
        _table(read_log(smoke_run / "train_log.csv")),
        equal_nan=True,
    )


def test_export_monitor_writes_the_monitor_of_a_checkpoint(
    smoke_run: Path, tmp_path: Path, run_cli
) -> None:
    out = tmp_path / "exported.safetensors"
    code, stdout, _ = run_cli("export-monitor", smoke_run, "--out", out)
    assert code == 0 and str(out) in stdout
    track = default_circuit()
    exported = SafetyMonitor.load(out, **monitor_expectation(track))
    final = SafetyMonitor.load(smoke_run / "monitor.safetensors", **monitor_expectation(track))
    for obs in np.random.default_rng(0).normal(size=(8, 133)).astype(np.float32):
        assert exported.value(obs) == final.value(obs)  # the run's last checkpoint
    newest = list_checkpoints(smoke_run / "checkpoints")[0]
    assert exported.info.training["exported_from"] == newest.name
    assert exported.info.training["env_steps"] == final.info.training["env_steps"]
    assert exported.info.training["config"] == final.info.training["config"]


def test_export_monitor_refuses_an_existing_file_and_a_bad_checkpoint(
    smoke_run: Path, tmp_path: Path, run_cli
) -> None:
    existing = tmp_path / "m.safetensors"
    existing.write_bytes(b"keep me")
    code, _, err = run_cli("export-monitor", smoke_run, "--out", existing)
    assert code == 2 and "already exists" in err and existing.read_bytes() == b"keep me"
    code, _, err = run_cli("export-monitor", tmp_path / "nope.json", "--out", tmp_path / "a")
    assert code == 2 and "no such checkpoint" in err
    code, _, err = run_cli("export-monitor", tmp_path, "--out", tmp_path / "a")
    assert code == 2 and "no training checkpoint in this folder" in err
    code, _, err = run_cli("export-monitor", smoke_run, "--out", tmp_path / "no" / "m")
    assert code == 2 and "no such folder for the monitor file" in err
    ckpts = shutil.copytree(smoke_run / "checkpoints", tmp_path / "ckpts")
    manifest = list_checkpoints(ckpts)[0]
    payload = manifest.with_suffix(".pt")
    payload.write_bytes(payload.read_bytes()[:1000])
    code, _, err = run_cli("export-monitor", manifest, "--out", tmp_path / "b")
    assert code == 2 and "truncated" in err and not (tmp_path / "b").exists()


def test_export_monitor_averages_the_weights_of_one_runs_checkpoints(tmp_path: Path) -> None:
    run = tmp_path / "run"
    train(_tiny(checkpoint_every_env_steps=800), run, echo=lambda _: None)
    older, newer = sorted((run / "checkpoints").glob("ckpt-*.json"))
    singles = [export_monitor([m], tmp_path / f"{m.stem}.safetensors") for m in (older, newer)]
    both = export_monitor([older, newer], tmp_path / "avg.safetensors")
    a, b, avg = (SafetyMonitor.load(p) for p in (*singles, both))
    for name, tensor in avg.critic.state_dict().items():
        mean = (a.critic.state_dict()[name] + b.critic.state_dict()[name]) / 2
        assert torch.allclose(tensor, mean), name
    assert avg.info.training["averaged_from"] == [older.name, newer.name]
    assert avg.info.training["env_steps"] == b.info.training["env_steps"] == 1600

    other = tmp_path / "other"
    train(_tiny(seed=1), other, echo=lambda _: None)
    with pytest.raises(CheckpointError, match=r"not of the same run .*\(seed differ\)"):
        export_monitor([newer, other], tmp_path / "mixed.safetensors")
    assert not (tmp_path / "mixed.safetensors").exists()


def test_training_can_write_the_average_of_its_newest_checkpoints(tmp_path: Path) -> None:
    notes: list[str] = []
    cfg = _tiny(checkpoint_every_env_steps=800, monitor_average_checkpoints=2)
    result = train(cfg, tmp_path / "run", echo=notes.append)
    monitor = SafetyMonitor.load(result.monitor_path)
    names = ["ckpt-000000000800.json", "ckpt-000000001600.json"]
    assert monitor.info.training["averaged_from"] == names
    assert monitor.info.training["env_steps"] == 1600
    assert any("weight average of" in n for n in notes)


def test_training_leaves_another_runs_checkpoints_out_of_its_average(tmp_path: Path) -> None:
    out = tmp_path / "run"
    cfg = dict(checkpoint_every_env_steps=800, monitor_average_checkpoints=2)
    train(_tiny(total_env_steps=800, **cfg), out, echo=lambda _: None)
    notes: list[str] = []
    result = train(_tiny(seed=5, **cfg), out, resume=True, echo=notes.append)  # another seed
    monitor = SafetyMonitor.load(result.monitor_path)
    assert monitor.info.training["exported_from"] == "ckpt-000000001600.json"
    assert any("ckpt-000000000800.json left out of the average (seed differ)" in n for n in notes)
