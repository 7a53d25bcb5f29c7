"""Measure: the incident count models (issue 29, item 6) — their cost and their null rate.

1. Report time of an 83-participant synthetic study (the paper's sizes) with and without
   the count models, same run, static images off; best of ``--repeats``.
2. Over ``--studies`` null-label studies (groups shuffled, sessions
   kept, as in bench_null_verdicts.py), how often the group × session interaction is significant (p < .05)
   for each incident measure: the mixed ANOVA of the rate vs the Poisson GEE of the count,
   for sessions 1–2 and the over-reliance sessions 1–3.

    PYTHONPATH=platform:analysis python tests/bench/bench_counts.py [--studies 40] [--steps]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from collections import Counter
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def report_seconds(repeats: int) -> tuple[list[float], list[float], float]:
    """Wall times of `build_report` on the 83-participant study (steps, 5/10/5 min)
    without and with the count models, alternating; and the best time of the count
    models alone on the same session metrics."""
    from hcsf_analysis.counts import count_records
    from hcsf_analysis.metrics import session_metrics
    from hcsf_analysis.procedure import ProcedureConfig
    from hcsf_analysis.report import ReportConfig, build_report
    from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study

    data = synthetic_study(SyntheticConfig(seed=1)).to_study_data()
    base = ReportConfig(static=False, progress=False)
    times: dict[bool, list[float]] = {False: [], True: []}
    for _ in range(repeats):
        for on in (False, True):
            cfg = replace(base, procedure=ProcedureConfig(count_models=on))
            with tempfile.TemporaryDirectory() as tmp:
                t = time.perf_counter()
                build_report(data, Path(tmp) / "report", cfg)
                times[on].append(time.perf_counter() - t)
    metrics = session_metrics(data)
    pairs = {"robustness": (1, 2), "over_reliance": (1, 3)}
    alone = float("inf")
    for _ in range(5):
        t = time.perf_counter()
        count_records(metrics, pairs, [], data.conditions.codes)
        alone = min(alone, time.perf_counter() - t)
    return times[False], times[True], alone


def null_rates(studies: int, steps: bool, shuffle: int = 0) -> tuple[Counter, Counter, Counter]:
    """(ANOVA hits, count-model hits, count models fitted) per (metric, measure)."""
    import numpy as np
    import pandas as pd

    from hcsf_analysis.counts import COUNT_MEASURES, count_records
    from hcsf_analysis.metrics import session_metrics, step_measures
    from hcsf_analysis.procedure import run_procedure
    from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study

    wanted = {m.measure for m in COUNT_MEASURES}
    anova, gee, fitted = Counter(), Counter(), Counter()
    for seed in range(studies):
        minutes = (1.0, 2.0, 1.0) if steps else (5.0, 10.0, 5.0)
        data = synthetic_study(SyntheticConfig(steps=steps, minutes=minutes, seed=seed))
        data = data.to_study_data()
        measures = step_measures(data.steps, data.events) if steps else None
        metrics = session_metrics(data, measures)
        groups = data.participants.set_index("participant")["group"]
        rng = np.random.default_rng(seed if shuffle == 0 else [seed, shuffle])
        shuffled = dict(zip(groups.index, rng.permutation(groups.to_numpy()), strict=True))
        metrics = metrics.assign(group=metrics["participant"].map(shuffled))
        codes = data.conditions.codes
        for r in run_procedure(metrics, pd.DataFrame(), None, [], codes):
            if (
                r["measure"] in wanted
                and r["test"] == "mixed_anova"
                and r["effect"] == "interaction"
            ):
                anova[(r["metric"], r["measure"])] += r["p"] < 0.05
        pairs = {"robustness": (1, 2), "over_reliance": (1, 3)}
        for r in count_records(metrics, pairs, [], codes):
            if r["test"] == "gee_poisson" and r["p"] == r["p"]:
                fitted[(r["metric"], r["measure"])] += 1
                gee[(r["metric"], r["measure"])] += r["p"] < 0.05
    return anova, gee, fitted


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--studies", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--steps", action="store_true")
    parser.add_argument("--skip-timing", action="store_true")
    parser.add_argument(
        "--shuffle",
        type=int,
        default=0,
        help="0: shuffle with default_rng(seed) as bench_null_verdicts.py; else default_rng([seed, N])",
    )
    args = parser.parse_args()
    print(f"# {datetime.now(UTC):%Y-%m-%d %H:%M} UTC, {platform.processor() or platform.machine()}"
          f", {os.cpu_count()} CPUs")  # fmt: skip
    if not args.skip_timing:
        without, with_counts, alone = report_seconds(args.repeats)
        print(f"report, 83 participants, alternating: without count models "
              f"{', '.join(f'{t:.2f}' for t in without)} s; with "
              f"{', '.join(f'{t:.2f}' for t in with_counts)} s; best ratio "
              f"{min(with_counts) / min(without):.2f}; count models alone {alone:.3f} s")  # fmt: skip
    t = time.perf_counter()
    anova, gee, fitted = null_rates(args.studies, args.steps, args.shuffle)
    print(f"null-label studies: {args.studies} (steps: {args.steps}, shuffle {args.shuffle}), "
          f"{time.perf_counter() - t:.0f} s")  # fmt: skip
    print("| metric | measure | ANOVA interactions p < .05 | Poisson GEE p < .05 (fitted) |")
    print("|---|---|---|---|")
    for key in sorted(set(anova) | set(gee)):
        print(f"| {key[0]} | {key[1]} | {anova[key]}/{args.studies} | "
              f"{gee[key]}/{fitted[key]} |")  # fmt: skip


if __name__ == "__main__":
    main()
