"""Replicated simulated studies (`hcsf.study.replications`): seeds of their own, folders that
always hold one whole study, and the same digest for the same seed."""

from __future__ import annotations

from pathlib import Path

import pytest

from hcsf.study.replications import (
    FOLDER_FORMAT,
    plan,
    replication_seed,
    run_replication,
    write_summary,
)
from hcsf.study.simulate import SimulationError


def test_each_replication_has_its_own_seed_whatever_the_batch_size(tmp_path: Path) -> None:
    seeds = [replication_seed(7, r) for r in range(1, 6)]
    assert len(set(seeds)) == 5 and all(s > 0 for s in seeds)
    assert [j.seed for j in plan(7, 2, 3, tmp_path / "a")] == seeds[:2]
    jobs = plan(7, 5, 3, tmp_path / "b")
    assert [j.seed for j in jobs] == seeds
    assert [Path(j.folder).name for j in jobs] == [FOLDER_FORMAT.format(r) for r in range(1, 6)]
    assert replication_seed(8, 1) != seeds[0]


def test_a_batch_needs_a_new_folder_and_at_least_one_of_everything(tmp_path: Path) -> None:
    with pytest.raises(SimulationError, match="--replications must be at least 1"):
        plan(0, 0, 3, tmp_path / "new")
    with pytest.raises(SimulationError, match="--participants must be at least 1"):
        plan(0, 2, 0, tmp_path / "new")
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "x").write_text("kept")
    with pytest.raises(SimulationError, match="not an empty folder"):
        plan(0, 2, 3, tmp_path / "used")
    assert (tmp_path / "used" / "x").read_text() == "kept"


@pytest.mark.slow
def test_a_rerun_replaces_a_killed_attempt_and_gives_the_same_study(tmp_path: Path) -> None:
    (job,) = plan(3, 1, 1, tmp_path / "reps", minutes_scale=0.01)
    leftover = tmp_path / "reps" / ".rep-001.partial"
    leftover.mkdir(parents=True)
    (leftover / "study.sqlite").write_text("what a killed attempt left")
    first = run_replication(job)
    assert not leftover.exists()
    folder = Path(job.folder)
    assert (folder / "study.sqlite").is_file() and (folder / "export" / "steps.parquet").is_file()
    assert (first.participants, first.sessions, first.failed) == (1, 3, [])
    again = run_replication(job)  # Ray re-running a task whose result was lost
    assert again == first and sorted(p.name for p in folder.iterdir()) == ["export", "study.sqlite"]
    summary = write_summary(tmp_path / "reps", [first]).read_text().splitlines()
    assert summary[0] == "replication,seed,participants,failed,sessions,answers,digest"
    assert summary[1] == f"1,{job.seed},1,,3,{first.answers},{first.digest}"
