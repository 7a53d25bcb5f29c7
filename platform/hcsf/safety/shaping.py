"""Margin shaping: the sign-preserving transform of g that the critic's Bellman target reads.

The paper's critic learns from the plain margin g (metres). Any transform T with
sign(T(g)) = sign(g) keeps the failure set {g < 0}, and so the safety problem, while it
changes how far before a failure the discounted value turns negative (docs/training.md,
"How far ahead V can warn"). The simulator, the replay buffer and every evaluation keep the
raw margin: a failure is always g < 0 of the raw margin; only the target sees T(g).

* ``raw``: T(g) = g (the paper; V in metres);
* ``capped``: T(g) = min(g, cap_m) for g ≥ 0, ``failure_value`` for g < 0 (V in metres,
  within [failure_value, cap_m]);
* ``normalised``: T(g) = g / scale_m for g ≥ 0, ``failure_value`` for g < 0 (V without
  unit: margins in characteristic distances).

This module is numpy only (no torch), so run-time code and offline checks can use it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

SHAPINGS = ("raw", "capped", "normalised")


@dataclass(frozen=True)
class MarginShaping:
    """One margin transform and its parameters (see the module docstring).

    ``failure_value`` (< 0, in the shaped units) is what a failed state (g < 0) is worth;
    ``raw`` ignores it and keeps the failure's own overshoot, as the paper does.
    """

    kind: str = "raw"
    cap_m: float = 0.5
    scale_m: float = 0.5
    failure_value: float = -0.5

    def __post_init__(self) -> None:
        if self.kind not in SHAPINGS:
            raise ValueError(f"margin shaping {self.kind!r}: use one of {', '.join(SHAPINGS)}")
        for name in ("cap_m", "scale_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"margin shaping {name} must be > 0 and finite, got {value!r}")
        if not (math.isfinite(self.failure_value) and self.failure_value < 0):
            raise ValueError(
                f"margin shaping failure_value must be < 0 (a failure stays a failure), "
                f"got {self.failure_value!r}"
            )

    def apply(self, g: np.ndarray) -> np.ndarray:
        """T(g) element-wise, same dtype as ``g`` (float arrays); sign(T(g)) = sign(g)."""
        g = np.asarray(g)
        if self.kind == "raw":
            return g
        if self.kind == "capped":
            safe = np.minimum(g, self.cap_m)
        else:  # a tiny positive margin must not underflow to 0 (V <= 0 reads as unsafe)
            tiny = np.finfo(g.dtype).smallest_subnormal
            safe = np.where(g > 0, np.maximum(g / self.scale_m, tiny), g / self.scale_m)
        return np.where(g < 0, self.failure_value, safe).astype(g.dtype, copy=False)

    @property
    def unit(self) -> str:
        """What V's numbers mean under this shaping."""
        if self.kind == "raw":
            return "m (the paper's margin)"
        if self.kind == "capped":
            return f"m, safe margins capped at {self.cap_m:g} m, a failure worth {self.failure_value:g}"
        return f"margins in units of {self.scale_m:g} m, a failure worth {self.failure_value:g}"

    def to_dict(self) -> dict[str, Any]:
        """The parameters as a JSON-friendly dict (what a monitor file records)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> MarginShaping:
        """Read ``to_dict`` output; None or an empty dict (a monitor trained before shaping
        existed) is the paper's raw margin."""
        if not d:
            return cls()
        return cls(
            kind=str(d.get("kind", "raw")),
            cap_m=float(d.get("cap_m", 0.5)),
            scale_m=float(d.get("scale_m", 0.5)),
            failure_value=float(d.get("failure_value", -0.5)),
        )


def monitor_shaping(training: dict[str, Any]) -> MarginShaping:
    """The shaping a monitor was trained with, from its ``MonitorInfo.training`` summary
    (raw for monitors trained before shaping was recorded)."""
    return MarginShaping.from_dict(training.get("margin_shaping"))
