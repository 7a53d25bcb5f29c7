"""The server-rendered pages: the templates/ folder, the static/ folder beside it, and
`render`, which every router calls. Its own module so that the routers and `hcsf.web.app`
(which mounts them) import it and not each other."""

from __future__ import annotations

from pathlib import Path

from fastapi import Request
from fastapi.responses import HTMLResponse
from fastapi.templating import Jinja2Templates

HERE = Path(__file__).parent
"""The web package's folder: templates/ and static/ are shipped in it."""
templates = Jinja2Templates(directory=HERE / "templates")


def render(request: Request, name: str, status_code: int = 200, **values: object) -> HTMLResponse:
    """A page from templates/ with `values`."""
    return templates.TemplateResponse(request, name, values, status_code=status_code)
