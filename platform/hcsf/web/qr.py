"""The tablet link as a QR code: an inline SVG drawn on the server by segno (no script, no CDN),
so that the tablet opens the questionnaire in one scan."""

from __future__ import annotations

import segno
from markupsafe import Markup


def qr_svg(link: str, scale: int = 6) -> Markup:
    """``link`` as an inline SVG QR code (error correction M, a 4-module quiet zone)."""
    code = segno.make_qr(link, error="m")
    return Markup(code.svg_inline(scale=scale, border=4, title="Tablet link", dark="#000",
                                  light="#fff"))  # fmt: skip
