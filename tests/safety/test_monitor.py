"""SafetyMonitor: numpy inference equals torch, V's definition, and the file format's checks."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from hcsf.safety.monitor import (
    MonitorFileError,
    MonitorMismatchError,
    SafetyMonitor,
)

from .monitors import PAPER_LAYOUT, make_info


def _states(n: int, dim: int = 133, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, 2.0, size=(n, dim)).astype(np.float32)


def test_numpy_inference_matches_torch(paper_monitor: SafetyMonitor) -> None:
    rng = np.random.default_rng(1)
    obs = _states(50)
    for x in obs:
        acts = rng.uniform(-1, 1, size=(7, 3)).astype(np.float32)
        expected = paper_monitor.q_torch(np.repeat(x[None], 7, axis=0), acts)
        np.testing.assert_allclose(paper_monitor.q(x, acts), expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(
        np.stack([paper_monitor.fallback_action(x) for x in obs]),
        paper_monitor.fallback_torch(obs),
        rtol=1e-5,
        atol=1e-6,
    )


def test_numpy_matches_torch_for_a_large_scale_monitor() -> None:
    monitor = SafetyMonitor.initialised(make_info(), seed=4)
    with torch.no_grad():
        for p in monitor.critic.parameters():
            p.mul_(3.0)
    monitor.refresh()
    obs = _states(20, seed=5)
    acts = np.random.default_rng(6).uniform(-1, 1, size=(20, 3)).astype(np.float32)
    got = np.array([monitor.q(x, a[None])[0] for x, a in zip(obs, acts, strict=True)])
    expected = monitor.q_torch(obs, acts)
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-3 * np.abs(expected).max())


def test_q_is_the_twin_minimum_and_v_is_q_at_the_fallback(paper_monitor: SafetyMonitor) -> None:
    x = _states(1, seed=2)[0]
    u = np.array([[0.3, -0.2, 0.9]], dtype=np.float32)
    with torch.no_grad():
        q1, q2 = paper_monitor.critic(torch.from_numpy(x[None]), torch.from_numpy(u))
    np.testing.assert_allclose(paper_monitor.q(x, u)[0], min(q1.item(), q2.item()), atol=1e-5)
    u_fb = paper_monitor.fallback_action(x)
    assert paper_monitor.value(x) == float(paper_monitor.q(x, u_fb[None])[0])


def test_save_load_round_trip_is_exact(paper_monitor: SafetyMonitor, tmp_path: Path) -> None:
    path = paper_monitor.save(tmp_path / "monitor.safetensors")
    assert not (tmp_path / "monitor.safetensors.tmp").exists()
    loaded = SafetyMonitor.load(path, **PAPER_LAYOUT, obs_dim=133, action_dim=3)
    assert loaded.info == paper_monitor.info
    obs = _states(5, seed=3)
    for x in obs:
        assert paper_monitor.value(x) == loaded.value(x)
        assert np.array_equal(paper_monitor.fallback_action(x), loaded.fallback_action(x))


def test_small_custom_shape_round_trips(tmp_path: Path) -> None:
    info = make_info(obs_dim=11, action_dim=2, hidden=(8, 16, 4), training={"cfg": {"lr": 3e-4}})
    monitor = SafetyMonitor.initialised(info, seed=1)
    loaded = SafetyMonitor.load(monitor.save(tmp_path / "m.safetensors"), obs_dim=11)
    assert loaded.info.hidden == (8, 16, 4) and loaded.info.training == {"cfg": {"lr": 3e-4}}


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("obs_layout_id", "ac-gym-125"),
        ("obs_layout_hash", "sha256:other"),
        ("car_id", "mazda_mx5_nd"),
        ("track_id", "monza"),
        ("obs_dim", 125),
        ("action_dim", 2),
    ],
)
def test_load_refuses_a_mismatch_naming_the_field(
    paper_monitor: SafetyMonitor, tmp_path: Path, field: str, value: object
) -> None:
    path = paper_monitor.save(tmp_path / "monitor.safetensors")
    with pytest.raises(MonitorMismatchError, match=rf"{field}: file has .*expected {value!r}"):
        SafetyMonitor.load(path, **{field: value})


def test_mismatch_lists_every_differing_field(paper_monitor: SafetyMonitor, tmp_path: Path) -> None:
    path = paper_monitor.save(tmp_path / "monitor.safetensors")
    with pytest.raises(MonitorMismatchError) as err:
        SafetyMonitor.load(path, car_id="mx5", track_id="monza", obs_dim=133)
    assert "car_id" in str(err.value) and "track_id" in str(err.value)
    assert "obs_dim" not in str(err.value)


def test_truncated_files_are_refused(paper_monitor: SafetyMonitor, tmp_path: Path) -> None:
    data = paper_monitor.save(tmp_path / "monitor.safetensors").read_bytes()
    bad = tmp_path / "bad.safetensors"
    cuts = [0, 4, 8, 100, len(data) // 2, len(data) - 1]
    cuts += list(np.random.default_rng(0).integers(1, len(data), 20))
    for cut in cuts:
        bad.write_bytes(data[:cut])
        with pytest.raises(MonitorFileError, match=r"bad\.safetensors"):
            SafetyMonitor.load(bad)


@pytest.mark.parametrize(("hidden", "flips"), [((256, 256, 256), 20), ((8, 8, 8), 200)])
def test_any_flipped_bit_is_refused(tmp_path: Path, hidden: tuple[int, ...], flips: int) -> None:
    monitor = SafetyMonitor.initialised(make_info(hidden=hidden), seed=0)
    data = monitor.save(tmp_path / "monitor.safetensors").read_bytes()
    header_len = int.from_bytes(data[:8], "little")
    rng = np.random.default_rng(1)
    positions = list(rng.integers(0, 8 + header_len, flips // 2))
    positions += list(rng.integers(0, len(data), flips // 2))
    bad = tmp_path / "bad.safetensors"
    for pos in positions:
        corrupt = bytearray(data)
        corrupt[pos] ^= 1 << int(rng.integers(0, 8))
        bad.write_bytes(bytes(corrupt))
        with pytest.raises((MonitorFileError, MonitorMismatchError)):
            SafetyMonitor.load(bad)


def test_foreign_and_missing_files_are_refused(tmp_path: Path) -> None:
    from safetensors.torch import save_file

    foreign = tmp_path / "foreign.safetensors"
    save_file({"w": torch.zeros(3)}, str(foreign), metadata={"format": "pt"})
    with pytest.raises(MonitorFileError, match="not a safety monitor"):
        SafetyMonitor.load(foreign)
    with pytest.raises(MonitorFileError, match="cannot read"):
        SafetyMonitor.load(tmp_path / "missing.safetensors")
    text = tmp_path / "notes.safetensors"
    text.write_text("hello, this is not a monitor at all")
    with pytest.raises(MonitorFileError):
        SafetyMonitor.load(text)


def test_unsupported_format_version_is_refused(
    paper_monitor: SafetyMonitor, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import hcsf.safety.monitor as monitor_module

    monkeypatch.setattr(monitor_module, "FORMAT_VERSION", 99)
    path = paper_monitor.save(tmp_path / "future.safetensors")
    monkeypatch.setattr(monitor_module, "FORMAT_VERSION", 1)
    with pytest.raises(MonitorFileError, match="format_version '99' is not supported"):
        SafetyMonitor.load(path)


def test_save_replaces_atomically(paper_monitor: SafetyMonitor, tmp_path: Path) -> None:
    path = tmp_path / "monitor.safetensors"
    path.write_bytes(b"old")
    paper_monitor.save(path)
    assert SafetyMonitor.load(path).info == paper_monitor.info
    assert sorted(os.listdir(tmp_path)) == ["monitor.safetensors"]


def test_info_must_match_the_networks() -> None:
    small = SafetyMonitor.initialised(make_info(obs_dim=5, hidden=(4, 4, 4)))
    with pytest.raises(ValueError, match="differ from info"):
        SafetyMonitor(small.critic, small.policy, make_info())
