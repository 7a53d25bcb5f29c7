"""What makes a folder an export the analysis can read, checked before any file is opened.

Light on purpose (no pandas): `hcsf analyze` runs these checks before it imports the
analysis, so a wrong path is refused in a fraction of a second.
"""

from __future__ import annotations

from pathlib import Path

from hcsf_analysis.schema import FILES

__all__ = ["INCOMPLETE_MARKER", "ExportError", "check_export_folder"]

#: `hcsf export` keeps this file in the folder until the export is finished (docs/data-format.md).
INCOMPLETE_MARKER = ".hcsf-export-incomplete"


class ExportError(ValueError):
    """An export file is malformed; the message names the file, column and line or row."""


def check_export_folder(folder: Path) -> None:
    """Refuse a path that is missing, not a folder, an unfinished export (its `hcsf export`
    was stopped or is still running) or a folder holding none of the export's files."""
    if not folder.exists():
        raise ExportError(f"{folder}: does not exist")
    if not folder.is_dir():
        raise ExportError(f"{folder}: not a folder (an export is a folder of files)")
    name = folder.resolve().name
    if (folder / INCOMPLETE_MARKER).exists() or (
        name.startswith(".") and name.endswith(".partial")
    ):
        raise ExportError(
            f"{folder}: an unfinished export (its `hcsf export` was stopped before it finished, "
            "or is still running); export the study again"
        )
    if not any((folder / name).exists() for name in (*FILES, "study.json")):
        raise ExportError(
            f"{folder}: an empty export: none of study.json, {', '.join(FILES)} is there; "
            "nothing to analyse"
        )
