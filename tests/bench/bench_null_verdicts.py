"""Measure: how often the report's verdicts say "supported" when nothing is there.

Null-label studies (issue 29): a synthetic study of the paper's size with the paper's
effects planted, then the participants' group labels shuffled (sessions kept), so every
group difference is gone. Over ``--studies`` such studies (one seed each) the script counts,
per claim, how often the verdict is "supported", per measure how often the mixed
ANOVA's group × session interaction is significant (p < .05, unadjusted: the gate), and per
count piece (the GEE's rate-ratio contrast, a piece of the incident claims) how often its
difference is significant (its chain's p < .05, unadjusted).

    PYTHONPATH=platform:analysis python tests/bench/bench_null_verdicts.py [--studies 40] [--steps]

Without ``--steps`` the studies have no steps.parquet (Likert answers and events only:
the I.M., I.D. and jerk pieces are then not tested); with it, sessions of 1, 2 and 1 minutes.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections import Counter
from datetime import UTC, datetime
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def null_label_verdicts(seed: int, steps: bool) -> tuple[list[dict], list[dict]]:
    """(procedure, count and evidence records, verdicts) of one null-label study."""
    import numpy as np

    from hcsf_analysis.counts import count_records
    from hcsf_analysis.hypotheses import evaluate, evidence_records
    from hcsf_analysis.labels import LIKERT_METRICS
    from hcsf_analysis.metric_table import MetricTable
    from hcsf_analysis.metrics import likert_scores, session_metrics, step_measures
    from hcsf_analysis.procedure import TRAJECTORY_REPEATED, TRAJECTORY_SINGLE, run_procedure
    from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study

    minutes = (1.0, 2.0, 1.0) if steps else (5.0, 10.0, 5.0)
    data = synthetic_study(SyntheticConfig(steps=steps, minutes=minutes, seed=seed))
    data = data.to_study_data()
    measures = step_measures(data.steps, data.events) if steps else None
    metrics = session_metrics(data, measures)
    likert = likert_scores(data.responses, data.group_of())
    groups = data.participants.set_index("participant")["group"]
    shuffled = dict(
        zip(
            groups.index,
            np.random.default_rng([seed, 26]).permutation(groups.to_numpy()),
            strict=True,
        )
    )
    metrics = metrics.assign(group=metrics["participant"].map(shuffled))
    likert = likert.assign(group=likert["participant"].map(shuffled))
    table, conditions = MetricTable(), data.conditions
    keys = (*(m.measure for m in (*TRAJECTORY_REPEATED, *TRAJECTORY_SINGLE)), *LIKERT_METRICS)
    scope = table.scope(conditions, keys)
    records = run_procedure(metrics, likert, None, [], conditions.codes, scope=scope)
    records += count_records(metrics, {"robustness": (1, 2)}, [], conditions.codes, scope)
    evidence = evidence_records(records, metrics, likert, conditions, table)
    return records + evidence, evaluate(evidence, conditions, table=table)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--studies", type=int, default=40)
    parser.add_argument("--steps", action="store_true")
    args = parser.parse_args()
    sys.path[:0] = [str(REPO / "platform"), str(REPO / "analysis")]
    import warnings

    warnings.simplefilter("ignore")
    supported: Counter[str] = Counter()
    verdicts: Counter[tuple[str, str]] = Counter()
    interactions: Counter[str] = Counter()
    tested: Counter[str] = Counter()
    count_hits: Counter[str] = Counter()  # count pieces significant (raw p of their chain)
    count_tested: Counter[str] = Counter()
    t = time.perf_counter()
    for seed in range(args.studies):
        records, judged = null_label_verdicts(seed, args.steps)
        for v in judged:
            verdicts[(v["claim"], v["verdict"])] += 1
            supported[v["claim"]] += v["verdict"] == "supported"
        for r in records:
            if r["test"] == "mixed_anova" and r["effect"] == "interaction":
                name = f"{r['metric']}/{r['measure']}"
                tested[name] += 1
                interactions[name] += r["p"] < 0.05
            if r["test"] == "difference" and r["measure"].endswith("_count"):
                name = f"{r['family']} {r['measure']} ({r['claim'].split(' compared')[0]})"
                count_tested[name] += 1
                count_hits[name] += r["p"] < 0.05
    wall = time.perf_counter() - t
    print(f"## null-label verdicts ({datetime.now(UTC):%Y-%m-%d %H:%M} UTC)")
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU; {args.studies} null-label "
        f"studies (29/29/25, labels shuffled, sessions kept; steps: {args.steps}); {wall:.0f} s"
    )
    print("| claim | supported | verdicts |")
    print("|---|---|---|")
    for claim in supported:
        counts = ", ".join(f"{v} {n}" for (c, v), n in sorted(verdicts.items()) if c == claim)
        print(f"| {claim} | {supported[claim]}/{args.studies} | {counts} |")
    print("| measure | significant interaction (p < .05) |")
    print("|---|---|")
    for name in tested:
        print(f"| {name} | {interactions[name]}/{tested[name]} |")
    print("| count piece | significant difference (p < .05, unadjusted chain) |")
    print("|---|---|")
    for name in count_tested:
        print(f"| {name} | {count_hits[name]}/{count_tested[name]} |")


if __name__ == "__main__":
    main()
