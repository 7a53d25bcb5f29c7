"""The report folder: built beside its target and swapped in whole.

A report is written into a hidden staging folder next to ``--out`` and renamed into place
only when it is complete, so a rerun never leaves an earlier run's files beside the new
ones and a failed run leaves the earlier report as it was. An existing ``--out`` is
replaced only when it is an earlier report (it holds `MARKER`, or the stats.json and
index.html of a report written before the marker existed) or an empty folder; anything
else is refused, as is an ``--out`` that is the export folder, lies inside it or holds it.
"""

from __future__ import annotations

import os
import shutil
import uuid
from pathlib import Path

__all__ = ["MARKER", "ReportFolderError", "check_target", "discard", "staging", "swap_in"]

MARKER = ".hcsf-report"
"""A file in every report folder: what lets a later run replace the folder."""


class ReportFolderError(ValueError):
    """``--out`` cannot take a report: the message names the folder and why."""


def _is_report(folder: Path) -> bool:
    if (folder / MARKER).is_file():
        return True
    return (folder / "stats.json").is_file() and (folder / "index.html").is_file()


def _within(inner: Path, outer: Path) -> bool:
    return inner == outer or outer in inner.parents


def check_target(out: Path, export: Path | None) -> None:
    """Refuse an ``out`` that cannot be replaced by a report (see the module docstring)."""
    target = out.resolve()
    if export is not None:
        source = export.resolve()
        if _within(target, source):
            raise ReportFolderError(
                f"{out}: the report folder may not be the export folder or lie inside it "
                f"({export}); choose a folder outside the export"
            )
        if _within(source, target):
            raise ReportFolderError(
                f"{out}: the report folder holds the export {export}; replacing it would "
                "delete the export; choose another folder"
            )
    if not out.exists() and not out.is_symlink():
        return
    if out.is_symlink() or not out.is_dir():
        raise ReportFolderError(f"{out}: exists and is not a folder; choose another --out")
    if any(out.iterdir()) and not _is_report(out):
        raise ReportFolderError(
            f"{out}: a folder that is not an earlier report (no {MARKER}) and not empty; "
            "it is left as it is; choose an empty or new folder"
        )


def staging(out: Path) -> Path:
    """A new hidden folder beside ``out`` (same file system, so the swap is a rename)."""
    parent = out.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    stage = parent / f".{out.name}.{uuid.uuid4().hex[:12]}.partial"
    stage.mkdir()  # the user's umask, as a folder made by hand (mkdtemp would give 0700)
    return stage


def swap_in(stage: Path, out: Path) -> None:
    """Put the finished ``stage`` at ``out``; an earlier report there is removed after."""
    (stage / MARKER).write_text(
        "Written by hcsf analyze; a rerun into this folder replaces it whole.\n",
        encoding="utf-8",
    )
    old: Path | None = None
    if out.exists():
        old = out.absolute().parent / f".{out.name}.{uuid.uuid4().hex[:12]}.old"
        os.rename(out, old)
    try:
        os.rename(stage, out)
    except OSError:
        if old is not None:
            os.rename(old, out)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def discard(stage: Path) -> None:
    """Remove an unfinished staging folder (a run that failed)."""
    shutil.rmtree(stage, ignore_errors=True)
