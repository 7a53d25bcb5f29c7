"""The overview and the audit page: written once, read by the dashboard, the API and the CLI."""

from __future__ import annotations

from hcsf.services.overview import audit_page, study_overview
from hcsf.services.participants import assign, register


def test_the_overview_of_an_empty_database_names_every_condition(engine, protocol):
    o = study_overview(engine, protocol)
    assert o.study is None and o.participants == 0 and o.runs == {} and o.answers == 0
    assert o.groups == {code: 0 for code in protocol.condition_codes}


def test_the_overview_counts_participants_per_group(engine, protocol):
    for code in ("P001", "P002", "P003"):
        register(engine, protocol, code, 2, "alice")
    arms = [assign(engine, protocol, code, "alice").arm for code in ("P001", "P002")]
    o = study_overview(engine, protocol)
    assert o.study is not None and o.study.id == protocol.study.id
    assert o.participants == 3
    assert sum(o.groups.values()) == 2
    assert all(o.groups[arm] >= 1 for arm in arms)


def test_the_audit_page_is_the_newest_rows_newest_first(engine, protocol):
    register(engine, protocol, "P001", 2, "alice")
    register(engine, protocol, "P002", 2, "bob")
    rows = audit_page(engine, 2)
    assert [r.actor for r in rows] == ["bob", "alice"]
    assert rows[0].id > rows[1].id
    assert len(audit_page(engine, 1000)) == 3  # the study's creation, then the two


def test_the_audit_reads_as_sentences_with_codes_and_group_labels(engine, protocol):
    from hcsf.services.overview import audit_entries

    register(engine, protocol, "P013", 4, "alice")
    arm = assign(engine, protocol, "P013", "alice").arm
    found = audit_entries(engine, protocol)
    label = protocol.condition(arm).label
    assert [e.sentence for e in found.entries] == [
        f"P013 assigned to {label} (allocation 1)",
        "P013 registered (skill 4) by alice",
        f"alice created the study {protocol.study.id}",
    ]
    assert [e.code for e in found.entries] == ["P013", "P013", None]
    assert found.kinds == ["assignment", "participant_added", "study_created"] and not found.more


def test_the_audit_filters_by_kind_participant_and_day_in_pages(engine, protocol):
    from datetime import UTC, datetime, timedelta

    import pytest

    from hcsf.errors import HcsfError
    from hcsf.services.overview import audit_entries

    for k in range(1, 8):
        register(engine, protocol, f"P{k:03d}", 2, "alice")
    assign(engine, protocol, "P003", "alice")
    only = audit_entries(engine, protocol, code="P003")
    assert [e.row.action for e in only.entries] == ["assignment", "participant_added"]
    kind = audit_entries(engine, protocol, kind="participant_added", page=2, size=3)
    assert [e.code for e in kind.entries] == ["P004", "P003", "P002"] and kind.more
    last = audit_entries(engine, protocol, kind="participant_added", page=3, size=3)
    assert [e.code for e in last.entries] == ["P001"] and not last.more
    today = datetime.now(UTC).date()
    assert len(audit_entries(engine, protocol, day=today).entries) == 9
    assert audit_entries(engine, protocol, day=today - timedelta(days=1)).entries == []
    with pytest.raises(HcsfError, match="no participant 'P404'"):
        audit_entries(engine, protocol, code="P404")
