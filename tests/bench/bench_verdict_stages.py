"""Benchmark: the report's statistics stage split into the procedure, Cronbach's alpha and
the verdicts, best of 5, on an 83-participant synthetic study (sessions of 1, 2, 1 min).

It runs against whichever source tree PYTHONPATH names, so one command per tree compares a
change with the code before it (the tree before issue 29 has no ``evidence_records``):

    PYTHONPATH=platform:analysis python tests/bench/bench_verdict_stages.py
    PYTHONPATH=/tmp/base/platform:/tmp/base/analysis python tests/bench/bench_verdict_stages.py
"""

from __future__ import annotations

import time
import warnings


def main() -> None:
    warnings.simplefilter("ignore")
    from hcsf_analysis import hypotheses, procedure
    from hcsf_analysis.metrics import likert_items, likert_scores, session_metrics, step_measures
    from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study

    data = synthetic_study(SyntheticConfig(minutes=(1, 2, 1), seed=0)).to_study_data()
    metrics = session_metrics(data, step_measures(data.steps, data.events))
    likert = likert_scores(data.responses, data.group_of())
    items = likert_items(data.responses)
    codes = data.conditions.codes
    new = hasattr(hypotheses, "evidence_records")
    best: dict[str, float] = {}
    for _ in range(5):
        t = time.perf_counter()
        if new:
            from hcsf_analysis.metric_table import MetricTable
            from hcsf_analysis.report import _TABLE_KEYS

            table = MetricTable()
            scope = table.scope(data.conditions, _TABLE_KEYS)
            recs = procedure.run_procedure(metrics, likert, None, [], codes, None, scope)
        else:
            recs = procedure.run_procedure(metrics, likert, None, [], codes)
        t1 = time.perf_counter()
        recs += procedure.cronbach_records(items)
        t2 = time.perf_counter()
        if new:
            found = hypotheses.evidence_records(recs, metrics, likert, data.conditions, table)
            hypotheses.evaluate(found, data.conditions, table=table)
            procedure.assumption_note(recs)
        else:
            hypotheses.evaluate(recs, data.conditions)
        t3 = time.perf_counter()
        for name, s in (("procedure", t1 - t), ("cronbach", t2 - t1), ("verdicts", t3 - t2)):
            best[name] = min(best.get(name, float("inf")), s)
    tree = "issue-29 tree" if new else "earlier tree"
    print(tree, ", ".join(f"{k} {v:.3f} s" for k, v in best.items()))


if __name__ == "__main__":
    main()
