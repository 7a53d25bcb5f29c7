"""Benchmark: safety-monitor training throughput for a fixed short run of the default config.

Run with `make bench BENCH=train`. Trains the default configuration (paper-sized networks,
32 cars, 2 gradient steps per batched step) for a fixed number of environment steps and
reports environment steps/s and gradient steps/s after the learning starts. Baselines in the
same run: the batched simulator alone (32 cars, expert driver, no learning) and gradient steps
alone (same networks and batch, random data). Prints a table and writes out/bench/train.json.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from hcsf.safety.training.config import load_config, packaged_config
from hcsf.safety.training.logs import read_log
from hcsf.safety.training.sac import SafetySAC, pick_device, seed_everything, train
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import ExpertDriver
from hcsf.sim.track_io import default_circuit

ENV_STEPS = 64_000  # 2,000 batched steps of 32 cars
LEARNING_STARTS = 6_400
LOG_EVERY = 6_400


def bench_training() -> dict[str, float]:
    """The real training loop; throughput over the log rows after the learning started."""
    cfg = load_config(
        packaged_config("default"),
        total_env_steps=ENV_STEPS,
        learning_starts=LEARNING_STARTS,
        log_every_env_steps=LOG_EVERY,
        max_wall_seconds=0.0,
        checkpoint_every_seconds=0.0,
        progress_bar=False,
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = train(cfg, Path(tmp) / "run", echo=lambda _: None)
        wall = time.perf_counter() - t0
        rows = [r for r in read_log(result.log_path) if r["env_steps"] > LEARNING_STARTS]
    span = rows[-1]["wall_s"] - rows[0]["wall_s"]
    return {
        "env_steps": result.env_steps,
        "grad_steps": result.grad_steps,
        "wall_s": wall,
        "env_steps_per_s": (rows[-1]["env_steps"] - rows[0]["env_steps"]) / span,
        "grad_steps_per_s": (rows[-1]["grad_steps"] - rows[0]["grad_steps"]) / span,
    }


def bench_simulator(n_cars: int = 32, steps: int = 1_000) -> float:
    """Environment steps/s of the batched simulator alone (expert driver, two opponents)."""
    core = BatchedRaceCore(default_circuit(), n_cars, CoreConfig(n_opponents=2), seed=0)
    core.reset(seed=0)
    driver = ExpertDriver(core.line)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, _, _ = core.step(driver.action(core.view(), core.controls[:n_cars]))
        if term.any():
            core.reset_envs(np.flatnonzero(term))
    return n_cars * steps / (time.perf_counter() - t0)


def bench_gradient_steps(steps: int = 300) -> float:
    """Gradient steps/s of the learner alone on random minibatches of the default size."""
    cfg = load_config(packaged_config("default"))
    seed_everything(0, cfg.deterministic, cfg.torch_threads)
    agent = SafetySAC(cfg, pick_device(cfg.device))
    rng = np.random.default_rng(0)
    b = cfg.batch_size
    batch = {
        "obs": rng.normal(size=(b, 133)).astype(np.float32),
        "action": rng.uniform(-1, 1, (b, 3)).astype(np.float32),
        "g_next": rng.uniform(-1, 5, b).astype(np.float32),
        "next_obs": rng.normal(size=(b, 133)).astype(np.float32),
        "failed": rng.random(b) < 0.05,
    }
    t0 = time.perf_counter()
    for _ in range(steps):
        agent.update(batch, 0.992)
    return steps / (time.perf_counter() - t0)


def main() -> int:
    load = os.getloadavg()[0]
    sim = bench_simulator()
    grad = bench_gradient_steps()
    run = bench_training()
    report = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, load {load:.1f}",
        "python": sys.version.split()[0],
        "training": run,
        "baseline_simulator_env_steps_per_s": sim,
        "baseline_gradient_steps_per_s": grad,
    }
    print(f"machine: {report['machine']}, {report['date']}")
    print(f"{'measurement':<44}{'env steps/s':>14}{'grad steps/s':>14}")
    print(
        f"{'training loop (default config, 32 cars)':<44}"
        f"{run['env_steps_per_s']:>14,.0f}{run['grad_steps_per_s']:>14,.1f}"
    )
    print(f"{'simulator alone (32 cars, expert driver)':<44}{sim:>14,.0f}{'':>14}")
    print(f"{'gradient steps alone (batch 256, 3x256)':<44}{'':>14}{grad:>14,.1f}")
    print(f"fixed run: {run['env_steps']} env steps, {run['grad_steps']} grad steps, "
          f"{run['wall_s']:.1f} s")  # fmt: skip
    out = Path("out/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "train.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
