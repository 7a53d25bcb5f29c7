"""`hcsf power` on the platform's own export: a study simulated with `hcsf simulate-study` (cars
that leave the track and touch the opponent), exported with `hcsf export`, is a pilot."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from hcsf.cli import main

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore")]


def test_a_simulated_studys_export_is_a_pilot_for_power(tmp_path: Path) -> None:
    db = f"sqlite:///{tmp_path / 'study.sqlite'}"
    simulate = ["--db", db, "simulate-study", "--participants", "9", "--seed", "2",
                "--minutes-scale", "0.1", "--quiet"]  # fmt: skip
    assert main(simulate) == 0
    assert main(["--db", db, "export", str(tmp_path / "export")]) == 0
    events = pd.read_csv(tmp_path / "export" / "events.csv")
    assert {"collision", "out_of_track"} <= set(events["kind"])

    out = tmp_path / "power"
    power = ["power", "--from", str(tmp_path / "export"), "--participants", "9,12",
             "--studies", "20", "--seed", "1", "--out", str(out)]  # fmt: skip
    assert main(power) == 0
    table = pd.read_csv(out / "power.csv")
    assert set(table["participants"]) == {9, 12}
    # Every claim gets a probability per verdict at each size, and they sum to one.
    sums = table.groupby(["claim", "participants"])["probability"].sum()
    assert len(sums) == 2 * table["claim"].nunique() and (sums.round(9) == 1).all()
    assert (out / "power.json").is_file() and (out / "preregistration.md").is_file()
