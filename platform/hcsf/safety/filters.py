"""The safety filters behind one interface: ``decide(observation, u_human) -> Decision``.

The filters are the *kinds* a protocol condition names in its ``filter`` key; the study's
condition codes and labels are data (study_protocol/), and ``hcsf.study.conditions`` builds a
condition's filter with its parameters.

- ``none``: the human input, unchanged.
- ``lrsf`` (least-restrictive, paper eq. LRSF): u_human when V(x) > threshold, else u_fb(x).
- ``hcsf`` (human-centred, paper Def. HCSF with the Q-CBF constraint): among N candidates
  u(λ) = (1 − λ)·u_human + λ·u_fb(x), λ on an even grid from 0 to 1, the one with the smallest λ
  (nearest the human input) such that Q(x, u(λ)) ≥ γ·V(x); u_fb when none qualifies.

The HCSF's fast search evaluates u_human first, then ascending blocks of the grid, and stops at
the first block holding a feasible candidate; the dense search (the paper's method, kept as the
oracle) evaluates every candidate. Both evaluate every candidate with the same call on the
same block shape, so both see the same bits and return the same index (docs/safety.md).

Every decision validates its inputs: a wrong shape, a non-finite value or a human input outside
[-1, 1] raises :class:`InvalidInputError`. :meth:`SafetyFilter.decide_or_fallback` is the
runner's entry point: it never raises for bad input and always returns a finite action.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np

from hcsf.safety.monitor import SafetyMonitor

F32 = np.float32
KINDS = ("hcsf", "lrsf", "none")
"""The filter kinds: the values of a protocol condition's ``filter`` key."""
_RANGE_TOLERANCE = 1e-6


class InvalidInputError(ValueError):
    """An observation or human input the filter refuses: wrong shape, out of range, non-finite."""


class NonFiniteInputError(InvalidInputError):
    """An observation or human input holding NaN or an infinity."""


