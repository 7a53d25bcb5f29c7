"""Loaders and writers for the TUMFTM and assetto_corsa_gym formats: on the default circuit
written in each format, and on the real external files where they are present."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hcsf.sim.track import Track
from hcsf.sim.track_io import (
    TrackFileError,
    detect_format,
    load_ac,
    load_track,
    load_tumftm,
)


def polyline_length(points: np.ndarray) -> float:
    closed = np.vstack([points, points[:1]])
    return float(np.hypot(*np.diff(closed, axis=0).T).sum())


def test_default_circuit_round_trips_through_tumftm(ring: Track, ring_files) -> None:
    track = load_tumftm(ring_files["tumftm"])
    assert track.length == pytest.approx(ring.length, rel=1e-3)
    assert np.allclose(track.wl, ring.wl, atol=0.01) and np.allclose(track.wr, ring.wr, atol=0.01)
    assert track.reference_xy is None


def test_default_circuit_round_trips_through_assetto_corsa_gym(
    ring: Track, ring_ac: Track, ring_line: np.ndarray
) -> None:
    assert ring_ac.length == pytest.approx(ring.length, rel=1e-3)
    widths = ring_ac.wl + ring_ac.wr
    assert np.allclose(widths, ring.wl + ring.wr, atol=0.02)
    assert polyline_length(ring_ac.reference_xy) == pytest.approx(
        polyline_length(ring_line), rel=1e-3
    )


def test_format_detection(ring_files) -> None:
    assert detect_format(ring_files["tumftm"]) == "tumftm"
    assert detect_format(ring_files["ac"]) == "ac"
    with pytest.raises(TrackFileError, match="unknown track format"):
        detect_format(ring_files["tumftm_line"])


def test_reference_line_file(ring_files, ring_line: np.ndarray) -> None:
    for track_file, line_file in (("tumftm", "tumftm_line"), ("ac", "ac_line")):
        track = load_track(ring_files[track_file], reference=ring_files[line_file])
        assert track.reference_xy.shape == ring_line.shape
        assert np.allclose(track.reference_xy, ring_line, atol=1e-5)


def test_tumftm_silverstone_length(tracks_dir: Path) -> None:
    track = load_tumftm(tracks_dir / "tumftm_silverstone.csv")
    assert track.length == pytest.approx(5887.0, rel=0.01)
    assert track.wl.min() > 5.0 and track.wl.max() < 10.0


def test_ac_silverstone_line_length(silverstone_ac: Track) -> None:
    assert polyline_length(silverstone_ac.reference_xy) == pytest.approx(5801.0, rel=0.01)
    widths = silverstone_ac.wl + silverstone_ac.wr
    assert widths.min() > 12.0 and widths.max() < 21.0


def test_real_files_format_detection(tracks_dir: Path) -> None:
    assert detect_format(tracks_dir / "tumftm_silverstone.csv") == "tumftm"
    assert detect_format(tracks_dir / "ac_ks_silverstone-gp.csv") == "ac"


def test_silverstone_reference_line_file(silverstone_tumftm: Track) -> None:
    assert polyline_length(silverstone_tumftm.reference_xy) == pytest.approx(5800.0, rel=0.01)


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    return path


def circle_rows(n: int = 40, radius: float = 100.0) -> list[str]:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return [f"{radius * np.cos(a):.3f},{radius * np.sin(a):.3f},5.0,5.0" for a in t]


HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n"


def test_wrong_columns_name_file_and_line(tmp_path: Path) -> None:
    rows = circle_rows()
    rows[4] = "1.0,2.0,3.0"
    path = write(tmp_path, HEADER + "\n".join(rows))
    with pytest.raises(TrackFileError, match=r"bad\.csv:6: expected 4 columns, found 3"):
        load_track(path)
    path = write(tmp_path, "a,b,c\n1,2,3\n")
    with pytest.raises(TrackFileError, match=r"bad\.csv:1: unknown track format"):
        load_track(path)


def test_too_few_points(tmp_path: Path) -> None:
    path = write(tmp_path, HEADER + "\n".join(circle_rows()[:5]))
    with pytest.raises(TrackFileError, match=r"bad\.csv:6: .*at least 10 points"):
        load_tumftm(path)


def test_nan_value(tmp_path: Path) -> None:
    rows = circle_rows()
    rows[10] = "nan,1.0,5.0,5.0"
    with pytest.raises(TrackFileError, match=r"bad\.csv:12: value is NaN"):
        load_tumftm(write(tmp_path, HEADER + "\n".join(rows)))


def test_open_outline(tmp_path: Path) -> None:
    rows = circle_rows(80)[:40]  # half a circle
    with pytest.raises(TrackFileError, match=r"bad\.csv:41: outline is open"):
        load_tumftm(write(tmp_path, HEADER + "\n".join(rows)))


def test_self_intersecting_outline(tmp_path: Path) -> None:
    t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    rows = [f"{100 * np.sin(a):.3f},{100 * np.sin(a) * np.cos(a):.3f},4,4" for a in t]
    with pytest.raises(TrackFileError, match=r"bad\.csv:\d+: outline crosses itself"):
        load_tumftm(write(tmp_path, HEADER + "\n".join(rows)))


def test_ac_border_crossing(tmp_path: Path, ring_files) -> None:
    lines = ring_files["ac"].read_text().splitlines()
    cells = lines[200].split(",")
    cells[0], cells[1] = lines[300].split(",")[0], lines[300].split(",")[1]
    lines[200] = ",".join(cells)
    with pytest.raises(TrackFileError, match=r"bad\.csv:\d+: left border crosses itself"):
        load_ac(write(tmp_path, "\n".join(lines)))
