"""Read track files: the TUMFTM racetrack-database and assetto_corsa_gym CSV formats.

TUMFTM: ``x_m,y_m,w_tr_right_m,w_tr_left_m`` (centre line and widths; the header is a
``#`` comment). assetto_corsa_gym: ``left_border_x,left_border_y,right_border_x,
right_border_y,pos_x,pos_y`` (borders and the racing line). A racing-line file of
either project (``x_m,y_m`` or ``pos_x,pos_y``) may be given as the reference path.
Every error names the file and the line. ``write_tumftm``, ``write_ac`` and ``write_line``
write a track in those formats (the tests write the default circuit in both).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from hcsf.sim.track import Array, Track, TrackError, first_self_intersection

TUMFTM_COLUMNS = ("x_m", "y_m", "w_tr_right_m", "w_tr_left_m")
AC_COLUMNS = (
    "left_border_x",
    "left_border_y",
    "right_border_x",
    "right_border_y",
    "pos_x",
    "pos_y",
)
LINE_COLUMNS = (("x_m", "y_m"), ("pos_x", "pos_y"))
DEFAULT_CIRCUIT = "hcsf_ring.csv"


class TrackFileError(ValueError):
    """A track file that cannot be read; the message starts with ``file:line:``."""


def _fail(path: Path, line: int, problem: str) -> TrackFileError:
    return TrackFileError(f"{path}:{line}: {problem}")


def read_table(path: Path) -> tuple[tuple[str, ...], Array, list[int]]:
    """Parse a numeric CSV with a header row (optionally ``#``-commented).

    Returns the column names, the values (rows, columns) and each row's 1-based file line.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TrackFileError(f"{path}: cannot read: {exc}") from exc
    header: tuple[str, ...] | None = None
    rows: list[list[float]] = []
    lines: list[int] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if header is None:
            header = tuple(c.strip() for c in line.lstrip("#").split(","))
            continue
        if line.startswith("#"):
            continue
        cells = line.split(",")
        if len(cells) != len(header):
            raise _fail(path, number, f"expected {len(header)} columns, found {len(cells)}")
        try:
            values = [float(c) for c in cells]
        except ValueError:
            raise _fail(path, number, f"not a number in {line!r}") from None
        if not all(np.isfinite(values)):
            raise _fail(path, number, "value is NaN or infinite")
        rows.append(values)
        lines.append(number)
    if header is None:
        raise TrackFileError(f"{path}:1: file is empty")
    return header, np.asarray(rows, float).reshape(-1, len(header)), lines


def _build(path: Path, lines: list[int], make) -> Track:
    """Construct a track, turning geometric errors into file:line errors."""
    if len(lines) < 10:
        last = lines[-1] if lines else 1
        raise _fail(path, last, f"a track needs at least 10 points, found {len(lines)}")
    try:
        return make()
    except TrackError as exc:
        line = lines[exc.point] if exc.point is not None else lines[0]
        raise _fail(path, line, str(exc)) from None


def load_tumftm(path: Path | str, name: str | None = None) -> Track:
    """Load a TUMFTM racetrack-database file (centre line + right/left widths)."""
    path = Path(path)
    header, data, lines = read_table(path)
    if header != TUMFTM_COLUMNS:
        raise _fail(path, 1, f"expected columns {','.join(TUMFTM_COLUMNS)}, got {','.join(header)}")
    return _build(
        path,
        lines,
        lambda: Track(data[:, 0], data[:, 1], data[:, 3], data[:, 2], name=name or path.stem),
    )


def load_ac(path: Path | str, name: str | None = None) -> Track:
    """Load an assetto_corsa_gym track file (borders + racing line)."""
    path = Path(path)
    header, data, lines = read_table(path)
    if header != AC_COLUMNS:
        raise _fail(path, 1, f"expected columns {','.join(AC_COLUMNS)}, got {','.join(header)}")

    def make() -> Track:
        left, right, line = data[:, 0:2], data[:, 2:4], data[:, 4:6]
        for label, outline in (("left border", left), ("right border", right)):
            if len(outline) >= 10:
                hit = first_self_intersection(outline)
                if hit is not None:
                    raise TrackError(f"{label} crosses itself near this point", hit[0])
        centre = 0.5 * (left + right)
        half = 0.5 * np.hypot(*(left - right).T)
        return Track(
            centre[:, 0], centre[:, 1], half, half, name=name or path.stem, reference_xy=line
        )

    return _build(path, lines, make)


def load_line(path: Path | str) -> Array:
    """Load a racing-line file (``x_m,y_m`` or ``pos_x,pos_y``) as points (N, 2)."""
    path = Path(path)
    header, data, lines = read_table(path)
    if header not in LINE_COLUMNS:
        raise _fail(path, 1, f"expected columns x_m,y_m or pos_x,pos_y, got {','.join(header)}")
    if len(lines) < 10:
        raise _fail(path, lines[-1] if lines else 1, "a line needs at least 10 points")
    return data


def detect_format(path: Path | str) -> str:
    """Return ``"tumftm"`` or ``"ac"`` from a file's header row."""
    path = Path(path)
    header, _, _ = read_table(path)
    if header == TUMFTM_COLUMNS:
        return "tumftm"
    if header == AC_COLUMNS:
        return "ac"
    raise _fail(
        path,
        1,
        f"unknown track format: columns {','.join(header)} "
        f"(expected {','.join(TUMFTM_COLUMNS)} or {','.join(AC_COLUMNS)})",
    )


def load_track(path: Path | str, reference: Path | str | None = None) -> Track:
    """Load a track in either format, optionally with a separate racing-line file."""
    path = Path(path)
    track = load_tumftm(path) if detect_format(path) == "tumftm" else load_ac(path)
    if reference is not None:
        track.reference_xy = load_line(reference)
    return track


def write_tumftm(track: Track, path: Path | str) -> Path:
    """Write a track's centre line and widths (its 1 m table) as a TUMFTM file."""
    rows = np.column_stack([track.cx, track.cy, track.wr, track.wl])
    return _write_rows(Path(path), TUMFTM_COLUMNS, rows, comment=True)


def write_ac(track: Track, path: Path | str, line: Array | None = None) -> Path:
    """Write a track as an assetto_corsa_gym file: both borders and a racing line.

    ``line`` (N, 2) is resampled to the border points by arc length; without one the
    track's ``reference_xy``, else its centre line, is written as the racing line.
    """
    left, right = track.borders()
    if line is None:
        line = track.reference_xy
    if line is None:
        points = np.column_stack([track.cx, track.cy])
    else:
        points = _points_at(track, np.asarray(line, float))
    return _write_rows(Path(path), AC_COLUMNS, np.column_stack([left, right, points]))


def write_line(points: Array, path: Path | str, columns: tuple[str, str] = ("x_m", "y_m")) -> Path:
    """Write a racing line (N, 2) as ``x_m,y_m`` (TUMFTM) or ``pos_x,pos_y`` (assetto_corsa_gym)."""
    if columns not in LINE_COLUMNS:
        raise ValueError(f"columns must be one of {LINE_COLUMNS}, got {columns}")
    return _write_rows(Path(path), columns, np.asarray(points, float), comment=columns[0] == "x_m")


def _points_at(track: Track, line: Array) -> Array:
    """The closed polyline ``line`` resampled at the arc lengths of the track's table points."""
    closed = np.vstack([line, line[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    at = np.linspace(0.0, s[-1], track.n_points, endpoint=False)
    return np.column_stack([np.interp(at, s, closed[:, 0]), np.interp(at, s, closed[:, 1])])


def _write_rows(path: Path, columns: tuple[str, ...], rows: Array, comment: bool = False) -> Path:
    header = ("# " if comment else "") + ",".join(columns)
    body = "\n".join(",".join(f"{v:.6f}" for v in row) for row in rows)
    path.write_text(f"{header}\n{body}\n", encoding="utf-8")
    return path


def default_circuit() -> Track:
    """The project's own circuit, shipped as package data (hcsf/data/tracks, TUMFTM format)."""
    ref = resources.files("hcsf").joinpath("data", "tracks", DEFAULT_CIRCUIT)
    with resources.as_file(ref) as path:
        return load_tumftm(path, name="hcsf-ring")
