"""The default circuit: GP-like, 4-6 km, with straights, a hairpin and technical corners."""

from __future__ import annotations

import numpy as np

from hcsf.sim import circuit
from hcsf.sim.track import Track


def test_shipped_file_matches_the_layout(ring: Track) -> None:
    x, y, width = circuit.build_layout()
    data = np.loadtxt(circuit.DATA_FILE, delimiter=",", comments="#")
    assert data.shape == (x.size, 4)
    assert np.allclose(data[:, 0], x, atol=1e-3) and np.allclose(data[:, 1], y, atol=1e-3)
    assert np.allclose(data[:, 2] + data[:, 3], width, atol=2e-3)


def test_gp_like_features(ring: Track) -> None:
    assert 4000.0 <= ring.length <= 6000.0
    radius = 1.0 / np.maximum(np.abs(ring.curvature), 1e-9)
    assert radius.min() < 25.0  # a hairpin
    straight = np.abs(ring.curvature) < 1e-3
    # Longest run of straight track (wrapping around the start line).
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], straight, [0]]).astype(int))))
    assert runs[::2].max() * ring.ds > 700.0
    # Technical corners: several distinct turns tighter than 50 m.
    tight = np.abs(ring.curvature) > 1 / 50.0
    assert np.count_nonzero(np.diff(tight.astype(int)) == 1) >= 5
    assert (ring.wl + ring.wr).min() > 10.0 and (ring.wl + ring.wr).max() <= 14.0
