"""Checkpoints: atomic, checksummed, refused whole when damaged; the last good one is used."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from hcsf.safety.training.checkpoint import (
    CheckpointError,
    list_checkpoints,
    load_latest_good,
    read_checkpoint,
    save_checkpoint,
)


def _payload(step: int) -> dict:
    return {
        "env_steps": step,
        "grad_steps": step // 2,
        "config": {"seed": 0},
        "critic": {"w": torch.full((3, 3), float(step))},
        "target_critic": {"w": torch.zeros(3, 3)},
        "policy": {"w": torch.ones(2)},
        "log_alpha": torch.tensor(-2.0),
        "optimizers": {"q": {}},
        "buffer": {"obs": torch.arange(12.0).reshape(4, 3)},
        "rng": {"phases": '{"state": 1}', "torch": torch.get_rng_state()},
        "counters": {"wall_s": 1.5},
    }


def test_round_trip(tmp_path: Path) -> None:
    save_checkpoint(tmp_path, _payload(100))
    loaded = load_latest_good(tmp_path)
    assert loaded.payload["env_steps"] == 100 and not loaded.refused
    assert torch.equal(loaded.payload["critic"]["w"], torch.full((3, 3), 100.0))
    assert torch.equal(loaded.payload["rng"]["torch"], torch.get_rng_state())


def test_only_the_newest_are_kept(tmp_path: Path) -> None:
    for step in (100, 200, 300):
        save_checkpoint(tmp_path, _payload(step), keep=2)
    assert [p.name for p in list_checkpoints(tmp_path)] == [
        "ckpt-000000000300.json",
        "ckpt-000000000200.json",
    ]
    assert not (tmp_path / "ckpt-000000000100.pt").exists()


@pytest.mark.parametrize("damage", ["truncate", "flip", "remove"])
def test_damaged_newest_is_refused_and_the_previous_used(tmp_path: Path, damage: str) -> None:
    save_checkpoint(tmp_path, _payload(100))
    newest = save_checkpoint(tmp_path, _payload(200))
    data = newest.read_bytes()
    if damage == "truncate":
        newest.write_bytes(data[: len(data) // 2])
    elif damage == "flip":
        newest.write_bytes(data[:-10] + bytes([data[-10] ^ 0xFF]) + data[-9:])
    else:
        newest.unlink()
    loaded = load_latest_good(tmp_path)
    assert loaded.payload["env_steps"] == 100
    assert [p.name for p, _ in loaded.refused] == ["ckpt-000000000200.json"]
    with pytest.raises(CheckpointError, match="ckpt-000000000200"):
        read_checkpoint(tmp_path / "ckpt-000000000200.json")


def test_no_good_checkpoint_is_an_error_naming_every_reason(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_latest_good(tmp_path)
    pt = save_checkpoint(tmp_path, _payload(100))
    pt.write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match=r"every checkpoint was refused.*truncated"):
        load_latest_good(tmp_path)


def test_a_payload_without_its_keys_is_not_written(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="lacks"):
        save_checkpoint(tmp_path, {"env_steps": 1})
    assert list_checkpoints(tmp_path) == []
