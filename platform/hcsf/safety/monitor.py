"""The learned safety monitor: Q(x, u), the fallback policy u_fb(x) and V(x) := Q(x, u_fb(x)).

Q is the minimum of the twin critics. V is Q at the fallback action: the fallback policy is
trained to maximise Q, so its action is the monitor's own estimate of argmax_u Q(x, u), and V is
the value the filters can always fall back on (see docs/safety.md). A monitor is stored as one
safetensors file whose metadata names what it was trained for; loading refuses a file that does
not match the caller's observation layout, dimensions, car or track, and refuses a corrupt or
truncated file without building anything from it.
"""

from __future__ import annotations

import hashlib
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save

from hcsf.files import write_atomic
from hcsf.safety.inference import ExportedCritic, ExportedPolicy
from hcsf.safety.networks import NetworkShape, SquashedGaussianPolicy, TwinQNetwork

FORMAT_NAME = "hcsf-safety-monitor"
FORMAT_VERSION = 1
_MAX_HEADER_BYTES = 16 * 1024 * 1024


class MonitorFileError(ValueError):
    """A monitor file that cannot be read: missing, truncated, corrupt or of another format."""


class MonitorMismatchError(ValueError):
    """A valid monitor file trained for another observation layout, car, track or shape."""


@dataclass(frozen=True)
class MonitorInfo:
    """What a monitor was trained for; stored in the file's metadata and checked on load.

    Parameters
    ----------
    obs_layout_id : str
        Name of the observation layout (e.g. ``"paper-133-v1"``).
    obs_layout_hash : str
        Hash of the layout's definition, so a silently changed layout is caught too.
    car_id, track_id : str
        The car and track the monitor was trained on.
    obs_dim, action_dim : int
        Observation length and number of action channels.
    hidden : tuple of int
        Hidden-layer widths of all networks.
    training : dict
        A JSON-serialisable summary of the training run (config, steps, wall time...).
    """

    obs_layout_id: str
    obs_layout_hash: str
    car_id: str
    track_id: str
    obs_dim: int = 133
    action_dim: int = 3
    hidden: tuple[int, ...] = (256, 256, 256)
    training: dict[str, Any] = field(default_factory=dict)

    @property
    def shape(self) -> NetworkShape:
        """The network shape this info implies."""
        return NetworkShape(self.obs_dim, self.action_dim, self.hidden)

    def to_metadata(self) -> dict[str, str]:
        """The safetensors metadata (string to string) for this info."""
        return {
            "format": FORMAT_NAME,
            "format_version": str(FORMAT_VERSION),
            "obs_layout_id": self.obs_layout_id,
            "obs_layout_hash": self.obs_layout_hash,
            "car_id": self.car_id,
            "track_id": self.track_id,
            "obs_dim": str(self.obs_dim),
            "action_dim": str(self.action_dim),
            "hidden": json.dumps(list(self.hidden)),
            "training": json.dumps(self.training, sort_keys=True),
        }

    @classmethod
    def from_metadata(cls, meta: dict[str, str], path: Path) -> MonitorInfo:
        """Parse and validate stored metadata; raise MonitorFileError naming the bad key."""
        if meta.get("format") != FORMAT_NAME:
            raise MonitorFileError(f"{path}: not a safety monitor (format={meta.get('format')!r})")
        if meta.get("format_version") != str(FORMAT_VERSION):
            raise MonitorFileError(
                f"{path}: monitor format_version {meta.get('format_version')!r} is not supported "
                f"(this build reads version {FORMAT_VERSION})"
            )
        try:
            return cls(
                obs_layout_id=meta["obs_layout_id"],
                obs_layout_hash=meta["obs_layout_hash"],
                car_id=meta["car_id"],
                track_id=meta["track_id"],
                obs_dim=int(meta["obs_dim"]),
                action_dim=int(meta["action_dim"]),
                hidden=tuple(int(h) for h in json.loads(meta["hidden"])),
                training=json.loads(meta["training"]),
            )
        except KeyError as exc:
            raise MonitorFileError(f"{path}: metadata key {exc.args[0]!r} is missing") from exc
        except (ValueError, TypeError) as exc:
            raise MonitorFileError(f"{path}: metadata is malformed ({exc})") from exc


