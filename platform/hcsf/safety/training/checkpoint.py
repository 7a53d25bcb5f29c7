"""Training checkpoints: atomic files with a checksum manifest; resume from the last good one.

A checkpoint is two files in the run's ``checkpoints/`` folder: ``ckpt-<env steps>.pt`` (a
``torch.save`` of tensors, numbers and strings only, read back with ``weights_only=True``) and
``ckpt-<env steps>.json``, a manifest with the payload's size and sha256. Both are written to a
temporary name, flushed to disk and renamed, the manifest last: a checkpoint exists only once
its payload is complete. Loading checks the manifest, the size and the checksum before
unpickling anything, and the payload's keys after; a checkpoint that fails any check is
refused whole and the next older one is tried.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from hcsf.errors import HcsfError
from hcsf.files import write_atomic

FORMAT = "hcsf-train-checkpoint"
VERSION = 1
REQUIRED_KEYS = (
    "env_steps",
    "grad_steps",
    "config",
    "critic",
    "target_critic",
    "policy",
    "log_alpha",
    "optimizers",
    "buffer",
    "rng",
    "counters",
)


class CheckpointError(HcsfError):
    """No usable checkpoint (all refused), or a checkpoint file that cannot be used."""


@dataclass
class LoadResult:
    """The checkpoint that was loaded, and the newer ones refused on the way (path, reason)."""

    path: Path
    payload: dict[str, Any]
    refused: list[tuple[Path, str]] = field(default_factory=list)


def save_checkpoint(folder: Path, payload: dict[str, Any], keep: int = 2) -> Path:
    """Write one checkpoint atomically, then delete all but the newest ``keep``."""
    missing = [k for k in REQUIRED_KEYS if k not in payload]
    if missing:
        raise ValueError(f"checkpoint payload lacks {missing}")
    folder.mkdir(parents=True, exist_ok=True)
    stem = f"ckpt-{int(payload['env_steps']):012d}"
    buf = io.BytesIO()
    torch.save(payload, buf)
    data = buf.getvalue()
    pt = folder / f"{stem}.pt"
    write_atomic(pt, data)
    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "file": pt.name,
        "bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
        "env_steps": int(payload["env_steps"]),
        "grad_steps": int(payload["grad_steps"]),
    }
    write_atomic(folder / f"{stem}.json", json.dumps(manifest, indent=1).encode())
    for old in list_checkpoints(folder)[keep:]:
        old.with_suffix(".pt").unlink(missing_ok=True)
        old.unlink(missing_ok=True)
    return pt


def list_checkpoints(folder: Path) -> list[Path]:
    """Manifests in ``folder``, newest first."""
    return sorted(folder.glob("ckpt-*.json"), reverse=True) if folder.is_dir() else []


def read_checkpoint(manifest_path: Path) -> dict[str, Any]:
    """Load one checkpoint after checking its manifest, size, checksum and keys.

    Raises
    ------
    CheckpointError
        Naming the file and what is wrong; nothing of it is returned.
    """
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{manifest_path}: unreadable manifest ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise CheckpointError(f"{manifest_path}: not a training checkpoint manifest")
    if manifest.get("version") != VERSION:
        raise CheckpointError(f"{manifest_path}: unsupported version {manifest.get('version')!r}")
    pt = manifest_path.with_name(str(manifest.get("file", "")))
    try:
        data = pt.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"{pt}: cannot read checkpoint ({exc.strerror})") from None
    if len(data) != manifest.get("bytes"):
        raise CheckpointError(
            f"{pt}: truncated ({len(data)} bytes, manifest says {manifest.get('bytes')})"
        )
    if hashlib.sha256(data).hexdigest() != manifest.get("sha256"):
        raise CheckpointError(f"{pt}: checksum mismatch (corrupt)")
    try:
        payload = torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    except Exception as exc:  # torch raises several types; all mean unusable
        raise CheckpointError(f"{pt}: cannot unpickle ({exc})") from None
    missing = [k for k in REQUIRED_KEYS if not isinstance(payload, dict) or k not in payload]
    if missing:
        raise CheckpointError(f"{pt}: payload lacks {missing}")
    return payload


def load_latest_good(folder: Path) -> LoadResult:
    """The newest checkpoint in ``folder`` that passes every check.

    Raises
    ------
    CheckpointError
        When there is no checkpoint, or every one is refused (each reason listed).
    """
    refused: list[tuple[Path, str]] = []
    for manifest in list_checkpoints(folder):
        try:
            return LoadResult(manifest, read_checkpoint(manifest), refused)
        except CheckpointError as exc:
            refused.append((manifest, str(exc)))
    if not refused:
        raise CheckpointError(f"{folder}: no checkpoint to resume from")
    reasons = "; ".join(reason for _, reason in refused)
    raise CheckpointError(f"{folder}: every checkpoint was refused: {reasons}")
