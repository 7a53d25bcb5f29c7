"""The replay of a recorded run (``/sessions/{run_id}/replay``) and its self-contained file.

The page (templates/replay.html, static/replay/replay.js) draws the drive view's scene
(static/drive/scene.js, imported, not copied) from the stored steps, which it asks for in
windows from ``/api/v1/sessions/{run_id}/steps``; plotly.js comes from the installed package
(``/vendor/plotly.min.js``). ``standalone_html`` puts the same page in one file: its styles,
plotly, three.js, the scripts and every step inlined, so it opens with no server and no network
(``hcsf session replay RUN_ID --html FILE``). See docs/web.md.
"""

from __future__ import annotations

import json
from importlib.util import find_spec
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from sqlalchemy import Engine

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol
from hcsf.services.replay import RunNotFound, replay_bundle, replay_header
from hcsf.web.deps import CurrentLogin, Db, Proto
from hcsf.web.pages import HERE, render, templates
from hcsf.web.track_view import rig_geometry

router = APIRouter()

REPLAY_PAGE_CSP = (
    "default-src 'self'; style-src 'self' 'unsafe-inline'; frame-ancestors 'none'; "
    "form-action 'self'"
)
"""The app's policy, but plotly.js sets inline styles on its charts (styles only: no inline
script, no eval, nothing from another origin)."""
STATIC = HERE / "static"
WINDOW = 900
"""The steps of one window the page asks for (static/replay/replay.js's WINDOW)."""
FIRST = 90
"""The steps preloaded with the page (static/replay/replay.js's FIRST: three seconds): a small
request, drawn while the scene is built; the first whole window follows in the background."""
MODULES = (
    ("three.core.js", "drive/vendor/three/three.core.js", {}),
    ("three.module.js", "drive/vendor/three/three.module.js", {"./three.core.js": "three.core.js"}),
    ("scene.js", "drive/scene.js", {"./vendor/three/three.module.js": "three.module.js"}),
    ("replay.js", "replay/replay.js", {"../drive/scene.js": "scene.js"}),
)
"""The page's ES modules in the order a file without a server loads them (as blob URLs), each
with the imports to point at the ones before it."""


@router.get("/sessions/{run_id}/replay")
def replay_page(
    request: Request, db: Db, protocol: Proto, login: CurrentLogin, run_id: int,
    overlay: Annotated[str, Query(alias="with", max_length=20)] = "",
) -> Response:  # fmt: skip
    """The replay of run ``run_id`` (``?with=RUN_ID`` overlays a second run); 404 with the
    navigation for a run that is not this study's."""
    try:
        other = int(overlay) if overlay else None
    except ValueError:
        return _not_found(request, login, f"?with={overlay[:20]!r} is not a run id", 400)
    try:
        runs = [replay_header(db, protocol, r) for r in (run_id, other) if r is not None]
    except RunNotFound as e:
        return _not_found(request, login, str(e))
    response = render(request, "replay.html", login=login, runs=runs,
                      config=_script_json({"runs": runs}), first=FIRST)  # fmt: skip
    response.headers["Content-Security-Policy"] = REPLAY_PAGE_CSP
    return response


def _not_found(request: Request, login, message: str, status_code: int = 404) -> Response:
    return render(request, "error.html", status_code, login=login, message=message,
                  title="Not found" if status_code == 404 else "Refused")  # fmt: skip


def _script_json(value: object) -> str:
    """JSON safe inside a <script> element (no ``</script>``, no ``<!--``)."""
    return json.dumps(value, separators=(",", ":")).replace("<", "\\u003c")


def plotly_source() -> str:
    """plotly.min.js of the installed ``plotly`` package, for inlining."""
    spec = find_spec("plotly")
    for folder in (spec.submodule_search_locations or []) if spec else []:
        path = Path(folder) / "package_data" / "plotly.min.js"
        if path.is_file():
            return path.read_text(encoding="utf-8")
    raise HcsfError("plotly.min.js is not installed (pip install plotly): the file needs it")


def standalone_html(engine: Engine, protocol: Protocol, run_ids: list[int]) -> str:
    """The replay page of ``run_ids`` (the first, and the one overlaid) as one self-contained
    HTML document; RunNotFound for a run that is not this study's."""
    bundle = replay_bundle(engine, protocol, run_ids)
    modules = [{"name": name, "source": (STATIC / path).read_text(encoding="utf-8"),
                "imports": imports} for name, path, imports in MODULES]  # fmt: skip
    styles = "\n".join((STATIC / p).read_text(encoding="utf-8")
                       for p in ("style.css", "replay/replay.css"))  # fmt: skip
    data = {"runs": bundle, "track": json.loads(rig_geometry())}
    return templates.get_template("replay_file.html").render(
        runs=bundle,
        styles=styles,
        plotly=plotly_source().replace("</script", "<\\/script"),
        data=_script_json(data),
        modules=_script_json(modules),
    )
