"""How early a perfect monitor could warn: the fallback replayed from the states before failures.

On unassisted synthetic drivers (no filter; the default circuit, one opponent), every tick of
the 4 s before each failure and a sample of the ticks more than 4 s from any failure are
replayed from a core snapshot, twice, for ``--horizon`` seconds: the driver's own action and
then the monitor's fallback policy, and the fallback policy from the start. From each
replay's margins the discounted safety value of the monitor's training (its shaping and γ) is
computed backwards, V_T = T(g_T), V_k = (1−γ)·T(g_k) + γ·min(T(g_k), V_{k+1}) (T(g) at a
failure): the fixed point a perfect critic of this fallback would have learned, truncated at
the horizon. That gives, per tick, an oracle Q̂(x, u_human) and V̂(x), and so the constraint
a perfect HCSF would check, Q̂ < γ_f·V̂ (γ_f: ``--gamma-filter``, the study's 0.7), beside the learned monitor's Q < γ_f·V on the same
ticks. Per lead-time window (those of ``warnings.csv``): the share of ticks the state is
already lost (the fallback fails from it), the driver's action is lost (the fallback fails
after it), the oracle and the learned constraints fire, and V ≤ 0 (learned).

What it answers: whether the issue-16 goal "HCSF's constraint violated on ≥ 50% of the ticks
1–2 s before a failure" is within reach of a better critic, or whether the states that far
ahead are still safe under the driver's own action (then a correct monitor leaves them alone).

Run: ``make bench BENCH=recoverable`` or
``PYTHONPATH=platform:analysis python tests/bench/bench_recoverable.py [--monitor FILE]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from hcsf.safety.loading import load_monitor, packaged_monitor
from hcsf.safety.monitor import SafetyMonitor
from hcsf.safety.shaping import MarginShaping
from hcsf.sim.controls import increment_from_absolute
from hcsf.sim.core import BatchedRaceCore, CoreConfig
from hcsf.sim.drivers import SyntheticDriver
from hcsf.sim.track import Track
from hcsf.sim.track_io import default_circuit
from hcsf.study.warning_windows import FAR_S, WINDOWS_S, lead_times

HZ = 30.0


def unassisted(track: Track, skill: int, drivers: int, minutes: float, seed: int) -> dict:
    """Drive ``drivers`` synthetic drivers without a filter; keep every tick's snapshot, the
    driver's action and each car's lead time to the failure ending its episode. (The loop of
    `hcsf.study.simulated_drive.drive`, without filters and with snapshots, which it has no
    place for.)"""
    core = BatchedRaceCore(track, drivers, CoreConfig(n_opponents=1, max_episode_steps=None))
    gaps = np.random.default_rng([seed, skill]).uniform(*CoreConfig().opponent_start_gap, drivers)
    core.reset(seed=seed, opponent_gap=gaps)
    driver = SyntheticDriver(core.line, skill, n_cars=drivers, session=1, seed=seed)
    driver.reset()
    ticks = round(minutes * 60 * HZ)
    snaps, actions = [], np.empty((ticks, drivers, 3))
    failures: list[list[float]] = [[] for _ in range(drivers)]
    resets: list[list[float]] = [[] for _ in range(drivers)]
    for t in range(ticks):
        snaps.append(core.snapshot(np.arange(drivers)))
        actions[t] = increment_from_absolute(driver.act(core.view()), core.controls[:drivers], HZ)
        _, _, terminated, _, info = core.step(actions[t])
        for i in np.flatnonzero(terminated):
            if info["failure"][i]:
                failures[i].append((t + 1) / HZ)
            resets[i].append((t + 1) / HZ)
        if terminated.any():
            rows = np.flatnonzero(terminated)
            core.reset_envs(rows)
            driver.reset(rows)
    times = np.arange(ticks) / HZ
    lead = np.empty((ticks, drivers))
    known = np.empty((ticks, drivers), bool)
    for i in range(drivers):
        lead[:, i], known[:, i] = lead_times(
            times, np.array(failures[i]), np.array(resets[i]), end_s=ticks / HZ
        )
    return {
        "snaps": snaps,
        "actions": actions,
        "lead": lead,
        "known": known,
        "failures": sum(len(f) for f in failures),
    }


def pick(drive: dict, far_sample: int, seed: int) -> pd.DataFrame:
    """The (tick, car) pairs to replay: every tick ≤ 4 s before a failure, a sample of the far ones."""
    lead, known = drive["lead"], drive["known"]
    near = np.argwhere(lead <= FAR_S)
    far = np.argwhere(known & (lead > FAR_S))
    rng = np.random.default_rng(seed)
    far = far[rng.choice(len(far), min(far_sample, len(far)), replace=False)]
    both = np.concatenate([near, far])
    return pd.DataFrame(
        {"tick": both[:, 0], "car": both[:, 1], "lead": lead[both[:, 0], both[:, 1]]}
    )


def oracle_values(
    track: Track,
    drive: dict,
    rows: pd.DataFrame,
    monitor: SafetyMonitor,
    horizon_s: float,
) -> pd.DataFrame:
    """Replay each row twice (the driver's action then the fallback; the fallback throughout)
    and add the oracle Q̂, V̂ and whether each replay failed; plus the learned Q and V."""
    cfg = monitor.info.training["config"]
    shaping = MarginShaping(**monitor.info.training["margin_shaping"])
    gamma = float(cfg["discount"])
    k = len(rows)
    snap = {
        key: np.concatenate(
            [drive["snaps"][t][key][c : c + 1] for t, c in zip(rows.tick, rows.car, strict=True)]
        )
        for key in drive["snaps"][0]
    }
    core = BatchedRaceCore(track, 2 * k, CoreConfig(n_opponents=1, max_episode_steps=None))
    core.reset(seed=0)
    core.restore(np.arange(k), snap)
    core.restore(np.arange(k, 2 * k), snap)
    policy, critic = monitor.policy.cpu().eval(), monitor.critic.cpu().eval()
    u_human = drive["actions"][rows.tick.to_numpy(), rows.car.to_numpy()]
    obs = core.observe().astype(np.float32)
    with torch.no_grad():
        o = torch.as_tensor(obs[:k])
        u_fb = policy.deterministic(o)
        v_learned = critic.min_q(o, u_fb).numpy()
        q_learned = critic.min_q(o, torch.as_tensor(u_human, dtype=torch.float32)).numpy()
    steps = round(horizon_s * HZ)
    g = np.empty((steps, 2 * k))
    failed = np.empty((steps, 2 * k), bool)
    for s in range(steps):
        with torch.no_grad():
            action = policy.deterministic(torch.as_tensor(obs)).numpy().astype(np.float64)
        if s == 0:
            action[:k] = u_human
        obs, _, _, _, info = core.step(action)
        obs = obs.astype(np.float32)
        g[s], failed[s] = info["margin"], info["failure"]
    value = shaping.apply(g[-1])
    ever = failed.any(axis=0)
    for s in range(steps - 1, -1, -1):
        h = shaping.apply(g[s])
        value = np.where(failed[s], h, (1 - gamma) * h + gamma * np.minimum(h, value))
    return rows.assign(
        q_oracle=value[:k],
        v_oracle=value[k:],
        human_lost=ever[:k],
        state_lost=ever[k:],
        q=q_learned,
        v=v_learned,
    )


def windows(data: pd.DataFrame, gamma_filter: float) -> pd.DataFrame:
    """Shares per lead-time window ((lo, hi], as warnings.csv) and for the far ticks, with
    HCSF's constraint at ``gamma_filter``."""
    data = data.assign(
        oracle_fires=data.q_oracle < gamma_filter * data.v_oracle,
        learned_fires=data.q < gamma_filter * data.v,
        v_le0=data.v <= 0,
        v_oracle_le0=data.v_oracle <= 0,
    )
    edges = [WINDOWS_S[0][0], *(hi for _, hi in WINDOWS_S)]
    labels = [f"{lo:g}-{hi:g} s" for lo, hi in WINDOWS_S]
    data["window"] = pd.cut(data["lead"], edges, labels=labels).astype(object)
    data.loc[data["lead"] > FAR_S, "window"] = f"> {FAR_S:g} s"
    cols = [
        "state_lost",
        "human_lost",
        "v_oracle_le0",
        "oracle_fires",
        "v_le0",
        "learned_fires",
    ]
    table = data.groupby("window", sort=False)[cols].mean()
    table["ticks"] = data.groupby("window", sort=False).size()
    both = data.groupby("window", sort=False).apply(
        lambda w: (w.oracle_fires & w.learned_fires).sum() / max(w.oracle_fires.sum(), 1),
        include_groups=False,
    )
    table["learned_catches_oracle"] = both
    return table.reindex([*labels, f"> {FAR_S:g} s"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--monitor", type=Path, default=None, help="default: the shipped monitor")
    ap.add_argument("--skill", type=int, default=1)
    ap.add_argument("--drivers", type=int, default=8)
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--horizon", type=float, default=10.0, help="seconds each replay runs")
    ap.add_argument("--far-sample", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--gamma-filter", type=float, default=0.7, help="HCSF's γ (the study's: 0.7)")
    ap.add_argument("--out", type=Path, default=Path("out/bench/recoverable.json"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    track = default_circuit()
    monitor = load_monitor(args.monitor or packaged_monitor(), track)
    t0 = time.perf_counter()
    drive = unassisted(track, args.skill, args.drivers, args.minutes, args.seed)
    rows = pick(drive, args.far_sample, args.seed)
    data = oracle_values(track, drive, rows, monitor, args.horizon)
    table = windows(data, args.gamma_filter)
    wall = time.perf_counter() - t0
    print(
        f"skill {args.skill}, {args.drivers} drivers x {args.minutes:g} min unassisted: "
        f"{drive['failures']} failures; {len(rows)} ticks replayed for {args.horizon:g} s "
        f"in {wall:.0f} s; HCSF's γ = {args.gamma_filter:g}"
    )
    print(table.to_string(float_format=lambda x: f"{x:.3f}"))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "monitor": str(args.monitor or "shipped"),
        "args": {k: str(v) for k, v in vars(args).items()},
        "failures": drive["failures"],
        "wall_s": round(wall, 1),
        "windows": json.loads(table.to_json(orient="index")),
    }
    args.out.write_text(json.dumps(record, indent=1), encoding="utf-8")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
