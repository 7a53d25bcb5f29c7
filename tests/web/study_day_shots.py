"""Copy the browser tests' screenshots that docs/study-day.md shows into docs/study-day/, as
small 1400 × 900 PNGs.

Run the browser tests first (they write out/web/ and out/drive/), then::

    make study-day-shots      # or: .venv/bin/python -m tests.web.study_day_shots

A screenshot of another size is scaled down onto a white 1400 × 900 page (never stretched);
each is reduced to a 128-colour palette, which keeps a dashboard page near 50 KB. A required
screenshot that is missing stops the copy with its name and the test that makes it; an
optional one (the replay page, another engineer's) is skipped with a line saying so.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from PIL import Image

ROOT = Path(__file__).resolve().parents[2]
SIZE = (1400, 900)
COLOURS = 128


@dataclass(frozen=True)
class Shot:
    """One image of docs/study-day.md: where a browser test leaves it and its name in the docs."""

    source: str
    name: str
    made_by: str
    optional: bool = False


SHOTS = (
    Shot("out/web/board-waiting.png", "board.png", "tests/web/test_board_browser.py"),
    Shot("out/web/board-running.png", "board-running.png", "tests/web/test_board_browser.py"),
    Shot("out/web/participant-tablet-qr.png", "tablet-qr.png", "tests/web/test_board_browser.py"),
    Shot(
        "out/web/participant-tablet-done.png", "tablet-done.png", "tests/web/test_board_browser.py"
    ),
    Shot("out/web/audit-filtered.png", "audit.png", "tests/web/test_board_browser.py"),
    Shot("out/web/live-session.png", "live.png", "tests/web/test_live_browser.py"),
    Shot("out/drive/calibration.png", "calibration.png", "tests/web/test_drive_browser.py"),
    Shot("out/web/replay.png", "replay.png", "the replay page's browser test", optional=True),
)
"""Every image the page shows, in its order."""


def fitted(image: Image.Image, size: tuple[int, int] = SIZE) -> Image.Image:
    """``image`` on a white page of ``size``: as it is when it has that size, else scaled
    down (keeping its proportions, top-aligned: a page's head matters most) and centred."""
    image = image.convert("RGB")
    if image.size == size:
        return image
    scale = min(size[0] / image.width, size[1] / image.height, 1.0)
    shrunk = image.resize((round(image.width * scale), round(image.height * scale)),
                          Image.Resampling.LANCZOS)  # fmt: skip
    page = Image.new("RGB", size, "white")
    page.paste(shrunk, ((size[0] - shrunk.width) // 2, 0))
    return page


def copy_shot(source: Path, target: Path) -> int:
    """Write ``source`` to ``target`` as a fitted, palette PNG; returns the bytes written."""
    small = fitted(Image.open(source)).quantize(colors=COLOURS, method=Image.Quantize.MEDIANCUT)
    target.parent.mkdir(parents=True, exist_ok=True)
    small.save(target, optimize=True)
    return target.stat().st_size


def copy_all(root: Path = ROOT, shots: tuple[Shot, ...] = SHOTS) -> list[str]:
    """Copy every shot into root/docs/study-day/; the lines to print. Raises SystemExit naming
    the first required screenshot that is missing (nothing is copied then)."""
    missing = [s for s in shots if not s.optional and not (root / s.source).is_file()]
    if missing:
        first = missing[0]
        raise SystemExit(f"{first.source} is missing: run {first.made_by} first "
                         f"({len(missing)} screenshot(s) missing)")  # fmt: skip
    lines = []
    for shot in shots:
        source, target = root / shot.source, root / "docs" / "study-day" / shot.name
        if not source.is_file():
            lines.append(f"skipped {shot.name}: {shot.source} not made yet ({shot.made_by})")
            continue
        lines.append(f"{shot.source} -> {target.relative_to(root)} "
                     f"({copy_shot(source, target) // 1024} KiB)")  # fmt: skip
    return lines


def main() -> int:
    for line in copy_all():
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
