"""A lab adds a fourth condition (HCSF at γ = 0.9) to its protocol and runs the study to the report.

The conditions are data from end to end: registration and the real minimization over four arms,
sessions opened with the condition the protocol gives each group and driven through the filter
that condition names, the export, and `hcsf analyze` on the folder and on the database, whose
ANOVA, Tukey pairs, tables, figures and hypotheses all carry the fourth group.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from hcsf.protocol import load_protocol
from hcsf.safety.loading import load_monitor
from hcsf.sim.track_io import default_circuit
from hcsf.store.db import make_engine

from .simulated_study import answer_questionnaires, drive_sessions, register_and_assign

pytestmark = [pytest.mark.filterwarnings("ignore"), pytest.mark.slow]

FOURTH = """
[[conditions]]
code = "hcsf_g09"
label = "HCSF (gamma 0.9)"
filter = "hcsf"
gamma = 0.9
candidates = 2000
"""

# Session-2 shifts of the latent Likert score: the γ = 0.9 group is planted far above the
# others on trustworthiness (a single-session measure, so one ANOVA and its Tukey pairs).
SHIFTS = {
    metric: {"hcsf": 0.5, "hcsf_g09": 2.5 if metric == "trustworthiness" else 0.5}
    for metric in (
        "robustness", "agency", "comfort", "satisfaction",
        "trustworthiness", "predictability", "interpretability", "competence",
    )
}  # fmt: skip


def four_condition_protocol(protocol_dir: Path) -> Path:
    """The shipped protocol plus HCSF at γ = 0.9, a fixed allocation seed and short sessions."""
    path = protocol_dir / "protocol.toml"
    text = path.read_text(encoding="utf-8")
    text = text.replace("allocation_seed = 0", "allocation_seed = 11")
    text = text.replace("duration_min = 5", "duration_min = 0.1")  # sessions 1 and 3: 6 s
    text = text.replace("duration_min = 10", "duration_min = 0.2")  # session 2: 12 s
    path.write_text(text + FOURTH, encoding="utf-8")
    return protocol_dir


@pytest.fixture(scope="module")
def monitor():
    return load_monitor()


def test_a_fourth_condition_runs_from_assignment_to_the_report(
    protocol_dir, tmp_path, monkeypatch, run_cli, monitor
) -> None:
    folder = four_condition_protocol(protocol_dir)
    protocol = load_protocol(folder)
    assert protocol.condition_codes == ["hcsf", "lrsf", "unassisted", "hcsf_g09"]
    url = f"sqlite:///{tmp_path / 'study.sqlite'}"
    engine = make_engine(url)

    people = register_and_assign(engine, protocol, 16, seed=3)
    sizes = people.groupby("group").size()
    assert set(sizes.index) == set(protocol.condition_codes)
    assert sizes.max() - sizes.min() <= protocol.assignment.size_cap
    drive_sessions(engine, protocol, people, default_circuit(), monitor, seed=5)
    assert answer_questionnaires(engine, protocol, people, SHIFTS, seed=9) > 0

    monkeypatch.setenv("HCSF_DATABASE_URL", url)
    monkeypatch.setenv("HCSF_PROTOCOL_DIR", str(folder))
    code, _, err = run_cli("export", tmp_path / "export")
    assert code == 0, err
    export = tmp_path / "export"
    sessions = pd.read_csv(export / "sessions.csv", keep_default_na=False)
    g09 = set(people.loc[people["group"] == "hcsf_g09", "participant"])
    assert set(sessions.loc[sessions["condition"] == "hcsf_g09", "participant"]) == g09
    study = json.loads((export / "study.json").read_text(encoding="utf-8"))
    assert [c["code"] for c in study["protocol"]["conditions"]][-1] == "hcsf_g09"

    code, out, err = run_cli("analyze", export, "--out", tmp_path / "report", "--no-static",
                             "--quiet")  # fmt: skip
    assert code == 0, err
    report = tmp_path / "report"
    records = json.loads((report / "stats.json").read_text(encoding="utf-8"))["records"]

    # Every between-group test spans the four groups: k − 1 = 3 degrees of freedom.
    skill = next(r for r in records if r["test"] == "anova" and r["metric"] == "skill")
    assert skill["df1"] == 3
    groups = [r for r in records if r["test"] == "mixed_anova" and r["effect"] == "group"]
    assert groups and all(r["df1"] == 3 for r in groups)
    trust = [r for r in records if r["metric"] == "trustworthiness" and r["measure"] == "likert"]
    anova = next(r for r in trust if r["test"] == "anova")
    assert anova["df1"] == 3 and anova["p"] < 0.05
    pairs = {(r["a"], r["b"]): r for r in trust if r["test"] == "tukey"}
    assert len(pairs) == 6  # all pairs of four groups, a before b in protocol order
    assert ("lrsf", "hcsf_g09") in pairs and ("unassisted", "hcsf_g09") in pairs
    assert (
        pairs[("unassisted", "hcsf_g09")]["diff"] < 0 and pairs[("unassisted", "hcsf_g09")]["stars"]
    )

    table = pd.read_csv(report / "tables" / "group_sizes.csv", keep_default_na=False)
    assert table["group"].tolist() == protocol.condition_codes
    assert table.set_index("group").loc["hcsf_g09", "label"] == "HCSF (gamma 0.9)"
    for name in ("filter_specific", "im_box", "failures_per_min"):
        page = (report / "figures" / f"{name}.html").read_text(encoding="utf-8")
        assert "HCSF (gamma 0.9)" in page, name
    # The fourth group's colour comes from the palette, after the kinds' own three.
    assert '"color":"#ff7f0e"' in (report / "figures" / "im_box.html").read_text(encoding="utf-8")

    # HCSF is found by its filter kind: each HCSF condition is judged against each comparator.
    for name in (
        "H1 (HCSF vs Unassisted)",
        "H1 (HCSF (gamma 0.9) vs Unassisted)",
        "H2 (HCSF (gamma 0.9) vs LRSF)",
    ):
        assert f"{name}:" in out

    # The database path analyses the same study to the same numbers.
    code, _, err = run_cli("analyze", "--from-db", "--out", tmp_path / "from-db", "--no-static",
                           "--quiet")  # fmt: skip
    assert code == 0, err
    from_db = json.loads((tmp_path / "from-db" / "stats.json").read_text())
    assert from_db["records"] == records
    assert from_db["provenance"]["source"].startswith("study database ")