@dataclass(frozen=True)
class FilterParams:
    """The filters' design parameters, as data.

    Parameters
    ----------
    gamma : float
        HCSF's Q-CBF rate, in [0, 1) (paper: 0.7).
    n_candidates : int
        Number of HCSF candidates on the segment, >= 2 (paper: 2000).
    threshold : float
        LRSF switches to the fallback when V(x) <= threshold (paper: 0).
    block_size, max_block_size : int
        The HCSF search evaluates candidates in blocks whose sizes start at ``block_size`` and
        double up to ``max_block_size``.
    search : str
        ``"fast"`` (early stop) or ``"dense"`` (every candidate; the oracle).
    emergency_action : tuple of float
        Applied when no fallback action can be computed (non-finite observation before any
        valid one): default hold the steering, release the throttle, press the brake.
    obs_dim, action_dim : int
        Input sizes for a filter without a monitor (taken from the monitor otherwise).
    """

    gamma: float = 0.7
    n_candidates: int = 2000
    threshold: float = 0.0
    block_size: int = 32
    max_block_size: int = 256
    search: str = "fast"
    emergency_action: tuple[float, ...] = (0.0, -1.0, 1.0)
    obs_dim: int = 133
    action_dim: int = 3

    def __post_init__(self) -> None:
        checks = [
            ("gamma", 0.0 <= self.gamma < 1.0, "must be in [0, 1)"),
            ("n_candidates", int(self.n_candidates) >= 2, "must be >= 2"),
            ("threshold", math.isfinite(self.threshold), "must be finite"),
            ("block_size", int(self.block_size) >= 1, "must be >= 1"),
            ("max_block_size", self.max_block_size >= self.block_size, "must be >= block_size"),
            ("search", self.search in ("fast", "dense"), "must be 'fast' or 'dense'"),
            (
                "emergency_action",
                len(self.emergency_action) == self.action_dim
                and all(math.isfinite(a) and -1.0 <= a <= 1.0 for a in self.emergency_action),
                f"must hold {self.action_dim} finite values in [-1, 1]",
            ),
        ]
        for name, ok, why in checks:
            if not ok:
                raise ValueError(f"filter parameter {name}={getattr(self, name)!r} {why}")

    @classmethod
    def from_mapping(cls, values: Mapping[str, object]) -> FilterParams:
        """Build from a mapping (e.g. a TOML table), refusing unknown keys by name."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown filter parameter(s) {unknown}; known: {sorted(known)}")
        data = dict(values)
        if "emergency_action" in data:
            data["emergency_action"] = tuple(data["emergency_action"])  # type: ignore[arg-type]
        return cls(**data)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Decision:
    """One filter decision: everything the recorder and the analysis need.

    Attributes
    ----------
    u_human : ndarray
        The human input as received (float32; may hold NaN when ``fault`` is set).
    u : ndarray
        The applied input (float32, always finite, inside [-1, 1]).
    intervened : bool
        Whether the filter replaced or modified the human input.
    q_human, v : float or None
        Q(x, u_human) and V(x) = Q(x, u_fb(x)); None where no monitor evaluated them.
    lam : float
        The chosen λ: 0 for the human input, 1 for the fallback.
    candidate_index : int or None
        HCSF's index of the chosen candidate on its grid (λ = index / (N − 1)).
    constraint_met : bool or None
        HCSF: whether the applied candidate satisfies Q ≥ γ·V (False when none did).
    latency_s : float
        Wall time of the decision, seconds.
    fault : str or None
        Why the input was refused when the decision came from the safe path.
    """

    u_human: np.ndarray
    u: np.ndarray
    intervened: bool
    q_human: float | None
    v: float | None
    lam: float
    candidate_index: int | None
    constraint_met: bool | None
    latency_s: float
    fault: str | None = None

    def as_record(self) -> dict[str, object]:
        """Plain Python values (lists, floats, None) for a recorder or JSON."""
        return {
            "u_human": [float(v) for v in self.u_human],
            "u": [float(v) for v in self.u],
            "intervened": bool(self.intervened),
            "q_human": self.q_human,
            "v": self.v,
            "lam": float(self.lam),
            "candidate_index": self.candidate_index,
            "constraint_met": self.constraint_met,
            "latency_s": float(self.latency_s),
            "fault": self.fault,
        }


@dataclass
class _Probe:
    """The per-state quantities every monitor-based decision starts from."""

    u_fb: np.ndarray
    base: np.ndarray
    q_human: float
    v: float
    lower_twin_at_human: int = 0


class SafetyFilter(ABC):
    """Base of the three filters: input checks, timing, and the always-finite safe path.

    A filter keeps small scratch buffers and the last fallback action: use one filter per
    control loop (thread).
    """

    kind: ClassVar[str]

    def __init__(self, monitor: SafetyMonitor | None, params: FilterParams | None = None) -> None:
        self.params = params or FilterParams()
        self.monitor = monitor
        self.obs_dim = monitor.obs_dim if monitor else self.params.obs_dim
        self.action_dim = monitor.action_dim if monitor else self.params.action_dim
        self._emergency = np.asarray(self.params.emergency_action, dtype=F32)
        if self._emergency.shape != (self.action_dim,):
            raise ValueError(
                f"emergency_action has {self._emergency.size} values, the monitor "
                f"{self.action_dim} action channels"
            )
        self._last_fallback: np.ndarray | None = None
        self._pair = np.empty((2, self.action_dim), dtype=F32)

    # --- the interface ------------------------------------------------------------------

    def decide(self, observation: np.ndarray, u_human: np.ndarray) -> Decision:
        """Filter one human input for one observation.

        Raises
        ------
        InvalidInputError
            The observation or input has the wrong shape, is out of range
            (:class:`NonFiniteInputError` for NaN or infinity).
        """
        start = time.perf_counter()
        obs, u = self._checked(observation, u_human)
        fields_ = self._decide(obs, u)
        return Decision(u_human=u, latency_s=time.perf_counter() - start, **fields_)

    def decide_or_fallback(self, observation: np.ndarray, u_human: np.ndarray) -> Decision:
        """The runner's entry point: :meth:`decide`, or the safe path when the input is refused.

        Never raises for bad input; the returned ``u`` is always finite and inside [-1, 1].
        """
        try:
            return self.decide(observation, u_human)
        except InvalidInputError as exc:
            return self.fallback_decision(observation, u_human, str(exc))

    def fallback_decision(
        self, observation: np.ndarray, u_human: np.ndarray, reason: str
    ) -> Decision:
        """A decision applying the safest available finite action, with ``fault=reason``.

        With a finite observation and a monitor: u_fb(x). Otherwise: the most recent fallback
        action computed on a valid observation, or else ``params.emergency_action``.
        """
        start = time.perf_counter()
        u = self._emergency if self._last_fallback is None else self._last_fallback
        obs = _as_vector(observation, self.obs_dim)
        if self.monitor is not None and obs is not None and np.isfinite(obs).all():
            with np.errstate(over="ignore", invalid="ignore"):
                candidate = self.monitor.fallback_action(obs)
            if np.isfinite(candidate).all():  # else (the networks overflowed): kept as above
                u = candidate
        raw = _as_vector(u_human, self.action_dim)
        raw = np.full(self.action_dim, np.nan, dtype=F32) if raw is None else raw
        return Decision(
            u_human=raw,
            u=u.copy(),
            intervened=True,
            q_human=None,
            v=None,
            lam=1.0,
            candidate_index=None,
            constraint_met=None,
            latency_s=time.perf_counter() - start,
            fault=reason,
        )

    # --- shared pieces ----------------------------------------------------------------------

    @abstractmethod
    def _decide(self, obs: np.ndarray, u_human: np.ndarray) -> dict[str, object]:
        """The filter's rule on checked float32 inputs; returns Decision fields."""

    def _checked(self, observation: object, u_human: object) -> tuple[np.ndarray, np.ndarray]:
        """float32 copies of the inputs, or InvalidInputError naming what is wrong."""
        obs = _checked_vector("observation", observation, self.obs_dim)
        u = _checked_vector("u_human", u_human, self.action_dim)
        if not (np.abs(u) <= 1.0).all():
            if not (np.abs(u) <= 1.0 + _RANGE_TOLERANCE).all():
                raise InvalidInputError(f"u_human {u.tolist()} is outside [-1, 1]")
            np.clip(u, F32(-1.0), F32(1.0), out=u)
        return obs, u

    def _probe(self, obs: np.ndarray, u_human: np.ndarray) -> _Probe:
        """u_fb(x), the critic's per-state layer, and Q at u_human and u_fb in one 2-row block."""
        assert self.monitor is not None
        with np.errstate(over="ignore", invalid="ignore"):  # one context: ~1 µs each
            u_fb = self.monitor.np_policy.action(obs)
            if not np.isfinite(u_fb).all():
                raise NonFiniteInputError("the fallback policy returned a non-finite action")
            self._last_fallback = u_fb
            base = self.monitor.np_critic.base(obs)
            pair = self._pair
            pair[0], pair[1] = u_human, u_fb
            twins = self.monitor.np_critic.q_pair(base, pair)
        if not np.isfinite(twins).all():
            raise NonFiniteInputError("the monitor's Q is not finite for this observation")
        q = np.minimum(twins[0], twins[1])
        return _Probe(
            u_fb=u_fb,
            base=base,
            q_human=float(q[0]),
            v=float(q[1]),
            lower_twin_at_human=int(twins[1, 0] < twins[0, 0]),
        )


