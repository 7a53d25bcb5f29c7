"""Monitors per track in `hcsf session run`: what a session on another track than the
monitor's needs (an unassisted one: none; an assisted one: a monitor of its track)."""

from __future__ import annotations

import numpy as np
import pytest

from hcsf.cli.session_setup import session_monitor
from hcsf.errors import HcsfError
from hcsf.sim.track import Track


@pytest.fixture(scope="module")
def oval() -> Track:
    """A track no shipped monitor was trained for (an oval of 200 m radius)."""
    theta = np.linspace(0.0, 2 * np.pi, 400, endpoint=False)
    x, y = 200.0 * np.cos(theta), 120.0 * np.sin(theta)
    return Track(x, y, np.full(400, 6.0), np.full(400, 6.0), name="test-oval")


def test_an_unassisted_session_needs_no_monitor_of_its_track(oval: Track) -> None:
    assert session_monitor(None, oval, "none") is None  # Q and V are then not logged


def test_an_assisted_session_without_a_monitor_of_its_track_is_refused_with_the_command(
    oval: Track,
) -> None:
    with pytest.raises(HcsfError) as refused:
        session_monitor(None, oval, "hcsf")
    line = str(refused.value)
    assert "\n" not in line and "no monitor for track 'test-oval'" in line
    assert "`hcsf train --track FILE`" in line and "--monitor" in line


def test_the_shipped_monitor_serves_its_own_track_whatever_the_condition() -> None:
    from hcsf.sim.track_io import default_circuit

    for kind in ("none", "hcsf", "lrsf"):
        assert session_monitor(None, default_circuit(), kind) is not None


def test_train_takes_a_track_file(tmp_path) -> None:
    from typer.testing import CliRunner

    from hcsf.cli import app

    missing = tmp_path / "no-such-track.csv"
    result = CliRunner().invoke(
        app, ["train", "--track", str(missing), "--out", str(tmp_path / "o")]
    )
    assert result.exit_code != 0
    assert "no-such-track.csv" in (result.output + str(result.exception))
