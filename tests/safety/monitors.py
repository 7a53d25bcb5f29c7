"""Monitors for the safety tests and benchmarks: real networks, built deterministically.

A plain module, not a conftest, so that tests/bench/bench_filters.py builds the same ones.
"""

from __future__ import annotations

from hcsf.safety.monitor import MonitorInfo, SafetyMonitor

PAPER_LAYOUT = dict(
    obs_layout_id="paper-133-v1",
    obs_layout_hash="sha256:test-layout",
    car_id="bmw_z4_gt3",
    track_id="silverstone_gp",
)


def make_info(**overrides: object) -> MonitorInfo:
    """A MonitorInfo for the paper's 133/3 layout, with fields overridden as given."""
    values: dict[str, object] = dict(PAPER_LAYOUT, training={"steps": 0, "note": "untrained"})
    values.update(overrides)
    return MonitorInfo(**values)  # type: ignore[arg-type]


def interesting_monitor(
    hidden: tuple[int, ...] = (16, 16, 16), seed: int = 1, gain: float = 10.0, bias: float = 0.05
) -> SafetyMonitor:
    """A monitor whose Q varies strongly along the HCSF segment.

    The critics' action weights are multiplied by ``gain`` and their output biases raised by
    ``bias``, so that for random states the human input is often infeasible and the first
    feasible candidate often lies in the middle of the segment (the cases the fast HCSF must
    get exactly right).
    """
    import torch

    monitor = SafetyMonitor.initialised(make_info(hidden=hidden), seed=seed)
    with torch.no_grad():
        for q in (monitor.critic.q1, monitor.critic.q2):
            q.net[0].weight[:, monitor.obs_dim :] *= gain
            q.net[-1].bias += bias
    monitor.refresh()
    return monitor