class UnassistedFilter(SafetyFilter):
    """No filter: the human input is applied unchanged (Q and V logged when a monitor is given)."""

    kind = "none"

    def _decide(self, obs: np.ndarray, u_human: np.ndarray) -> dict[str, object]:
        q_h = v = None
        if self.monitor is not None:
            probe = self._probe(obs, u_human)
            q_h, v = probe.q_human, probe.v
        return dict(
            u=u_human.copy(),
            intervened=False,
            q_human=q_h,
            v=v,
            lam=0.0,
            candidate_index=None,
            constraint_met=None,
        )


class LRSFFilter(SafetyFilter):
    """Least-restrictive filter: u_human while V(x) > threshold, else the fallback action."""

    kind = "lrsf"

    def _decide(self, obs: np.ndarray, u_human: np.ndarray) -> dict[str, object]:
        probe = self._probe(obs, u_human)
        keep = probe.v > self.params.threshold
        return dict(
            u=u_human.copy() if keep else probe.u_fb.copy(),
            intervened=not keep,
            q_human=probe.q_human,
            v=probe.v,
            lam=0.0 if keep else 1.0,
            candidate_index=None,
            constraint_met=None,
        )


@dataclass(frozen=True)
class CandidateGrid:
    """HCSF's λ grid split for evaluation: index 0 and N−1 go in the probe, the rest in blocks.

    The interior indices 1 … N−2 are cut into consecutive ascending blocks whose sizes start
    at ``first`` and double up to ``largest``: a shallow intervention costs one small block, a
    deep one few large blocks. ``lam1[k]`` holds the rows [λ, 1] of block k, (b_k, 2) float32.
    """

    n: int
    lambdas: np.ndarray = field(repr=False)
    blocks: tuple[np.ndarray, ...] = field(repr=False)
    lam1: tuple[np.ndarray, ...] = field(repr=False)

    @classmethod
    def build(cls, n: int, first: int, largest: int | None = None) -> CandidateGrid:
        """Grid λ_i = i/(n − 1); interior in blocks of ``first``, doubling up to ``largest``."""
        largest = first if largest is None else largest
        lambdas = np.linspace(0.0, 1.0, n)
        blocks, size, start = [], first, 1
        while start < n - 1:
            stop = min(start + size, n - 1)
            blocks.append(np.arange(start, stop))
            start, size = stop, min(2 * size, largest)
        lam1 = tuple(
            np.ascontiguousarray(
                np.stack([lambdas[b].astype(F32), np.ones(b.size, dtype=F32)], axis=1)
            )
            for b in blocks
        )
        return cls(n, lambdas, tuple(blocks), lam1)

    @property
    def n_blocks(self) -> int:
        return len(self.blocks)

    def candidate(self, index: int, u_human: np.ndarray, u_fb: np.ndarray) -> np.ndarray:
        """Candidate ``index``, (1 − λ)·u_human + λ·u_fb with λ as the blocks hold it, (A,)."""
        lam = F32(self.lambdas[index])
        return F32(1.0 - self.lambdas[index]) * u_human + lam * u_fb


