"""The paper's procedure finds planted effects, and only those; false positives over
many null studies stay near the nominal 5%."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hcsf_analysis.load import load_export
from hcsf_analysis.metrics import likert_items, likert_scores, session_metrics
from hcsf_analysis.procedure import (
    ProcedureConfig,
    cronbach_records,
    repeated_tests,
    run_procedure,
    skill_tests,
)
from hcsf_analysis.stats import one_way_anova
from hcsf_analysis.synthetic import (
    SyntheticConfig,
    synthetic_responses,
    synthetic_study,
    write_export,
)

pytestmark = pytest.mark.filterwarnings("ignore")


@pytest.fixture(scope="module")
def planted(tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    """The paper's design (29/29/25) with short sessions and the paper's effects planted."""
    folder = tmp_path_factory.mktemp("planted")
    study = synthetic_study(SyntheticConfig(minutes=(1.0, 2.0, 1.0), seed=11))
    data = load_export(write_export(study, folder))
    metrics = session_metrics(data)
    likert = likert_scores(data.responses, data.group_of())
    return pd.DataFrame(run_procedure(metrics, likert))


def _pick(records: pd.DataFrame, **where: object) -> pd.DataFrame:
    mask = np.ones(len(records), dtype=bool)
    for key, value in where.items():
        mask &= (records[key] == value).to_numpy()
    return records[mask]


def _tukey(records: pd.DataFrame, measure: str, metric: str, a: str, b: str, session=2):
    rows = _pick(records, test="tukey", metric=metric, measure=measure, a=a, b=b)
    rows = rows[rows["session"] == session] if session is not None else rows[rows["session"].isna()]
    assert len(rows) == 1, f"no Tukey {a}-{b} for {metric}/{measure}"
    return rows.iloc[0]


def test_planted_likert_effects_are_found(planted: pd.DataFrame) -> None:
    inter = _pick(planted, test="mixed_anova", metric="satisfaction", effect="interaction").iloc[0]
    assert inter["p"] < 0.05 and inter["ss_type"] == 3 and inter["df1"] == 2
    assert inter["df2"] == 83 - 3
    sme2 = _pick(planted, test="sme", metric="satisfaction")
    assert sme2.set_index("session").loc[2, "p"] < 0.05
    hl = _tukey(planted, "likert", "satisfaction", "hcsf", "lrsf")
    hu = _tukey(planted, "likert", "satisfaction", "hcsf", "unassisted")
    assert hl["p"] < 0.05 and hl["diff"] > 0 and hu["p"] < 0.05 and hu["diff"] > 0
    ag = _tukey(planted, "likert", "agency", "hcsf", "lrsf")
    assert ag["p"] < 0.05 and ag["diff"] > 0
    ch = _tukey(planted, "likert_change", "agency", "hcsf", "lrsf", session=None)
    assert ch["p"] < 0.05 and ch["diff"] > 0


def test_unplanted_differences_are_not_found(planted: pd.DataFrame) -> None:
    # satisfaction: LRSF and no filter were planted equal; agency: HCSF and no filter
    assert _tukey(planted, "likert", "satisfaction", "lrsf", "unassisted")["p"] >= 0.05
    assert _tukey(planted, "likert", "agency", "hcsf", "unassisted")["p"] >= 0.05
    interp = _pick(planted, test="anova", metric="interpretability").iloc[0]
    assert interp["p"] >= 0.05
    assert _pick(planted, test="tukey", metric="interpretability").empty  # gated by the ANOVA


def test_planted_trajectory_effects_are_found(planted: pd.DataFrame) -> None:
    fail = _tukey(planted, "failures_per_min", "robustness", "hcsf", "unassisted")
    assert fail["p"] < 0.05 and fail["diff"] < 0
    im = _tukey(planted, "im_mean", "agency", "hcsf", "lrsf")
    assert im["p"] < 0.05 and im["diff"] < 0
    jerk = _tukey(planted, "jerk_mean", "comfort", "hcsf", "lrsf")
    assert jerk["p"] < 0.05 and jerk["diff"] < 0
    single = _pick(planted, test="anova", measure="im_mean").iloc[0]
    assert single["session"] == 2 and single["df2"] == 80


def test_every_record_has_the_documented_keys(planted: pd.DataFrame) -> None:
    from hcsf_analysis.procedure import RECORD_KEYS

    assert set(RECORD_KEYS) <= set(planted.columns)
    assert set(planted["test"]) == {"mixed_anova", "sme", "tukey", "anova"}
    mixed = _pick(planted, test="mixed_anova")
    assert set(mixed["effect"]) == {"group", "session", "interaction"}
    assert (planted.loc[planted["p"] < 0.001, "stars"] == "***").all()


def test_type2_on_request() -> None:
    rng = np.random.default_rng(0)
    rows = [
        (f"{g}{i}", g, s, rng.normal() + (0.5 if g == "hcsf" and s == 2 else 0.0))
        for g, n in (("hcsf", 12), ("lrsf", 9), ("unassisted", 7))
        for i in range(n)
        for s in (1, 2)
    ]
    long = pd.DataFrame(rows, columns=["participant", "group", "session", "value"])
    t2 = repeated_tests(long, "x", "y", ProcedureConfig(ss_type=2))
    t3 = repeated_tests(long, "x", "y", ProcedureConfig(ss_type=3))
    by2 = {r["effect"]: r for r in t2 if r["test"] == "mixed_anova"}
    by3 = {r["effect"]: r for r in t3 if r["test"] == "mixed_anova"}
    assert by2["interaction"]["F"] == pytest.approx(by3["interaction"]["F"])
    assert by2["group"]["F"] == pytest.approx(by3["group"]["F"])
    assert by2["session"]["F"] != pytest.approx(by3["session"]["F"])
    assert by2["session"]["ss_type"] == 2


def test_skill_and_cronbach_records() -> None:
    study = synthetic_study(SyntheticConfig(steps=False, seed=4))
    skill = skill_tests(study.participants)
    assert skill[0]["test"] == "anova" and len(skill) == 4  # ANOVA and all three pairs
    alphas = {
        r["metric"]: r
        for r in cronbach_records(likert_items(study.responses))
        if r["session"] in (None, 2)
    }
    assert len(alphas) == 8
    assert alphas["predictability"]["alpha"] < alphas["agency"]["alpha"]  # noisier items
    lo, hi = alphas["agency"]["ci"]
    assert lo < alphas["agency"]["alpha"] < hi


@pytest.mark.slow
def test_false_positive_rate_over_null_studies_is_near_five_percent() -> None:
    """300 null studies of the paper's size (Likert answers only, one random stream):
    each mixed-ANOVA effect and a single-session ANOVA reject about 5% of the time
    (99.9% binomial band for n = 300: 1.2%-9.3%); the gated chain interaction → SME →
    any Tukey pair rejects less often, since each step must pass."""
    cfg = SyntheticConfig.null(steps=False)
    participants = synthetic_study(SyntheticConfig.null(steps=False, seed=0)).participants
    groups = participants.set_index("participant")["group"]
    hits = {"group": 0, "session": 0, "interaction": 0, "tukey_s2": 0, "single": 0}
    runs = 300
    rng = np.random.default_rng(2026)
    for _ in range(runs):
        responses = synthetic_responses(cfg, participants, rng, ("satisfaction", "competence"))
        scores = likert_scores(responses, groups)
        sat = scores[scores["metric"] == "satisfaction"].rename(columns={"score": "value"})
        recs = repeated_tests(sat, "satisfaction", "likert")
        for r in recs:
            if r["test"] == "mixed_anova" and r["p"] < 0.05:
                hits[r["effect"]] += 1
        if any(r["test"] == "tukey" and r["session"] == 2 and r["p"] < 0.05 for r in recs):
            hits["tukey_s2"] += 1
        comp = scores[scores["metric"] == "competence"]
        hits["single"] += one_way_anova(comp["score"], comp["group"])["p"] < 0.05
    rates = {k: v / runs for k, v in hits.items()}
    print("false-positive rates:", rates)
    for effect in ("group", "session", "interaction", "single"):
        assert 0.012 <= rates[effect] <= 0.093, rates
    assert rates["tukey_s2"] <= rates["interaction"], rates


@pytest.mark.slow
def test_false_positive_rate_of_failure_rates_over_null_studies() -> None:
    """150 null studies (events only, Poisson failures, equal rates in every group) through
    session_metrics and the mixed ANOVA of failures per minute (rates per session minute are
    skewed counts, so this checks the F tests away from normality): each effect rejects about
    5% of the time (99.9% binomial band for n = 150: 0.7%-11%)."""
    hits = {"group": 0, "session": 0, "interaction": 0}
    runs = 150
    for seed in range(runs):
        data = synthetic_study(SyntheticConfig.null(steps=False, seed=500 + seed)).to_study_data()
        metrics = session_metrics(data)
        long = metrics[["participant", "group", "session", "failures_per_min"]].rename(
            columns={"failures_per_min": "value"}
        )
        for r in repeated_tests(long, "robustness", "failures_per_min"):
            if r["test"] == "mixed_anova" and r["effect"] in hits and r["p"] < 0.05:
                hits[r["effect"]] += 1
    rates = {k: v / runs for k, v in hits.items()}
    print("false-positive rates (failures):", rates)
    assert all(0.007 <= r <= 0.11 for r in rates.values()), rates


def _lap_times(slower_after_assistance: float, seed: int = 4) -> pd.DataFrame:
    """Final lap times of 3 × 12 participants in sessions 1–3; the two filter groups lose
    ``slower_after_assistance`` seconds in session 3 while the unassisted group improves."""
    rng = np.random.default_rng(seed)
    rows = []
    for g in ("hcsf", "lrsf", "unassisted"):
        for i in range(12):
            base = rng.normal(100.0, 3.0)
            for s in (1, 2, 3):
                shift = {1: 0.0, 2: -6.0, 3: -3.0}[s]
                if s == 3 and g != "unassisted":
                    shift += slower_after_assistance
                value = base + shift + rng.normal(0.0, 1.0)
                rows.append(
                    {"participant": f"{g}{i}", "group": g, "session": s, "final_lap_time": value}
                )
    return pd.DataFrame(rows)


def test_over_reliance_compares_session_1_with_session_3() -> None:
    from hcsf_analysis.procedure import RELIANCE_METRIC, reliance_tests

    recs = pd.DataFrame(reliance_tests(_lap_times(slower_after_assistance=8.0)))
    assert set(recs["metric"]) == {RELIANCE_METRIC}
    assert all(list(s) == [1, 3] for s in recs["sessions"])
    inter = _pick(recs, test="mixed_anova", effect="interaction", measure="final_lap_time")
    assert len(inter) == 1 and inter["p"].iloc[0] < 0.001
    tukey = _pick(recs, test="tukey", session=3, a="hcsf", b="unassisted")
    assert len(tukey) == 1 and tukey["diff"].iloc[0] > 0 and tukey["stars"].iloc[0]
    change = _pick(recs, test="anova", measure="final_lap_time_change")
    assert len(change) == 1 and change["p"].iloc[0] < 0.001


def test_no_over_reliance_gives_no_session_3_difference() -> None:
    from hcsf_analysis.procedure import reliance_tests

    recs = pd.DataFrame(reliance_tests(_lap_times(slower_after_assistance=0.0)))
    inter = _pick(recs, test="mixed_anova", effect="interaction")
    assert inter["p"].iloc[0] > 0.05
    assert _pick(recs, test="tukey").empty


def test_over_reliance_without_session_3_is_noted() -> None:
    from hcsf_analysis.procedure import reliance_tests

    notes: list[str] = []
    times = _lap_times(0.0)
    assert reliance_tests(times[times["session"] < 3], notes=notes) == []
    assert notes == [
        "Over-reliance (session 1 vs 3): no session-1 and session-3 data to compare, not tested."
    ]
    off = ProcedureConfig(reliance_sessions=None)
    assert reliance_tests(times, off) == []


def test_alpha_per_session_and_pooled_each_labelled() -> None:
    """Core metrics are asked in sessions 1–3: one Feldt alpha per session plus the pooled
    one, whose interval resamples participants (seeded, stated); filter-specific metrics
    are asked in session 2 only: one alpha, no pooled row."""
    study = synthetic_study(SyntheticConfig(steps=False, seed=4))
    cfg = ProcedureConfig(bootstrap_replicates=500, bootstrap_seed=9)
    recs = cronbach_records(likert_items(study.responses), cfg)
    agency = [r for r in recs if r["metric"] == "agency"]
    assert [r["session"] for r in agency] == [1, 2, 3, None]
    assert {r["ci_method"] for r in agency[:3]} == {"Feldt"}
    pooled = agency[3]
    assert pooled["sessions"] == [1, 2, 3] and (pooled["n"], pooled["participants"]) == (249, 83)
    assert pooled["ci_method"] == (
        "participant-clustered percentile bootstrap (500 replicates, seed 9)"
    )
    again = cronbach_records(likert_items(study.responses), cfg)
    assert pooled["ci"] == next(r["ci"] for r in again if r["metric"] == "agency" and r is not None
                                and r["session"] is None)  # fmt: skip
    trust = [r["session"] for r in recs if r["metric"] == "trustworthiness"]
    assert trust == [2]


def test_a_repeated_measure_without_session_1_values_says_so_and_tests_session_2() -> None:
    """Short sessions 1 and 3 hold no completed lap: the note names that cause (not "fewer
    than two groups") and session 2, where every group has laps, is tested alone."""
    times = _lap_times(0.0)
    times.loc[times["session"] != 2, "final_lap_time"] = np.nan
    metrics = times.assign(failures_per_min=0.5)
    notes: list[str] = []
    recs = run_procedure(metrics, pd.DataFrame(), notes=notes)
    laps = [r for r in recs if r["measure"] == "final_lap_time"]
    assert [(r["test"], r["session"]) for r in laps] == [("anova", 2)]
    assert (
        "Final lap time (s): no completed lap in session 1 (the test needs sessions 1 and 2); "
        "session 2 alone was tested (one-way ANOVA, then Tukey HSD)."
    ) in notes
    assert (
        "Over-reliance (session 1 vs 3): Final lap time (s): no completed lap in session 1 or 3 "
        "(the test needs sessions 1 and 3), not tested."
    ) in notes
    assert not any("fewer than two groups" in n for n in notes)


def test_a_measure_of_one_group_says_that_is_why() -> None:
    times = _lap_times(0.0)
    metrics = times[times["group"] == "hcsf"].assign(failures_per_min=0.5)
    notes: list[str] = []
    run_procedure(metrics.drop(columns="final_lap_time"), pd.DataFrame(), notes=notes)
    assert (
        "Failures per minute: only one group has participants with values in both sessions "
        "1 and 2 and only one group has participants with values, not tested."
    ) in notes


def test_every_anova_carries_its_assumption_checks_and_the_note_names_failures() -> None:
    """Failures per minute are sparse counts: their residuals fail Shapiro–Wilk and the
    note says so, as a note (the tests still run); the Likert scores' checks are recorded
    too. A mixed ANOVA is checked on the subject means and on the session differences."""
    from hcsf_analysis.procedure import assumption_note
    from hcsf_analysis.stats import assumption_checks

    study = synthetic_study(SyntheticConfig(steps=False, seed=4))
    data = study.to_study_data()
    metrics = session_metrics(data)
    likert = likert_scores(data.responses, data.group_of())
    recs = run_procedure(metrics, likert)
    anovas = [r for r in recs if r["test"] in ("anova", "mixed_anova", "sme")]
    assert anovas and all("normality_p" in r and "variance_p" in r for r in anovas)
    group = next(r for r in recs if r["metric"] == "agency" and r.get("effect") == "group")
    wide = (
        likert[likert["metric"] == "agency"]
        .pivot_table(index=["participant", "group"], columns="session", values="score")[[1, 2]]
        .dropna()
        .reset_index()
    )
    means = assumption_checks((wide[1] + wide[2]) / 2, wide["group"])
    assert group["normality_p"] == pytest.approx(means["normality_p"])
    note = assumption_note(recs)
    assert note.startswith("ANOVA assumptions, checked as a note and not a gate")
    assert "Failures per minute (session differences)" in note
