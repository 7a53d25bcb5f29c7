"""Participant codes: the exact rule in the message, at most 40 characters echoed, no case twins."""

from __future__ import annotations

import pytest

from hcsf.store.db import transaction
from hcsf.store.participants import (
    CODE_RULE,
    ParticipantError,
    add_participant,
    check_code,
    get_participant,
)

RULE = (
    "a code is 1–40 characters, each an ASCII letter A–Z or a–z, a digit 0–9, '-' or '_', "
    "and starts with a letter or digit"
)


@pytest.mark.parametrize("code", ["P001", "p-01", "lab2_P17", "0", "A" * 40])
def test_codes_that_follow_the_rule_are_kept(code):
    assert check_code(code) == code


@pytest.mark.parametrize(
    ("code", "problem"),
    [
        ("", "it is empty"),
        ("-P01", "it starts with '-'"),
        ("P#1", "character 2, '#', is not allowed"),
        ("Pé01", "character 2, 'é', is not allowed (only the ASCII letters A–Z are accepted)"),
        ("Ω1", "character 1, 'Ω', is not allowed (only the ASCII letters A–Z are accepted)"),
        ("A" * 41, "it is longer than 40 characters"),
    ],
)
def test_a_refused_code_says_exactly_why_and_what_the_rule_is(code, problem):
    with pytest.raises(ParticipantError) as refused:
        check_code(code)
    assert str(refused.value).endswith(f"is not valid: {problem}; {RULE}")
    assert CODE_RULE == RULE


def test_a_long_code_is_not_echoed_whole():
    code = "P" + "x" * 499
    with pytest.raises(ParticipantError) as refused:
        check_code(code)
    message = str(refused.value)
    assert f"participant code '{code[:40]}'… (500 characters) is not valid" in message
    assert code[:41] not in message


def test_codes_are_unique_regardless_of_case(engine, study_id):
    with transaction(engine) as s:
        add_participant(s, study_id, "p001", 2, "t")
    with pytest.raises(ParticipantError) as refused, transaction(engine) as s:
        add_participant(s, study_id, "P001", 3, "t")
    assert str(refused.value) == (
        "participant 'P001' is already registered in study 'hcsf-racing' as 'p001' "
        "(codes are unique regardless of case)"
    )
    did_you_mean = r"no participant 'P001' .*did you mean 'p001'\?"
    with pytest.raises(ParticipantError, match=did_you_mean), transaction(engine) as s:
        get_participant(s, study_id, "P001")


@pytest.mark.parametrize("skill", [0, 6, -1])
def test_a_skill_off_the_studys_scale_is_refused_naming_the_scale(engine, study_id, skill):
    """The scale is the one skill_scale.toml defines, read from the study's pinned protocol."""
    with pytest.raises(ParticipantError) as refused, transaction(engine) as s:
        add_participant(s, study_id, "P001", skill, "t")
    assert str(refused.value) == (
        f"skill {skill} is out of range: the driving-experience scale is 1–5"
    )
    with transaction(engine) as s:
        assert add_participant(s, study_id, "P001", 5, "t").skill == 5


def test_a_participant_of_no_study_is_refused(engine):
    refused = pytest.raises(ParticipantError, match="no study 'elsewhere' in the database")
    with refused, transaction(engine) as s:
        add_participant(s, "elsewhere", "P001", 2, "t")