_CHECKED_FIELDS = (
    "obs_layout_id",
    "obs_layout_hash",
    "obs_dim",
    "action_dim",
    "car_id",
    "track_id",
)


def check_matches(info: MonitorInfo, path: Path, **expected: object) -> None:
    """Raise MonitorMismatchError listing every field where ``info`` differs from ``expected``."""
    unknown = set(expected) - set(_CHECKED_FIELDS)
    if unknown:
        raise TypeError(f"unknown monitor fields to check: {sorted(unknown)}")
    wrong = [
        f"{name}: file has {getattr(info, name)!r}, expected {value!r}"
        for name, value in expected.items()
        if getattr(info, name) != value
    ]
    if wrong:
        raise MonitorMismatchError(
            f"{path}: monitor does not match this setup; " + "; ".join(wrong)
        )


class SafetyMonitor:
    """Learned safety value Q (twin minimum), fallback policy u_fb and V(x) := Q(x, u_fb(x)).

    Parameters
    ----------
    critic : TwinQNetwork
    policy : SquashedGaussianPolicy
    info : MonitorInfo
        What the networks were trained for; its shape must match the networks'.

    Notes
    -----
    Decisions use float32 numpy copies of the weights (see ``hcsf.safety.inference``); call
    :meth:`refresh` after changing the torch weights.
    """

    def __init__(
        self, critic: TwinQNetwork, policy: SquashedGaussianPolicy, info: MonitorInfo
    ) -> None:
        if critic.shape != info.shape or policy.shape != info.shape:
            raise ValueError(
                f"network shapes {critic.shape}, {policy.shape} differ from info {info.shape}"
            )
        self.critic = critic
        self.policy = policy
        self.info = info
        self.refresh()

    @classmethod
    def initialised(cls, info: MonitorInfo, seed: int = 0) -> SafetyMonitor:
        """A monitor with freshly initialised (untrained) networks, seeded."""
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            critic, policy = TwinQNetwork(info.shape), SquashedGaussianPolicy(info.shape)
        return cls(critic, policy, info)

    @property
    def obs_dim(self) -> int:
        return self.info.obs_dim

    @property
    def action_dim(self) -> int:
        return self.info.action_dim

    def refresh(self) -> None:
        """Re-export the numpy inference weights from the torch modules."""
        self.np_critic = ExportedCritic(self.critic)
        self.np_policy = ExportedPolicy(self.policy)

    # --- numpy inference (the deployed path) -------------------------------------------

    def fallback_action(self, obs: np.ndarray) -> np.ndarray:
        """u_fb(x) for one observation, (action_dim,) float32."""
        return self.np_policy.action(np.asarray(obs, dtype=np.float32))

    def q(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Q(x, u) = min of the twins for one observation and actions (M, action_dim); (M,)."""
        obs32 = np.asarray(obs, dtype=np.float32)
        acts = np.atleast_2d(np.asarray(actions, dtype=np.float32))
        return self.np_critic.min_rows(self.np_critic.base(obs32), acts)

    def value(self, obs: np.ndarray) -> float:
        """V(x) := Q(x, u_fb(x))."""
        u_fb = self.fallback_action(obs)
        return float(self.q(obs, u_fb[None, :])[0])

    # --- torch reference (training, tests) -----------------------------------------------

    @torch.no_grad()
    def q_torch(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The torch modules' min-twin Q for a batch of rows obs (B, D) and actions (B, A)."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        a = torch.as_tensor(np.asarray(actions, dtype=np.float32))
        return self.critic.min_q(o, a).numpy()

    @torch.no_grad()
    def fallback_torch(self, obs: np.ndarray) -> np.ndarray:
        """The torch policy's deterministic action for a batch of observations (B, D)."""
        return self.policy.deterministic(torch.as_tensor(np.asarray(obs, dtype=np.float32))).numpy()

    # --- files ------------------------------------------------------------------------------

    def save(self, path: str | Path) -> Path:
        """Write the monitor atomically (temporary file, fsync, rename); returns the path."""
        path = Path(path)
        tensors = {
            f"critic.{k}": v.detach().cpu().contiguous()
            for k, v in self.critic.state_dict().items()
        }
        tensors |= {
            f"policy.{k}": v.detach().cpu().contiguous()
            for k, v in self.policy.state_dict().items()
        }
        meta = self.info.to_metadata()
        meta["content_sha256"] = _content_digest(meta, tensors)
        data = st_save(tensors, metadata=meta)
        return write_atomic(path, data)

    @classmethod
    def load(cls, path: str | Path, **expected: object) -> SafetyMonitor:
        """Read a monitor file and check it against ``expected`` fields.

        Parameters
        ----------
        path : path-like
        **expected
            Any of ``obs_layout_id``, ``obs_layout_hash``, ``obs_dim``, ``action_dim``,
            ``car_id``, ``track_id``: values the file must hold.

        Raises
        ------
        MonitorFileError
            Missing, truncated, corrupt or foreign file.
        MonitorMismatchError
            A valid file trained for something else.
        """
        path = Path(path)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise MonitorFileError(f"{path}: cannot read monitor file ({exc.strerror})") from exc
        info, tensors = _parse(data, path)
        check_matches(info, path, **expected)
        critic, policy = TwinQNetwork(info.shape), SquashedGaussianPolicy(info.shape)
        for prefix, module in (("critic.", critic), ("policy.", policy)):
            state = {k[len(prefix) :]: v for k, v in tensors.items() if k.startswith(prefix)}
            try:
                module.load_state_dict(state, strict=True)
            except RuntimeError as exc:
                raise MonitorFileError(f"{path}: tensors do not fit the networks ({exc})") from exc
        return cls(critic, policy, info)


def _content_digest(meta: dict[str, str], tensors: dict[str, torch.Tensor]) -> str:
    """sha256 over the metadata (less the digest) and each tensor's name, dtype, shape, bytes."""
    h = hashlib.sha256()
    body = {k: v for k, v in meta.items() if k != "content_sha256"}
    h.update(json.dumps(body, sort_keys=True).encode())
    for name in sorted(tensors):
        t = tensors[name].contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes())
    return h.hexdigest()


