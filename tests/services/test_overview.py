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
