"""HCSF decision latency at N = 2000: the fast search against the dense ones, in one run.

For each random state and human input, on a paper-sized monitor (133 inputs, 3x256 hidden,
twin critics), the script times, side by side:

- ``fast``: HCSFFilter.decide with the early-stopping search (the deployed path);
- ``dense oracle``: HCSFFilter.decide with search="dense" (every candidate, same blocks);
- ``fast blocks F-L``: the fast search with block sizes doubling from F to L;
- ``dense numpy``: the paper's method, all N candidates in one numpy batch;
- ``dense torch``: the paper's method in torch, all N candidates in one batch;

and checks that fast and the oracle return the same candidate index for every state (and
counts agreement with the one-batch versions). The monitor is random-initialised, with its
critics' action weights scaled and output biases raised so that the human input is infeasible
for a realistic share of states (the paper's HCSF intervened 30.3% of the time).

Run: ``make bench BENCH=filters`` or
``PYTHONPATH=platform python tests/bench/bench_filters.py --states 400``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from hcsf.safety.filters import FilterParams, HCSFFilter, make_filter, one_batch_index
from hcsf.safety.monitor import MonitorInfo, SafetyMonitor


def realistic_monitor(gain: float, bias: float, seed: int = 2) -> SafetyMonitor:
    """Paper-sized random monitor with action weights x gain and output bias + bias."""
    info = MonitorInfo("bench-133", "sha256:bench", "bench-car", "bench-track")
    monitor = SafetyMonitor.initialised(info, seed=seed)
    with torch.no_grad():
        for q in (monitor.critic.q1, monitor.critic.q2):
            q.net[0].weight[:, monitor.obs_dim :] *= gain
            q.net[-1].bias += bias
    monitor.refresh()
    return monitor


def states(n: int, seed: int, obs_dim: int = 133) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random observations (per-state scale) and uniform human inputs."""
    rng = np.random.default_rng(seed)
    return [
        (
            rng.normal(0.0, rng.uniform(0.2, 2.0), obs_dim).astype(np.float32),
            rng.uniform(-1.0, 1.0, 3).astype(np.float32),
        )
        for _ in range(n)
    ]


@torch.inference_mode()
def torch_dense_index(
    monitor: SafetyMonitor, x: np.ndarray, u: np.ndarray, gamma: float, n: int
) -> int:
    """The paper's dense HCSF in torch: one batch of all n candidates."""
    obs = torch.from_numpy(x)[None]
    u_fb = monitor.policy.deterministic(obs)
    lam = torch.linspace(0.0, 1.0, n)[:, None]
    acts = (1.0 - lam) * torch.from_numpy(u)[None] + lam * u_fb
    q = monitor.critic.min_q(obs.expand(n, -1), acts)
    ok = q >= gamma * q[-1]
    return int(torch.argmax(ok.to(torch.uint8))) if bool(ok.any()) else n - 1


def timed(fn, *args) -> tuple[object, float]:
    start = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - start


def _decide(f, x: np.ndarray, u: np.ndarray) -> tuple[int, float]:
    d = f.decide(x, u)
    return d.candidate_index, d.latency_s


def timed_index(fn, *args) -> tuple[int, float]:
    out, seconds = timed(fn, *args)
    return (out[0] if isinstance(out, tuple) else out), seconds


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values) * 1e3, q))


