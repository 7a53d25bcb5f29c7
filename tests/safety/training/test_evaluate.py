"""hcsf evaluate-monitor on the smoke monitor: figures, files and refusals."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hcsf.safety.monitor import SafetyMonitor
from hcsf.safety.training.evaluate import EvaluationError, evaluate, load_monitor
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
    assert data["margin"]["start"]["min"] > 0.0  # start states are not failed
    assert "<pre>" in (out / "monitor.html").read_text(encoding="utf-8")


def test_evaluation_is_reproducible(smoke_run: Path) -> None:
    track = default_circuit()
    monitor = load_monitor(smoke_run / "monitor.safetensors", track)
    a = evaluate(monitor, track, states=15, cars=15, seed=3)
    b = evaluate(monitor, track, states=15, cars=15, seed=3)
    assert a.to_json() == b.to_json()


def test_a_monitor_for_another_track_is_refused(smoke_run: Path, tmp_path: Path, run_cli):
    monitor = SafetyMonitor.load(smoke_run / "monitor.safetensors")
    info = monitor.info.__class__(**{**monitor.info.__dict__, "track_id": "silverstone_gp"})
    other = SafetyMonitor(monitor.critic, monitor.policy, info).save(tmp_path / "other.safetensors")
    code, _, err = run_cli("evaluate-monitor", "--monitor", other, "--states", "5")
    assert code == 2 and "track_id" in err and "silverstone_gp" in err
    with pytest.raises(EvaluationError, match="cannot read"):
        load_monitor(tmp_path / "missing.safetensors", default_circuit())
