"""Where a report's numbers come from: which export, which software, which options, when.

`provenance` is written at the top of stats.json and shown in index.html, so a figure or
a p-value found later can be traced to the exact files and settings that produced it.
"""

from __future__ import annotations

import hashlib
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hcsf_analysis import __version__

__all__ = ["export_hash", "provenance"]

_CHUNK = 1 << 20


def export_hash(folder: Path) -> str:
    """SHA-256 over the export's files (name and content, in name order), as ``sha256:…``.

    Only the folder's own files count (not sub-folders), which is what ``hcsf export``
    writes; the same files give the same hash wherever the folder lies.
    """
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.iterdir() if p.is_file()):
        digest.update(path.name.encode("utf-8") + b"\0")
        with path.open("rb") as fh:
            while chunk := fh.read(_CHUNK):
                digest.update(chunk)
        digest.update(b"\0")
    return f"sha256:{digest.hexdigest()}"


def provenance(
    export: Path | None,
    source: str | None,
    study: dict[str, Any],
    options: dict[str, Any],
    exclusions: list[dict[str, Any]],
    software: dict[str, str] | None = None,
) -> dict[str, Any]:
    """The provenance record of one report.

    Parameters
    ----------
    export : Path or None
        The export folder that was analysed (None for data built in memory).
    source : str or None
        How the export came about when it is not the user's folder (``"study database"``).
    study : dict
        study.json: its study id, export time and exporting software are copied.
    options : dict
        The analysis options (sums of squares, significance level, sessions, …).
    exclusions : list of dict
        `hcsf_analysis.exclusions` records: what was left out and why.
    software : dict, optional
        Versions of the programs that ran the analysis besides this package (the CLI
        adds ``hcsf``).
    """
    return {
        "export": str(export.resolve()) if export is not None else None,
        "export_hash": export_hash(export) if export is not None else None,
        "source": source or "export folder",
        "study": study.get("study"),
        "title": study.get("title"),
        "exported_at": study.get("exported_at"),
        "export_software": study.get("software"),
        "analysed_with": {"hcsf_analysis": __version__, **(software or {})},
        "analysed_at": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "options": options,
        "exclusions": exclusions,
    }
