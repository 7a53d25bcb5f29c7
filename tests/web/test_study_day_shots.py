"""docs/study-day.md's images: the copy script fits real PNGs to 1400 × 900 and keeps them
small, names a missing screenshot, skips the optional replay one; the page shows each image,
and every required one is in docs/study-day/."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from PIL import Image, ImageDraw

from tests.web.study_day_shots import ROOT, SHOTS, SIZE, Shot, copy_all

DOC = ROOT / "docs" / "study-day.md"


def _screenshot(path: Path, size: tuple[int, int]) -> None:
    """A page-like PNG: a header bar, text-like lines and a noisy photo corner."""
    image = Image.new("RGB", size, "white")
    draw = ImageDraw.Draw(image)
    draw.rectangle((0, 0, size[0], 48), fill=(30, 60, 110))
    for y in range(80, size[1] - 20, 24):
        draw.text((24, y), f"P{y:03d} completed · 300 s · questionnaire 8 / 8", fill="black")
    image.paste(Image.effect_noise((200, 200), 60).convert("RGB"), (size[0] - 220, 60))
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path)


def test_the_shots_are_fitted_to_1400_by_900_and_kept_small(tmp_path: Path):
    shots = (
        Shot("out/web/board.png", "board.png", "test_board_browser.py"),
        Shot("out/web/live.png", "live.png", "test_live_browser.py"),
        Shot("out/web/replay.png", "replay.png", "the replay test", optional=True),
    )
    _screenshot(tmp_path / "out/web/board.png", SIZE)
    _screenshot(tmp_path / "out/web/live.png", (1280, 1900))  # a full-page shot, taller
    lines = copy_all(tmp_path, shots)
    assert lines[-1] == "skipped replay.png: out/web/replay.png not made yet (the replay test)"
    for name in ("board.png", "live.png"):
        made = tmp_path / "docs/study-day" / name
        assert Image.open(made).size == SIZE and Image.open(made).mode == "P"
        assert made.stat().st_size < (tmp_path / "out/web" / name).stat().st_size
    live = Image.open(tmp_path / "docs/study-day/live.png").convert("RGB")
    assert live.getpixel((10, 450)) == (255, 255, 255)  # scaled down, not stretched: margins
    assert not (tmp_path / "docs/study-day/replay.png").exists()


def test_a_missing_screenshot_is_named_with_the_test_that_makes_it(tmp_path: Path):
    with pytest.raises(SystemExit, match=r"out/web/board-waiting\.png is missing: run "
                                         r"tests/web/test_board_browser\.py first"):  # fmt: skip
        copy_all(tmp_path)
    assert not (tmp_path / "docs").exists()  # nothing copied


def test_the_study_day_page_shows_every_shot_and_the_required_ones_are_there():
    shown = re.findall(r"!\[[^\]]+\]\(study-day/([^)]+)\)", DOC.read_text(encoding="utf-8"))
    assert sorted(shown) == sorted(s.name for s in SHOTS)
    for shot in SHOTS:
        image = ROOT / "docs" / "study-day" / shot.name
        if shot.optional and not image.exists():
            continue
        assert Image.open(image).size == SIZE, shot.name
        assert image.stat().st_size < 250_000, f"{shot.name} is {image.stat().st_size} bytes"
