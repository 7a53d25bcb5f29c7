"""The study protocol loads into typed objects and refuses anything malformed, naming file and key."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from hcsf.protocol import (
    ProtocolError,
    default_analysis,
    load_protocol,
    stored_protocol,
)
from tests.shared_files import shared_file


def test_default_protocol_is_the_papers_study(protocol):
    assert protocol.study.control_rate_hz == 30
    assert [(s.number, s.duration_min) for s in protocol.sessions] == [(1, 5), (2, 10), (3, 5)]
    assert [protocol.condition_for(n, "lrsf") for n in (1, 2, 3)] == [
        "unassisted",
        "lrsf",
        "unassisted",
    ]
    hcsf = protocol.condition("hcsf")
    assert (hcsf.gamma, hcsf.candidates) == (0.7, 2000)
    assert protocol.condition("unassisted").label == "Unassisted"  # the paper's word
    assert "may receive AI assistance" in protocol.session(2).briefing
    assert "No assistance" in protocol.session(1).briefing


def test_questionnaire_has_the_papers_sixteen_items(protocol):
    q = protocol.questionnaire
    assert len(q.items) == 16
    after = {s.number: {i.metric for i in q.items_for(s.questionnaire)} for s in protocol.sessions}
    core = {"robustness", "agency", "comfort", "satisfaction"}
    specific = {"trustworthiness", "predictability", "interpretability", "competence"}
    assert after == {1: core, 2: core | specific, 3: core}
    assert q.scale.points == 5 and len(q.scale.labels) == 5


def test_items_are_verbatim_from_the_paper(protocol):
    tex = shared_file("paper/safety-with-agency.tex").read_text(encoding="utf-8")
    statements = re.findall(
        r"\\textbf\{(?:affirmative|negated)\}: (.+?)(?:\s*\\newline|\s*\\\\)", tex
    )
    assert len(statements) == 16
    assert [i.text for i in protocol.questionnaire.items] == [s.strip() for s in statements]


def test_skill_scale_has_five_levels(protocol):
    levels = protocol.skill_scale.levels
    assert [lv.level for lv in levels] == [1, 2, 3, 4, 5]
    assert levels[0].text.startswith("I have no experience")


def _edit(directory: Path, name: str, old: str, new: str) -> None:
    path = directory / name
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize(
    ("name", "old", "new", "message"),
    [
        ("questionnaire.toml", 'metric = "agency"\npolarity = "affirmative"',
         'metric = "bravery"\npolarity = "affirmative"', "unknown metric 'bravery'"),
        ("questionnaire.toml", 'id = "comfort_neg"\nmetric = "comfort"\npolarity = "negated"',
         'id = "comfort_neg"\nmetric = "comfort"\npolarity = "affirmative"',
         "metric 'comfort' needs exactly one affirmative and one negated item"),
        ("questionnaire.toml", 'id = "agency_neg"', 'id = "agency_aff"', "duplicate id 'agency_aff'"),
        ("protocol.toml", 'condition = "assigned"', 'condition = "placebo"',
         "sessions[1].condition: refers to missing condition 'placebo'"),
        ("protocol.toml", "duration_min = 10", "duration_min = 0", "sessions[1].duration_min"),
        ("protocol.toml", "duration_min = 5", "duration_min = -5", "sessions[0].duration_min"),
        ("protocol.toml", 'code = "lrsf"', 'code = "hcsf"', "conditions[1]: duplicate id 'hcsf'"),
        ("protocol.toml", "number = 3", "number = 2", "duplicate id 2"),
        ("protocol.toml", 'code = "unassisted"', 'code = "none"', "reads as missing in pandas"),
        ("protocol.toml", "control_rate_hz = 30", "control_rate_hz = 30\nrate = 2", "study.rate"),
        ("protocol.toml", 'questionnaire = ["core", "filter"]', 'questionnaire = ["core", "ai"]',
         "unknown metric group 'ai'"),
        ("protocol.toml", "gamma = 0.7", "gamma = 1.7", "conditions[0].gamma"),
        ("skill_scale.toml", "level = 5", "level = 6", "levels[4].level"),
        ("protocol.toml", "drive for {duration}.", "drive for {minutes}.",
         "sessions[0].briefing: unknown placeholder {minutes}; only {duration} is filled in"),
        ("protocol.toml", "drive for {duration}.", "drive for {duration.", "sessions[0].briefing"),
    ],
)  # fmt: skip
def test_malformed_protocol_is_refused_naming_file_and_key(protocol_dir, name, old, new, message):
    _edit(protocol_dir, name, old, new)
    with pytest.raises(ProtocolError) as err:
        load_protocol(protocol_dir)
    assert str(err.value).startswith(str(protocol_dir / name))
    assert message in str(err.value)


def test_broken_toml_is_named(protocol_dir):
    (protocol_dir / "protocol.toml").write_text("[study\n")
    with pytest.raises(ProtocolError, match=r"protocol\.toml: not valid TOML"):
        load_protocol(protocol_dir)


def test_a_missing_file_is_named(protocol_dir):
    (protocol_dir / "skill_scale.toml").unlink()
    with pytest.raises(ProtocolError, match=r"skill_scale\.toml: file not found"):
        load_protocol(protocol_dir)


def test_a_lab_changes_durations_without_code(protocol_dir):
    _edit(protocol_dir, "protocol.toml", "duration_min = 10", "duration_min = 12.5")
    assert load_protocol(protocol_dir).session(2).duration_s == 750


def test_a_briefing_says_the_length_the_session_really_runs(protocol, protocol_dir):
    first, second = protocol.session(1), protocol.session(2)
    assert (
        first.briefing_for()
        == "You will drive for 5 minutes. No assistance is provided in this session."
    )
    assert second.briefing_for().startswith("You will drive for 10 minutes. ")
    assert (
        first.briefing_for(0.05)
        == "You will drive for 15 seconds. No assistance is provided in this session."
    )
    assert second.briefing_for(0.15).startswith("You will drive for 1 minute 30 seconds. ")
    _edit(protocol_dir, "protocol.toml", "drive for {duration}.", "drive for five minutes.")
    assert (
        load_protocol(protocol_dir)
        .session(1)
        .briefing_for(0.05)
        .startswith(
            "You will drive for five minutes."  # a lab's own words are kept as written
        )
    )


def test_fingerprint_follows_content(protocol, protocol_dir):
    assert load_protocol(protocol_dir).sha256() == protocol.sha256()
    _edit(protocol_dir, "protocol.toml", "duration_min = 10", "duration_min = 11")
    assert load_protocol(protocol_dir).sha256() != protocol.sha256()


_IM = 'im_mean = { unit = "action", margin = 0.05, filters = ["hcsf", "lrsf"] }'


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (_IM, 'im_mean = { unit = "action", filters = ["hcsf", "lrsf"] }',
         "analysis.metrics.im_mean: margin missing (in action)"),
        (_IM, 'im_mean = { unit = "action", margin = -0.05 }',
         "analysis.metrics.im_mean: margin must be greater than 0, got -0.05"),
        (_IM, 'im_mean = { unit = "action", margin = inf }',
         "analysis.metrics.im_mean: margin must be finite, got inf"),
        (_IM, 'im_mean = { unit = "points", margin = 0.05 }',
         "analysis.metrics.im_mean: margin given in 'points', but im_mean is in 'action'"),
        ('agency = { unit = "points", margin = 0.5 }\n', "",
         "analysis.metrics.agency: margin missing (in points)"),
        ('jerk_mean = { unit = "m/s^3"', 'jerk_mean = { unit = "m/s"',
         "analysis.metrics.jerk_mean: margin given in 'm/s', but jerk_mean is in 'm/s^3'"),
        (_IM, 'im_mean = { unit = "action", margin = 0.05, filters = ["manual"] }',
         "analysis.metrics.im_mean.filters[0]"),
        (_IM, 'speed = { unit = "m/s", margin = 1 }',
         "analysis.metrics.speed: not a metric of this study"),
    ],
)  # fmt: skip
def test_a_bad_margin_is_refused_in_one_line_naming_the_metric(protocol_dir, old, new, message):
    _edit(protocol_dir, "protocol.toml", old, new)
    with pytest.raises(ProtocolError) as err:
        load_protocol(protocol_dir)
    assert str(err.value).startswith(str(protocol_dir / "protocol.toml"))
    assert message in str(err.value) and "\n" not in str(err.value)


def test_the_packaged_analysis_section_states_the_defaults(protocol):
    assert protocol.analysis == default_analysis(protocol.questionnaire)
    assert protocol.analysis.metrics["im_mean"].filters == ["hcsf", "lrsf"]
    assert protocol.analysis.metrics["agency"].margin == 0.5


def test_a_protocol_without_analysis_section_gets_the_defaults_and_keeps_its_fingerprint(
    protocol, protocol_dir
):
    text = (protocol_dir / "protocol.toml").read_text()
    (protocol_dir / "protocol.toml").write_text(text[: text.index("# How the analysis judges")])
    bare = load_protocol(protocol_dir)
    assert bare.analysis == protocol.analysis
    assert bare.sha256() == protocol.sha256()


def test_a_study_pinned_before_the_analysis_section_still_validates_and_matches(protocol):
    old = protocol.to_json()
    del old["analysis"]  # the JSON a study row kept before the section existed
    rebuilt = stored_protocol(old, "packaged")
    assert rebuilt.analysis == protocol.analysis
    assert rebuilt.sha256() == protocol.sha256()


def test_a_changed_margin_changes_the_fingerprint(protocol, protocol_dir):
    _edit(protocol_dir, "protocol.toml", "agency = { unit = \"points\", margin = 0.5 }",
          "agency = { unit = \"points\", margin = 0.3 }")  # fmt: skip
    changed = load_protocol(protocol_dir)
    assert changed.analysis.metrics["agency"].margin == 0.3
    assert changed.sha256() != protocol.sha256()


def test_a_stored_protocol_with_a_bad_margin_is_refused_naming_the_metric(protocol):
    stored = protocol.to_json()
    stored["analysis"]["metrics"]["comfort"]["margin"] = -1
    with pytest.raises(ProtocolError, match=r"analysis\.metrics\.comfort: margin must be"):
        stored_protocol(stored, "packaged")


def test_the_analysis_reads_the_same_defaults_the_protocol_states(protocol):
    """The analysis may not import the platform: its copy of the defaults (for exports made
    before the section existed) must equal the packaged protocol's section."""
    from hcsf_analysis.metric_table import MetricTable, metric_table

    stated = metric_table({"protocol": protocol.to_json()})
    fallback = MetricTable()
    keys = [*protocol.analysis.metrics]
    assert [stated.rule(k) for k in keys] == [fallback.rule(k) for k in keys]
    assert stated.equivalence_alpha == fallback.equivalence_alpha
