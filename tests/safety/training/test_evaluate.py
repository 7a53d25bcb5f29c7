"""hcsf evaluate-monitor on the smoke monitor: figures, files and refusals."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from hcsf.safety.loading import MonitorLoadError, load_monitor
from hcsf.safety.monitor import SafetyMonitor
from hcsf.safety.training.config import TrainConfig
from hcsf.safety.training.evaluate import (
    FAILURE_KINDS,
    RECOVERY_POLICIES,
    EvaluationError,
    StartStates,
    evaluate,
    failure_kind,
    rollout,
)
from hcsf.sim import observation as ob
from hcsf.sim.core import BatchedRaceCore
from hcsf.sim.drivers import ExpertDriver
from hcsf.sim.track_io import default_circuit

pytestmark = pytest.mark.slow


def test_cli_writes_monitor_json_consistent_with_its_confusion(
    smoke_run: Path, tmp_path: Path, run_cli
) -> None:
    out = tmp_path / "eval"
    code, stdout, _ = run_cli(
        "evaluate-monitor", "--monitor", smoke_run / "monitor.safetensors", "--out", out,
        "--states", "40", "--cars", "20",
    )  # fmt: skip
    assert code == 0, stdout
    assert "fallback failure rate" in stdout and "V sign accuracy" in stdout
    data = json.loads((out / "monitor.json").read_text(encoding="utf-8"))
    assert data["states"] == 40
    c = data["confusion"]
    cells = [
        c[p][o] for p in ("predicted_safe", "predicted_unsafe") for o in ("survived", "failed")
    ]
    assert sum(cells) == 40
    failed = c["predicted_safe"]["failed"] + c["predicted_unsafe"]["failed"]
    assert data["failure_rate"] == pytest.approx(failed / 40)
    correct = c["predicted_safe"]["survived"] + c["predicted_unsafe"]["failed"]
    assert data["sign_accuracy"] == pytest.approx(correct / 40)
    if failed:
        assert data["unsafe_recall"] == pytest.approx(c["predicted_unsafe"]["failed"] / failed)
    else:
        assert data["unsafe_recall"] is None
    assert "failing starts V flags" in stdout
    assert list(data["failure_kinds"]) == list(FAILURE_KINDS[1:])
    assert sum(data["failure_kinds"].values()) == failed
    assert data["margin"]["start"]["min"] > 0.0  # start states are not failed
    assert "<pre>" in (out / "monitor.html").read_text(encoding="utf-8")
    card = (out / "model-card.md").read_text(encoding="utf-8")
    assert f"fallback failure rate: {data['failure_rate']:.1%}" in card
    assert "sha256" in card and "`replay_size`" in card and "track `hcsf-ring`" in card
    assert "trained in the embedded simulator" in card and "not in Assetto Corsa" in card


def test_evaluation_is_reproducible(smoke_run: Path) -> None:
    track = default_circuit()
    monitor = load_monitor(smoke_run / "monitor.safetensors", track)
    a = evaluate(monitor, track, states=15, cars=15, seed=3)
    b = evaluate(monitor, track, states=15, cars=15, seed=3)
    assert a.to_json() == b.to_json()


def test_monitors_drawn_with_the_same_monitor_share_their_start_states(
    smoke_run: Path, tmp_path: Path, run_cli
) -> None:
    track = default_circuit()
    smoke = load_monitor(smoke_run / "monitor.safetensors", track)
    other = SafetyMonitor.initialised(smoke.info, seed=7)  # same layout, other weights
    own = evaluate(other, track, states=15, cars=15, seed=3)
    shared = evaluate(other, track, states=15, cars=15, seed=3, draw_with=smoke)
    # A monitor file draws like the loaded monitor, and the result names it by path and digest.
    smoke_file = smoke_run / "monitor.safetensors"
    reference = evaluate(smoke, track, states=15, cars=15, seed=3, draw_with=smoke_file)
    # The start states (their margins) are the smoke monitor's, not the other's own draw.
    assert shared.margin["start"] == reference.margin["start"]
    assert own.margin["start"] != reference.margin["start"]
    assert own.settings["drawn_with"] == "evaluated monitor"
    assert shared.settings["drawn_with"] == "another monitor"
    digest = hashlib.sha256(smoke_file.read_bytes()).hexdigest()
    assert reference.settings["drawn_with"] == f"{smoke_file} (sha256 {digest})"
    path = other.save(tmp_path / "other.safetensors")
    code, stdout, _ = run_cli(
        "evaluate-monitor", "--monitor", path, "--draw-with", smoke_run / "monitor.safetensors",
        "--states", "15", "--cars", "15", "--seed", "3",
    )  # fmt: skip
    assert code == 0, stdout
    assert "start states drawn with" in stdout and "sha256" in stdout
    code, _, err = run_cli("evaluate-monitor", "--draw-with", tmp_path / "missing.safetensors")
    assert code == 2 and "missing.safetensors" in err


def test_a_monitor_for_another_track_is_refused(smoke_run: Path, tmp_path: Path, run_cli):
    monitor = SafetyMonitor.load(smoke_run / "monitor.safetensors")
    info = monitor.info.__class__(**{**monitor.info.__dict__, "track_id": "silverstone_gp"})
    other = SafetyMonitor(monitor.critic, monitor.policy, info).save(tmp_path / "other.safetensors")
    code, _, err = run_cli("evaluate-monitor", "--monitor", other, "--states", "5")
    assert code == 2 and "track_id" in err and "silverstone_gp" in err
    with pytest.raises(MonitorLoadError, match="cannot read"):
        load_monitor(tmp_path / "missing.safetensors", default_circuit())


def test_figures_are_over_recoverable_states_and_all_drawn_ones_are_reported(
    smoke_run: Path,
) -> None:
    track = default_circuit()
    monitor = load_monitor(smoke_run / "monitor.safetensors", track)
    r = evaluate(monitor, track, states=20, cars=20, seed=5)
    d = r.drawn
    assert d["states"] >= 20
    assert set(d["survival_by_policy"]) == set(RECOVERY_POLICIES)
    # Recoverable = some policy survived: at least as many as the best single policy.
    assert d["recoverable_share"] >= max(d["survival_by_policy"].values())
    # Among all drawn states the fallback fails at least as often as among recoverable ones.
    assert d["failure_rate"] >= r.failure_rate - 1e-12
    assert d["failure_rate"] == pytest.approx(1.0 - d["survival_by_policy"]["fallback"])


def test_a_start_state_replays_the_same_under_the_same_policy(smoke_run: Path) -> None:
    track = default_circuit()
    monitor = load_monitor(smoke_run / "monitor.safetensors", track)
    search = StartStates(monitor, track, cars=8, n_opponents=2, seed=1, cfg=TrainConfig())
    snap, g0 = search.take(6, max_steps=50_000)
    assert snap["s"].shape == (6, 3) and (g0 > 0).all()
    expert = ExpertDriver(BatchedRaceCore(track, 1).line)

    def policy(core, obs):
        return expert.action(core.view(), core.controls[: core.n])

    a = rollout(track, snap, policy, horizon=60, n_opponents=2)
    b = rollout(track, snap, policy, horizon=60, n_opponents=2)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a[1] < 0, a[0])
    np.testing.assert_array_equal(a[3] > 0, a[0])  # a failure kind exactly where it failed


def test_a_failure_is_named_by_the_edge_or_the_opponent_bearing() -> None:
    bearing = ob.index("opponent_direction")
    obs = np.zeros((5, ob.OBS_DIM))
    obs[:, bearing] = np.radians([10.0, -170.0, 90.0, 0.0, 0.0]) / ob.OBS_SCALE[bearing]
    info = {
        "failure": np.array([True, True, True, True, False]),
        "out_of_track": np.array([False, False, False, True, False]),
    }
    names = [FAILURE_KINDS[k] for k in failure_kind(info, obs)]
    assert names == [
        "collision_ahead",
        "collision_behind",
        "collision_beside",
        "out_of_track",
        "none",
    ]


def test_too_few_recoverable_states_is_an_error_not_a_hang(smoke_run: Path) -> None:
    track = default_circuit()
    monitor = load_monitor(smoke_run / "monitor.safetensors", track)
    with pytest.raises(EvaluationError, match="recoverable start states among"):
        evaluate(monitor, track, states=50, cars=10, seed=2, max_draws=5)