class HCSFFilter(SafetyFilter):
    """Human-centred filter: the candidate nearest u_human with Q(x, u) ≥ γ·V(x)."""

    kind = "hcsf"

    def __init__(self, monitor: SafetyMonitor, params: FilterParams | None = None) -> None:
        super().__init__(monitor, params)
        self.grid = CandidateGrid.build(
            self.params.n_candidates, self.params.block_size, self.params.max_block_size
        )

    def _decide(self, obs: np.ndarray, u_human: np.ndarray) -> dict[str, object]:
        probe = self._probe(obs, u_human)
        index, met = self.search_index(probe, u_human)
        n = self.grid.n
        u = (
            u_human.copy()
            if index == 0
            else probe.u_fb.copy()
            if index == n - 1
            else self.grid.candidate(index, u_human, probe.u_fb)
        )
        return dict(
            u=u,
            intervened=index != 0,
            q_human=probe.q_human,
            v=probe.v,
            lam=float(self.grid.lambdas[index]),
            candidate_index=index,
            constraint_met=met,
        )

    def search_index(self, probe: _Probe, u_human: np.ndarray) -> tuple[int, bool]:
        """The chosen candidate index and whether it meets the constraint, by ``params.search``."""
        if self.params.search == "dense":
            return self.dense_index(probe, u_human)
        return self.fast_index(probe, u_human)

    def threshold(self, probe: _Probe) -> np.float64:
        """γ·V(x) as a float64 scalar, so every comparison with float32 Q is made in float64."""
        return np.float64(self.params.gamma) * np.float64(probe.v)

    def fast_index(self, probe: _Probe, u_human: np.ndarray) -> tuple[int, bool]:
        """Early-stopping search: u_human, then blocks in ascending λ, then the fallback."""
        threshold = self.threshold(probe)
        if probe.q_human >= threshold:
            return 0, True
        critic = self.monitor.np_critic  # type: ignore[union-attr]
        c0, c1 = critic.segment(probe.base, u_human, probe.u_fb)
        first = probe.lower_twin_at_human  # the twin more likely to reject goes first
        for k in range(self.grid.n_blocks):
            lam1 = self.grid.lam1[k]
            ok = critic.block(first, c0, c1, lam1) >= threshold
            if not ok.any():
                continue  # min(Q1, Q2) <= Q_first < threshold for the whole block
            ok &= critic.block(1 - first, c0, c1, lam1) >= threshold
            if ok.any():
                return int(self.grid.blocks[k][int(np.argmax(ok))]), True
            first = 1 - first  # the other twin rejected this block: try it first next time
        return self.grid.n - 1, probe.v >= threshold

    def dense_index(self, probe: _Probe, u_human: np.ndarray) -> tuple[int, bool]:
        """The oracle: Q of every candidate (same calls, same blocks), then the first feasible."""
        q = self.all_q(probe, u_human)
        ok = q >= self.threshold(probe)
        if ok.any():
            return int(np.argmax(ok)), True
        return self.grid.n - 1, False

    def all_q(self, probe: _Probe, u_human: np.ndarray) -> np.ndarray:
        """min-twin Q of all N candidates, (N,) float32, computed as the fast search does."""
        critic = self.monitor.np_critic  # type: ignore[union-attr]
        q = np.empty(self.grid.n, dtype=F32)
        q[0], q[-1] = probe.q_human, probe.v
        c0, c1 = critic.segment(probe.base, u_human, probe.u_fb)
        for k in range(self.grid.n_blocks):
            lam1 = self.grid.lam1[k]
            q[self.grid.blocks[k]] = np.minimum(
                critic.block(0, c0, c1, lam1), critic.block(1, c0, c1, lam1)
            )
        return q

    def probe(self, observation: np.ndarray, u_human: np.ndarray) -> _Probe:
        """The checked per-state probe (for tests and benchmarks)."""
        return self._probe(*self._checked(observation, u_human))


