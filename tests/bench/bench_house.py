"""Benchmark: behaviour unchanged by a restructuring (issue 27, "one house").

Run with `make bench BENCH=house` (figures: docs/benchmarks.md, "Issue 27"), or against
another tree (a baseline) with `BENCH_HOUSE_TREE=/path/to/tree` (its platform/ and analysis/
go first on PYTHONPATH, so its `hcsf` runs). Four figures, each a hash to compare between two
trees:

1. **a simulated study's steps**: `hcsf simulate-study` (``BENCH_HOUSE_PARTICIPANTS`` (6)
   participants, seed 3, sessions × ``BENCH_HOUSE_SCALE`` (0.1), one worker) into a fresh
   SQLite file; the sha256 of every recorded step column but `latency_ms` (the filter's
   decision time, a wall-clock measure) in (run, tick) order, and of every event.
2. **the analysis of one export**: `hcsf analyze --no-static` of ``BENCH_HOUSE_EXPORT`` (else
   the export of part 1); the sha256 of stats.json without `provenance.analysed_at` (the
   time of the analysis, which must differ) and with every name in ``BENCH_HOUSE_RENAMED``
   (``old=new,...``) written back under its old name, so that a renamed metric compares.
3. the stats.json's own sha256 as it is, for the record.
4. **a tiny training run** (the smoke configuration, 2,400 environment steps with a checkpoint
   every 800, then resumed to 3,200): the sha256 of every checkpoint's payload but its
   wall-clock seconds, of the log but its timing columns (`wall_s`, `env_steps_per_s`,
   `grad_steps_per_s`), and of the monitor file's tensors.

Prints and writes out/bench/house.json (or ``BENCH_HOUSE_OUT``).
"""

from __future__ import annotations

import hashlib
import json
import os
import sqlite3
import subprocess
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
TREE = Path(os.environ.get("BENCH_HOUSE_TREE", REPO_ROOT))
PARTICIPANTS = int(os.environ.get("BENCH_HOUSE_PARTICIPANTS", "6"))
SCALE = float(os.environ.get("BENCH_HOUSE_SCALE", "0.1"))
EXPORT = os.environ.get("BENCH_HOUSE_EXPORT")
RENAMED = dict(
    pair.split("=", 1) for pair in os.environ.get("BENCH_HOUSE_RENAMED", "").split(",") if pair
)
OUT = Path(os.environ.get("BENCH_HOUSE_OUT", REPO_ROOT / "out" / "bench" / "house.json"))


def hcsf(args: list[str], data_dir: Path) -> str:
    """Run the tree's `hcsf` command line; fail with its output unless it exits 0."""
    path = os.pathsep.join(str(TREE / root) for root in ("platform", "analysis"))
    env = {**os.environ, "PYTHONPATH": path, "HCSF_DATA_DIR": str(data_dir)}
    done = subprocess.run([sys.executable, "-m", "hcsf.cli", *args], env=env,
                          capture_output=True, text=True, timeout=1800)  # fmt: skip
    if done.returncode != 0:
        raise SystemExit(f"hcsf {' '.join(args)} exited {done.returncode}:\n{done.stderr}")
    return done.stdout


def steps_hash(database: Path) -> tuple[str, int, int]:
    """sha256 of every step but its latency and of every event, in order; the two counts."""
    digest = hashlib.sha256()
    with sqlite3.connect(database) as con:
        columns = [r[1] for r in con.execute("PRAGMA table_info(step)") if r[1] != "latency_ms"]
        steps = con.execute(f"SELECT {', '.join(columns)} FROM step ORDER BY session_run_id, step")
        n_steps = 0
        for row in steps:
            digest.update(repr(row).encode())
            n_steps += 1
        events = con.execute("SELECT session_run_id, t, kind, value FROM event ORDER BY id")
        n_events = 0
        for row in events:
            digest.update(repr(row).encode())
            n_events += 1
    return digest.hexdigest()[:16], n_steps, n_events


