"""Schemathesis over the API's own OpenAPI schema, against a real uvicorn server holding a
real study: thousands of generated requests (valid and not), none of them a 5xx, every
response as the schema says."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from hcsf.store.db import read_only
from hcsf.store.session_models import QuestionnaireResponse
from tests.web.conftest import TIMEOUT_S, csrf_of, log_in
from tests.web.test_tablet import _items, drive, registered, tablet_link

ARTIFACTS = Path(__file__).resolve().parents[2] / "out" / "web" / "schemathesis"
CHECKS = ",".join([
    "not_a_server_error",
    "status_code_conformance",
    "content_type_conformance",
    "response_schema_conformance",
    "response_headers_conformance",
])  # fmt: skip
"""Every check that a response can fail on its own. Left out: positive_data_acceptance
(a well-formed answer to an item the protocol does not ask is rightly refused) and the
stateful ones that expect a POST to create what a GET then reads."""


@pytest.mark.slow
def test_schemathesis_finds_no_server_error_and_no_response_off_the_schema(server, tmp_path):
    with httpx.Client(base_url=server.url, timeout=TIMEOUT_S) as client:
        log_in(client)
        registered(client, "P001")
        registered(client, "P002")
        drive(server, "P001", 1)
        token = tablet_link(client, "P001", 1).removeprefix("/t/")
        csrf = csrf_of(client)
        cookie = client.cookies["hcsf_login"]
    command = [
        str(Path(sys.executable).with_name("schemathesis")),
        "run",
        f"{server.url}/api/v1/openapi.json",
        "--checks", CHECKS,
        "--max-examples", "40",
        "--seed", "14",
        "--phases", "examples,coverage,fuzzing",
        "-H", f"Authorization: Bearer {token}",
        "-H", f"Cookie: hcsf_login={cookie}",
        "-H", f"X-CSRF-Token: {csrf}",
        "--report", "junit",
        "--report-dir", str(tmp_path),
    ]  # fmt: skip
    assert Path(command[0]).exists(), "schemathesis is a dev dependency: pip install -e '.[dev]'"
    done = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / "output.txt").write_text(done.stdout + done.stderr, encoding="utf-8")
    for report in tmp_path.glob("*.xml"):
        shutil.copy(report, ARTIFACTS / report.name)
    assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-2000:]
    with read_only(server.engine) as s:  # whatever it stored is P001's session 1, on the scale
        rows = s.query(QuestionnaireResponse).all()
    assert all(r.session == 1 and r.item_id in _items(1) and 1 <= r.rating <= 5 for r in rows)