def _parse(data: bytes, path: Path) -> tuple[MonitorInfo, dict[str, torch.Tensor]]:
    """Validate the whole file and return its info and tensors, or raise MonitorFileError."""
    if len(data) < 8:
        raise MonitorFileError(f"{path}: truncated ({len(data)} bytes)")
    (header_len,) = struct.unpack("<Q", data[:8])
    if header_len > min(_MAX_HEADER_BYTES, len(data) - 8):
        raise MonitorFileError(f"{path}: truncated or corrupt header (length {header_len})")
    try:
        header = json.loads(data[8 : 8 + header_len])
        meta = header.get("__metadata__") or {}
        tensors = st_load(data)
    except Exception as exc:  # safetensors raises its own error types; all mean corrupt
        raise MonitorFileError(f"{path}: corrupt or truncated safetensors data ({exc})") from exc
    if not isinstance(meta, dict):
        raise MonitorFileError(f"{path}: metadata is not a mapping")
    if meta.get("format") != FORMAT_NAME:
        raise MonitorFileError(f"{path}: not a safety monitor (format={meta.get('format')!r})")
    for name, t in tensors.items():
        if t.dtype != torch.float32 or not np.isfinite(t.numpy()).all():
            raise MonitorFileError(f"{path}: tensor {name!r} is not finite float32")
    if meta.get("content_sha256") != _content_digest(meta, tensors):
        raise MonitorFileError(f"{path}: checksum mismatch (file is corrupt)")
    info = MonitorInfo.from_metadata(meta, path)
    return info, tensors


__all__ = [
    "FORMAT_VERSION",
    "MonitorFileError",
    "MonitorInfo",
    "MonitorMismatchError",
    "SafetyMonitor",
    "check_matches",
]