@torch.inference_mode()
def torch_probe(monitor: SafetyMonitor, x: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    """The per-state probe (u_fb, Q at u_human and at u_fb) through the torch modules."""
    obs = torch.from_numpy(x)[None]
    u_fb = monitor.policy.deterministic(obs)
    q = monitor.critic.min_q(obs.expand(2, -1), torch.cat([torch.from_numpy(u)[None], u_fb]))
    return float(q[0]), float(q[1])


def probe_latency(monitor: SafetyMonitor, cases) -> dict[str, float]:
    """Median latency of the probe, numpy path against torch modules, interleaved (µs)."""
    f = make_filter("hcsf", monitor, FilterParams())
    times: dict[str, list[float]] = {"numpy": [], "torch": []}
    for x, u in cases:
        times["numpy"].append(timed(f.probe, x, u)[1])
        times["torch"].append(timed(torch_probe, monitor, x, u)[1])
    return {k: round(statistics.median(v) * 1e6, 1) for k, v in times.items()}


def thread_counts() -> list[int]:
    return sorted({1, 2, os.cpu_count() or 1})


def best_torch_threads(monitor: SafetyMonitor, cases, gamma: float, n: int) -> tuple[int, dict]:
    """Median torch dense latency per thread count, interleaved state by state."""
    times: dict[int, list[float]] = {t: [] for t in thread_counts()}
    for x, u in cases:
        for threads in times:
            torch.set_num_threads(threads)
            times[threads].append(timed(torch_dense_index, monitor, x, u, gamma, n)[1])
    medians = {t: round(statistics.median(v) * 1e3, 3) for t, v in times.items()}
    best = min(medians, key=medians.get)
    torch.set_num_threads(best)
    return best, medians


def schedule_params(schedule: str, **extra: object) -> FilterParams:
    """FilterParams for a block schedule written FIRST-LARGEST (e.g. 32-256)."""
    first, largest = (int(v) for v in schedule.split("-"))
    return FilterParams(block_size=first, max_block_size=largest, **extra)  # type: ignore[arg-type]


def best_blas_threads(monitor: SafetyMonitor, cases, schedule: str) -> tuple[int, dict]:
    """Mean fast-HCSF latency per BLAS thread count, interleaved; more threads must win by 10%."""
    f = make_filter("hcsf", monitor, schedule_params(schedule))
    times: dict[int, list[float]] = {t: [] for t in thread_counts()}
    for x, u in cases:
        for threads in times:
            threadpool_limits(threads, user_api="blas")
            times[threads].append(f.decide(x, u).latency_s)
    means = {t: round(statistics.fmean(v) * 1e3, 3) for t, v in times.items()}
    best = 1
    for t in sorted(means):
        if means[t] < 0.9 * means[best]:
            best = t
    threadpool_limits(best, user_api="blas")
    return best, means


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--states", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3, help="runs per state and method")
    parser.add_argument("--gain", type=float, default=8.0)
    parser.add_argument("--bias", type=float, default=0.05)
    parser.add_argument(
        "--schedules",
        default="32-256,64-64,128-128,256-256",
        help="block schedules FIRST-LARGEST (sizes double from FIRST to LARGEST); first is checked",
    )
    args = parser.parse_args()
    n, gamma = 2000, 0.7
    load_before = " ".join(f"{v:.2f}" for v in os.getloadavg())
    monitor = realistic_monitor(args.gain, args.bias)
    cases = states(args.states, args.seed)
    warm = states(40, args.seed + 1)

    blocks = args.schedules.split(",")
    blas_threads, blas_means = best_blas_threads(monitor, warm, blocks[0])
    torch_threads, torch_medians = best_torch_threads(monitor, warm, gamma, n)
    probe_us = probe_latency(monitor, warm * 5)

    fast = {b: make_filter("hcsf", monitor, schedule_params(b)) for b in blocks}
    oracle = make_filter(
        "hcsf",
        monitor,
        schedule_params(blocks[0], search="dense"),
    )
    assert isinstance(oracle, HCSFFilter)
    for x, u in warm:  # warm caches and allocators
        for f in fast.values():
            f.decide(x, u)

    lat: dict[str, list[float]] = {f"fast blocks {b}": [] for b in blocks}
    lat |= {"dense oracle": [], "dense numpy (one batch)": [], "dense torch (one batch)": []}
    index: dict[str, list[int]] = {name: [] for name in lat}
    runs = {f"fast blocks {b}": (lambda x, u, f=f: _decide(f, x, u)) for b, f in fast.items()}
    runs["dense oracle"] = lambda x, u: _decide(oracle, x, u)
    runs["dense numpy (one batch)"] = lambda x, u: timed_index(
        one_batch_index, monitor, x, u, gamma, n
    )
    runs["dense torch (one batch)"] = lambda x, u: timed_index(
        torch_dense_index, monitor, x, u, gamma, n
    )
    first_shot: dict[str, list[float]] = {name: [] for name in lat}
    order = np.random.default_rng(args.seed)
    for x, u in cases:  # every method on every state, in a fresh random order each time
        best: dict[str, float] = {}
        for rep in range(args.repeats):
            for name in order.permutation(list(runs)):
                i, seconds = runs[name](x, u)
                best[name] = min(best.get(name, seconds), seconds)
                if rep == 0:
                    first_shot[name].append(seconds)
                    index[name].append(i)
                elif i != index[name][-1]:
                    raise SystemExit(f"{name} is not deterministic")
        for name, seconds in best.items():
            lat[name].append(seconds)
    ref = np.asarray(index["dense oracle"])
    chosen = index[f"fast blocks {blocks[0]}"]
    agree = {
        "oracle": int(np.sum(np.asarray(chosen) == ref)),
        "numpy": int(np.sum(np.asarray(index["dense numpy (one batch)"]) == ref)),
        "torch": int(np.sum(np.asarray(index["dense torch (one batch)"]) == ref)),
    }
    mismatched_blocks = sum(
        int(np.sum(np.asarray(index[f"fast blocks {b}"]) != ref)) for b in blocks[1:]
    )

    idx = np.asarray(chosen)
    interior = (idx > 0) & (idx < n - 1)
    dense_names = ("dense numpy (one batch)", "dense torch (one batch)")
    baseline = min(dense_names, key=lambda k: statistics.median(lat[k]))
    paper = statistics.median(lat[baseline])
    print(f"## HCSF decision latency, N = {n}, gamma = {gamma}")
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {len(cases)} states; "
        f"load average before/after {load_before} / {' '.join(f'{v:.2f}' for v in os.getloadavg())}"
    )
    print(f"torch threads (best of {torch_medians} ms median dense): {torch_threads}")
    print(f"numpy BLAS threads (best of {blas_means} ms mean fast): {blas_threads}")
    print(f"probe (u_fb, Q at u_human and u_fb), median µs: {probe_us}")
    print(
        f"human input infeasible: {np.mean(idx != 0):.1%} of states "
        f"(interior λ {interior.mean():.1%}, fallback {np.mean(idx == n - 1):.1%}; "
        f"median interior λ {np.median(idx[interior] / (n - 1)) if interior.any() else 0:.2f})"
    )
    print()
    print(f"baseline for the speed-up: the faster one-batch dense, {baseline}")
    print(f"per state: the best of {args.repeats} runs of each method (filters out preemption)")
    print("| method | median ms | p90 ms | p99 ms | max ms | median speed-up vs baseline |")
    print("|---|---|---|---|---|---|")
    for name, values in lat.items():
        med = statistics.median(values) * 1e3
        print(
            f"| {name} | {med:.3f} | {pct(values, 90):.3f} | {pct(values, 99):.3f} | "
            f"{max(values) * 1e3:.3f} | {paper * 1e3 / med:.1f}x |"
        )
    if args.repeats > 1:
        print()
        print(f"single shot (first of the {args.repeats} runs, scheduler noise included):")
        print("| method | median ms | p90 ms | p99 ms | max ms |")
        print("|---|---|---|---|---|")
        for name, values in first_shot.items():
            print(
                f"| {name} | {statistics.median(values) * 1e3:.3f} | {pct(values, 90):.3f} | "
                f"{pct(values, 99):.3f} | {max(values) * 1e3:.3f} |"
            )
    print()
    main_fast = np.asarray(lat[f"fast blocks {blocks[0]}"]) * 1e3
    print(f"fast blocks {blocks[0]} by outcome (ms): ", end="")
    parts = []
    for label, mask in (
        ("human input kept", idx == 0),
        ("interior λ", interior),
        ("fallback", idx == n - 1),
    ):
        if mask.any():
            parts.append(
                f"{label}: n={mask.sum()}, median {np.median(main_fast[mask]):.3f}, "
                f"max {main_fast[mask].max():.3f}"
            )
    print("; ".join(parts))
    if interior.any():
        lam_i = idx[interior] / (n - 1)
        slope, intercept = np.polyfit(lam_i, main_fast[interior], 1)
        print(f"interior latency ≈ {intercept:.3f} + {slope:.3f}·λ ms (least squares)")
    print()
    print(
        f"fast (blocks {blocks[0]}) = dense oracle: {agree['oracle']}/{len(cases)} decisions; "
        f"other schedules (other float32 bits, not guaranteed) differing: {mismatched_blocks}"
    )
    print(
        f"fast = one-batch numpy: {agree['numpy']}/{len(cases)}; "
        f"fast = one-batch torch: {agree['torch']}/{len(cases)} "
        "(other arithmetic: may differ in the last bit at the boundary)"
    )
    if agree["oracle"] != len(cases):
        raise SystemExit("fast HCSF disagreed with the dense oracle")


if __name__ == "__main__":
    main()