def stats_hash(stats: Path) -> tuple[str, str]:
    """sha256 of stats.json without its time of analysis, old names restored; and as it is."""
    text = stats.read_text(encoding="utf-8")
    data = json.loads(text)
    data["provenance"].pop("analysed_at", None)
    comparable = json.dumps(data, sort_keys=True)
    for old, new in RENAMED.items():
        comparable = comparable.replace(new, old)
    return (
        hashlib.sha256(comparable.encode()).hexdigest()[:16],
        hashlib.sha256(text.encode()).hexdigest()[:16],
    )


TRAINING = """
import hashlib, json, tempfile
from pathlib import Path
import torch
from safetensors.torch import load_file
import hcsf
from hcsf.safety.training.checkpoint import list_checkpoints, read_checkpoint
from hcsf.safety.training.config import load_config
from hcsf.safety.training.logs import read_log
from hcsf.safety.training.sac import train

def digest(obj, h):
    if isinstance(obj, dict):
        for k in sorted(obj):
            if k != "wall_s":
                h.update(repr(k).encode())
                digest(obj[k], h)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            digest(v, h)
    elif isinstance(obj, torch.Tensor):
        h.update(obj.detach().cpu().contiguous().numpy().tobytes() + repr(obj.dtype).encode())
    else:
        h.update(repr(obj).encode())

def sha(obj):
    h = hashlib.sha256()
    digest(obj, h)
    return h.hexdigest()[:16]

smoke = Path(hcsf.__file__).parent / "data" / "safety" / "train_smoke.toml"
common = dict(learning_starts=400, log_every_env_steps=400, checkpoint_every_env_steps=800,
              checkpoints_kept=5)
with tempfile.TemporaryDirectory() as tmp:
    out = Path(tmp) / "run"
    train(load_config(smoke, total_env_steps=2400, **common), out, echo=lambda _: None)
    train(load_config(smoke, total_env_steps=3200, **common), out, resume=True, echo=lambda _: None)
    kept = sorted(list_checkpoints(out / "checkpoints"))
    timing = ("wall_s", "env_steps_per_s", "grad_steps_per_s")
    rows = [{k: v for k, v in r.items() if k not in timing} for r in read_log(out / "train_log.csv")]
    print(json.dumps({"checkpoints": [sha([read_checkpoint(p) for p in kept]), len(kept)],
                      "log": [sha(rows), len(rows)],
                      "monitor_tensors": sha(load_file(out / "monitor.safetensors"))}))
"""


def training_hashes() -> dict:
    """Part 4, run by the tree's `hcsf` in a process of its own."""
    path = os.pathsep.join(str(TREE / root) for root in ("platform", "analysis"))
    done = subprocess.run([sys.executable, "-c", TRAINING], env={**os.environ, "PYTHONPATH": path},
                          capture_output=True, text=True, timeout=1800)  # fmt: skip
    if done.returncode != 0:
        raise SystemExit(f"the training run failed:\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="bench-house-") as tmp:
        work = Path(tmp)
        database = work / "study.sqlite"
        url = f"sqlite:///{database}"
        hcsf(["--db", url, "simulate-study", "--participants", str(PARTICIPANTS), "--seed", "3",
              "--minutes-scale", str(SCALE), "--workers", "1", "--quiet"], work)  # fmt: skip
        steps, n_steps, n_events = steps_hash(database)
        export = Path(EXPORT) if EXPORT else work / "export"
        if not EXPORT:
            hcsf(["--db", url, "export", str(export)], work)
        hcsf(["analyze", str(export), "--out", str(work / "report"), "--no-static", "--quiet"],
             work)  # fmt: skip
        comparable, as_is = stats_hash(work / "report" / "stats.json")
    result = {
        "tree": str(TREE),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "participants": PARTICIPANTS,
        "minutes_scale": SCALE,
        "steps_sha256": steps,
        "steps": n_steps,
        "events": n_events,
        "export": str(export) if EXPORT else "the simulated study's",
        "renamed": RENAMED,
        "stats_sha256_comparable": comparable,
        "stats_sha256_as_is": as_is,
        "training": training_hashes(),
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
