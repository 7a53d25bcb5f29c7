"""`hcsf track info`: the quick check a lab runs on a new track."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hcsf.sim.info import count_corners, describe_track
from hcsf.sim.track import Track


def test_corner_count_of_simple_shapes() -> None:
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    circle = Track(100 * np.cos(t), 100 * np.sin(t), np.full(400, 6.0), np.full(400, 6.0))
    assert count_corners(circle) == 1
    # A stadium: two straights, two 180-degree turns.
    straight = np.linspace(0, 300, 60, endpoint=False)
    arc = np.linspace(-np.pi / 2, np.pi / 2, 40, endpoint=False)
    x = np.concatenate([straight, 300 + 50 * np.cos(arc), 300 - straight, -50 * np.cos(arc)])
    y = np.concatenate([np.full(60, -50.0), 50 * np.sin(arc), np.full(60, 50.0), -50 * np.sin(arc)])
    stadium = Track(x, y, np.full(x.size, 6.0), np.full(x.size, 6.0))
    assert count_corners(stadium) == 2


@pytest.mark.slow
def test_default_circuit_report(run_cli) -> None:
    code, out, err = run_cli("track", "info")
    assert code == 0, err
    assert "track: hcsf-ring" in out
    assert "length: 4476" in out
    assert "expert lap: " in out and "expert failures over the lap: 0" in out
    lap = float(out.split("expert lap: ")[1].split(" s")[0])
    assert 85.0 < lap < 110.0


@pytest.mark.slow
def test_default_circuit_written_as_files(ring_files, run_cli) -> None:
    code, out, err = run_cli("track", "info", ring_files["tumftm"])
    assert code == 0, err
    assert "track: tumftm_hcsf_ring" in out and "length: 4476" in out
    assert "reference line: computed" in out and "expert failures over the lap: 0" in out
    code, out, err = run_cli("track", "info", ring_files["ac"])
    assert code == 0, err
    assert "length: 4476" in out and "reference line: from the file" in out


@pytest.mark.slow
def test_real_tumftm_file(tracks_dir: Path, run_cli) -> None:
    code, out, err = run_cli("track", "info", tracks_dir / "tumftm_silverstone.csv")
    assert code == 0, err
    assert "length: 5886" in out and "reference line: computed" in out


def test_malformed_file_is_one_line_and_exit_2(tmp_path: Path, run_cli) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n1,2,3,4\n1,2,3\n")
    code, out, err = run_cli("track", "info", bad)
    assert code == 2 and out == ""
    assert "bad.csv:3: expected 4 columns, found 3" in err
    assert len(err.strip().splitlines()) == 1


def test_track_too_narrow_for_the_car() -> None:
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    narrow = Track(80 * np.cos(t), 80 * np.sin(t), np.full(200, 1.0), np.full(200, 1.0))
    summary = describe_track(narrow)
    assert summary.expert_lap_time is None and "narrower" in summary.problem
    assert any("expert lap: none" in line for line in summary.lines())