def one_batch_index(
    monitor: SafetyMonitor, obs: np.ndarray, u_human: np.ndarray, gamma: float, n: int
) -> tuple[int, np.ndarray]:
    """The paper's dense HCSF as one batch of all n candidates through the numpy critic.

    Not the oracle (another batch shape may round differently); used to compare speed and, in
    the benchmark, to count decisions that agree with the fast search.
    """
    obs32 = np.asarray(obs, dtype=F32)
    u_h = np.asarray(u_human, dtype=F32)
    u_fb = monitor.np_policy.action(obs32)
    lambdas = np.linspace(0.0, 1.0, n)
    acts = (1.0 - lambdas).astype(F32)[:, None] * u_h + lambdas.astype(F32)[:, None] * u_fb
    critic = monitor.np_critic
    base = critic.base(obs32)
    q = critic.min_rows(base, acts)
    ok = q >= np.float64(gamma) * np.float64(q[-1])
    return (int(np.argmax(ok)) if ok.any() else n - 1), q


FILTERS: dict[str, type[SafetyFilter]] = {
    f.kind: f for f in (HCSFFilter, LRSFFilter, UnassistedFilter)
}


def make_filter(
    kind: str,
    monitor: SafetyMonitor | None,
    params: FilterParams | Mapping[str, object] | None = None,
) -> SafetyFilter:
    """Build a filter of ``kind`` (``hcsf``, ``lrsf`` or ``none``: a condition's ``filter``).

    Parameters
    ----------
    kind : str
        The filter kind. A condition code is not a kind: build a protocol condition's filter
        with ``hcsf.study.conditions.filter_for``.
    monitor : SafetyMonitor or None
        Required for ``hcsf`` and ``lrsf``; optional for ``none`` (logs Q and V).
    params : FilterParams or mapping, optional
        Design parameters (γ, N, threshold, ...); a mapping is checked for unknown keys.
    """
    if kind not in FILTERS:
        hint = "; the kind without a filter is 'none', lower-case" if kind == "None" else ""
        raise ValueError(
            f"unknown filter kind {kind!r}; use one of {KINDS} (a condition's code is not a "
            f"kind: hcsf.study.conditions.filter_for builds a condition's filter){hint}"
        )
    if isinstance(params, Mapping):
        params = FilterParams.from_mapping(params)
    if kind != "none" and monitor is None:
        raise ValueError(f"filter {kind!r} needs a safety monitor")
    return FILTERS[kind](monitor, params)  # type: ignore[arg-type]


def _as_vector(value: object, size: int) -> np.ndarray | None:
    """A float32 vector of ``size`` from ``value``, or None when it cannot be one."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if arr.shape != (size,):
        return None
    with np.errstate(over="ignore"):
        return arr.astype(F32)


def _checked_vector(name: str, value: object, size: int) -> np.ndarray:
    """``value`` as a finite float32 vector of ``size``, or InvalidInputError naming the problem."""
    if isinstance(value, np.ndarray) and value.dtype == F32:
        arr = value.copy()  # a float32 array (the rig's observation): nothing to convert
    else:
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                arr = np.array(value, dtype=F32)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"{name} is not numeric ({exc})") from exc
    if arr.shape != (size,):
        raise InvalidInputError(f"{name} has shape {arr.shape}, expected ({size},)")
    if not np.isfinite(arr).all():
        original = np.asarray(value, dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(arr))
        shown = ", ".join(f"[{i}]={original[i]!r}" for i in bad[:5])
        more = f" and {bad.size - 5} more" if bad.size > 5 else ""
        raise NonFiniteInputError(f"{name} is not finite in float32 at {shown}{more}")
    return arr
