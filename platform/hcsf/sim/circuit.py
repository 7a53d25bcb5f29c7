"""The project's default circuit, authored as straights and arcs.

``python -m hcsf.sim.circuit`` rewrites ``hcsf/data/tracks/hcsf_ring.csv`` (TUMFTM
format, shipped as package data); a test checks that the file matches this layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d

from hcsf.sim.track import Array


@dataclass(frozen=True)
class Piece:
    """One layout element: a straight (``angle_deg == 0``) or an arc of given radius."""

    length: float = 0.0
    radius: float = 0.0
    angle_deg: float = 0.0  # positive = left turn
    width: float = 12.0


def straight(length: float, width: float = 13.0) -> Piece:
    """A straight of ``length`` metres."""
    return Piece(length=length, width=width)


def turn(radius: float, angle_deg: float, width: float = 12.0) -> Piece:
    """An arc: positive angles turn left, negative right."""
    return Piece(radius=radius, angle_deg=angle_deg, width=width)


#: The layout; the two straights marked in CLOSING_STRAIGHTS are resized to close the loop.
LAYOUT: tuple[Piece, ...] = (
    straight(1000.0, 14.0),  # 0 main straight
    turn(45.0, 90.0),  # 1 T1, heavy braking
    straight(260.0),  # 2
    turn(130.0, -45.0),  # 3 fast right kink
    turn(80.0, 90.0),  # 4
    straight(420.0, 13.0),  # 5
    turn(170.0, 45.0),  # 6 fast sweeper
    straight(850.0, 13.0),  # 7 back straight
    turn(14.0, 180.0, 13.0),  # 8 hairpin
    straight(340.0, 13.0),  # 9
    turn(35.0, -90.0, 11.0),  # 10 right
    straight(220.0),  # 11 (resized to close)
    turn(30.0, 55.0, 11.0),  # 12 chicane left
    turn(30.0, -55.0, 11.0),  # 13 chicane right
    straight(180.0),  # 14
    turn(40.0, -90.0),  # 15 right
    straight(320.0),  # 16 (resized to close)
    turn(55.0, 90.0),  # 17 left
    straight(160.0),  # 18
    turn(70.0, 90.0),  # 19 final corner (angle set to close the heading)
)
CLOSING_STRAIGHTS = (11, 16)
FINAL_TURN = 19
POINT_SPACING = 4.0
TRANSITION = 12.0  # sigma (m) of the curvature smoothing: clothoid-like entries


def _curvature_profile(pieces: list[Piece], ds: float) -> Array:
    """Curvature sampled every ``ds`` metres along the pieces."""
    out = []
    for p in pieces:
        if p.angle_deg == 0.0:
            n = max(round(p.length / ds), 1)
            out.append(np.zeros(n))
        else:
            arc = p.radius * np.radians(abs(p.angle_deg))
            n = max(round(arc / ds), 1)
            out.append(np.full(n, np.sign(p.angle_deg) / p.radius * arc / (n * ds)))
    return np.concatenate(out)


def _widths(pieces: list[Piece], ds: float) -> Array:
    out = []
    for p in pieces:
        length = p.length if p.angle_deg == 0.0 else p.radius * np.radians(abs(p.angle_deg))
        out.append(np.full(max(round(length / ds), 1), p.width))
    return np.concatenate(out)


def _integrate(kappa: Array, ds: float) -> tuple[Array, Array, Array]:
    heading = np.concatenate([[0.0], np.cumsum(kappa[:-1] * ds)])
    x = np.concatenate([[0.0], np.cumsum(np.cos(heading[:-1]) * ds)])
    y = np.concatenate([[0.0], np.cumsum(np.sin(heading[:-1]) * ds)])
    return x, y, heading


def _close(pieces: list[Piece]) -> list[Piece]:
    """Set the final turn so headings close, then the two straights so the ends meet."""
    total = sum(p.angle_deg for i, p in enumerate(pieces) if i != FINAL_TURN)
    final = pieces[FINAL_TURN]
    pieces[FINAL_TURN] = turn(final.radius, 360.0 - total, final.width)
    # End point is linear in the two straights' lengths: solve the 2x2 system.
    ds = 0.5

    def end(lengths: tuple[float, float]) -> Array:
        trial = list(pieces)
        for k, length in zip(CLOSING_STRAIGHTS, lengths, strict=True):
            trial[k] = straight(length, trial[k].width)
        kappa = gaussian_filter1d(_curvature_profile(trial, ds), TRANSITION / ds, mode="wrap")
        x, y, h = _integrate(kappa, ds)
        return np.array([x[-1] + np.cos(h[-1]) * ds, y[-1] + np.sin(h[-1]) * ds])

    base = tuple(pieces[k].length for k in CLOSING_STRAIGHTS)
    e0 = end(base)
    jac = np.column_stack([end((base[0] + 1.0, base[1])) - e0, end((base[0], base[1] + 1.0)) - e0])
    step = np.linalg.solve(jac, -e0)
    for k, d in zip(CLOSING_STRAIGHTS, step, strict=True):
        pieces[k] = straight(pieces[k].length + float(d), pieces[k].width)
    return pieces


def build_layout() -> tuple[Array, Array, Array]:
    """Centre-line points (x, y) and full track width, spaced ``POINT_SPACING`` apart."""
    pieces = _close(list(LAYOUT))
    ds = 0.5
    kappa = gaussian_filter1d(_curvature_profile(pieces, ds), TRANSITION / ds, mode="wrap")
    width = gaussian_filter1d(_widths(pieces, ds), 20.0 / ds, mode="wrap")
    x, y, h = _integrate(kappa, ds)
    # Spread the remaining sub-metre gap along the lap.
    frac = np.arange(x.size) / x.size
    x = x - frac * (x[-1] + np.cos(h[-1]) * ds - x[0])
    y = y - frac * (y[-1] + np.sin(h[-1]) * ds - y[0])
    step = round(POINT_SPACING / ds)
    return x[::step], y[::step], width[::step]


def write_default_circuit(path: Path) -> None:
    """Write the layout as a TUMFTM-format CSV."""
    x, y, width = build_layout()
    rows = [f"{a:.4f},{b:.4f},{w / 2:.3f},{w / 2:.3f}" for a, b, w in zip(x, y, width, strict=True)]
    path.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(rows) + "\n")


DATA_FILE = Path(__file__).resolve().parents[1] / "data" / "tracks" / "hcsf_ring.csv"

if __name__ == "__main__":
    DATA_FILE.parent.mkdir(exist_ok=True)
    write_default_circuit(DATA_FILE)
    print(f"wrote {DATA_FILE}")
