"""One exclusion policy: a session not completed leaves every analysis, answers included."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcsf_analysis.exclusions import POLICY, apply_exclusions
from hcsf_analysis.load import load_export
from hcsf_analysis.metrics import likert_scores, session_metrics
from hcsf_analysis.report import ReportConfig, analyze

from .exports import SESSIONS_ROWS, write_export

pytestmark = pytest.mark.filterwarnings("ignore")


def _sessions_with(status: dict[tuple[str, int], str]) -> str:
    lines = ["participant,session,condition,status,duration_s"]
    for p, s, c, st, d in SESSIONS_ROWS:
        lines.append(f"{p},{s},{c},{status.get((p, s), st)},{d}")
    return "\n".join(lines) + "\n"


def test_an_aborted_session_loses_its_answers_steps_and_events(tmp_path: Path) -> None:
    folder = write_export(tmp_path / "e", sessions_csv=_sessions_with({("P01", 1): "aborted"}))
    data = load_export(folder)
    kept, records, notes = apply_exclusions(data)
    assert records == [
        {
            "participant": "P01",
            "session": 1,
            "status": "aborted",
            "reason": "session aborted, not completed",
            "steps": 90,
            "events": 4,
            "responses": 4,
        }
    ]
    assert notes == [
        "Excluded P01 session 1 (aborted): its trajectory metrics, 90 steps, 4 events and "
        "4 questionnaire answers are left out of every analysis."
    ]
    p01_s1 = lambda f: ((f["participant"].astype(str) == "P01") & (f["session"] == 1)).sum()  # noqa: E731
    assert p01_s1(kept.responses) == p01_s1(kept.steps) == p01_s1(kept.events) == 0
    assert p01_s1(data.responses) == 4  # the loaded data is left as it was
    likert = likert_scores(kept.responses, kept.group_of())
    assert not ((likert["participant"] == "P01") & (likert["session"] == 1)).any()
    assert not ((session_metrics(kept)["participant"] == "P01") & (session_metrics(kept)["session"] == 1)).any()  # fmt: skip


def test_a_complete_export_is_left_untouched(tiny_export: Path) -> None:
    data = load_export(tiny_export)
    kept, records, notes = apply_exclusions(data)
    assert kept is data and records == [] and notes == []


def test_the_report_applies_the_policy_to_the_likert_tests(tmp_path: Path) -> None:
    from hcsf_analysis.synthetic import SyntheticConfig, synthetic_study
    from hcsf_analysis.synthetic import write_export as write

    study = synthetic_study(
        SyntheticConfig(sizes={"hcsf": 5, "lrsf": 5, "unassisted": 5}, minutes=(0.5, 1, 0.5))
    )
    first = study.sessions["participant"].iloc[0]
    study.sessions.loc[
        (study.sessions["participant"] == first) & (study.sessions["session"] == 2), "status"
    ] = "aborted"
    result = analyze(
        write(study, tmp_path / "e"), tmp_path / "r", ReportConfig(static=False, progress=False)
    )
    likert = [r for r in result.records if r["measure"] == "likert" and r["test"] == "mixed_anova"]
    assert likert and {r["n"] for r in likert} == {14}  # 15 participants, one lost session 2
    trajectory = [r for r in result.records if r["measure"] == "failures_per_min"]
    n = {r["metric"]: r["n"] for r in trajectory if r["test"] == "mixed_anova"}
    assert n == {"robustness": 14, "over_reliance": 15}  # sessions 1 and 3 were completed
    assert result.provenance["exclusions"][0]["participant"] == first
    assert any(n.startswith(f"Excluded {first} session 2 (aborted)") for n in result.notes)
    assert POLICY in (tmp_path / "r" / "index.html").read_text(encoding="utf-8")
