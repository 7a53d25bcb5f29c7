"""The report's notes say each thing once."""

from __future__ import annotations

from hcsf_analysis.notes import tidy


def test_a_missing_file_is_one_note_with_what_it_cost() -> None:
    notes = [
        "steps.parquet is missing: the analyses that need it are skipped.",
        "events.csv is missing: the analyses that need it are skipped.",
        "No steps: I.M. and jerk are skipped.",
        "No events.csv: incident rates and lap times are skipped.",
        "No steps: I.M., I.D. and jerk figures skipped.",
        "No lap events: final lap time figure skipped.",
        "No events.csv: incident rates and lap times are skipped.",  # said twice
    ]
    assert tidy(notes) == [
        "steps.parquet is missing: I.M. and jerk are skipped; I.M., I.D. and jerk figures skipped.",
        "events.csv is missing: incident rates and lap times are skipped; final lap time figure "
        "skipped.",
    ]


def test_a_consequence_without_a_missing_file_stays_as_it_is() -> None:
    # responses.csv is there, but every answer was excluded: nothing to fold it into.
    notes = ["No Likert responses: Likert figures skipped.", "Excluded P01 session 2 (aborted)."]
    assert tidy(notes) == notes
    assert tidy(["responses.csv is missing: the analyses that need it are skipped."]) == [
        "responses.csv is missing: the analyses that need it are skipped."
    ]


def test_measures_not_tested_for_one_reason_are_listed_together() -> None:
    notes = [
        "Average I.M.: no data, not tested.",
        "study.json is missing: no study name or protocol in the report.",
        "Likert agency: no responses, not tested.",
        "Average jerk (all steps): no data, not tested.",
        "Over-reliance (session 1 vs 3): Average I.M.: fewer than two groups with data, not tested.",
        "Likert comfort: no responses, not tested.",
    ]
    assert tidy(notes) == [
        "Not tested (no data): Average I.M.; Average jerk (all steps).",
        "study.json is missing: no study name or protocol in the report.",
        "Not tested (no responses): Likert agency; Likert comfort.",
        "Not tested (fewer than two groups with data): Over-reliance (session 1 vs 3): Average I.M.",
    ]
