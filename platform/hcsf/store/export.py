"""Write a study to an export folder (docs/data-format.md), the contract with the analysis.

The folder is built beside its destination, as ``.NAME.partial`` holding a locked
INCOMPLETE_MARKER file, and renamed into place at the end, so a crash never leaves a
half-written export where a finished one is expected. The lock dies with its process:
the next export, of any name, in the same folder removes what a killed one left behind
and leaves one that is still running alone. Every file is written, with its header, even
when it has no rows yet.
"""

from __future__ import annotations

import csv
import fcntl
import json
import os
import platform
import shutil
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from sqlalchemy import Engine, select
from sqlalchemy.orm import Session

from hcsf.errors import HcsfError
from hcsf.store import audit, export_columns
from hcsf.store.db import read_only, transaction
from hcsf.store.models import Assignment, Participant, QuestionnaireItem, Study
from hcsf.store.participants import current_arms
from hcsf.store.session_models import Event, QuestionnaireResponse, SessionRun, Step

PARTICIPANT_COLUMNS = ("participant", "group", "skill", "assigned_at")
SESSION_COLUMNS = export_columns.names("sessions.csv")
EVENT_COLUMNS = export_columns.names("events.csv")
RESPONSE_COLUMNS = ("participant", "session", "item", "metric", "polarity", "rating", "answered_at")
_ARROW_TYPES = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string()}
STEP_SCHEMA = pa.schema(
    [(c.name, _ARROW_TYPES[c.type]) for c in export_columns.FILES["steps.parquet"]]
)
"""steps.parquet: the run's keys, then every declared step column (``hcsf.store.step_columns``)."""
STEP_BATCH = 200_000
EXPORT_FILES = (
    "participants.csv", "sessions.csv", "events.csv", "responses.csv", "steps.parquet", "study.json",
)  # fmt: skip
#: In an export's folder from before its first file until after it is renamed into place:
#: a folder holding it is an unfinished export (docs/data-format.md).
INCOMPLETE_MARKER = ".hcsf-export-incomplete"
SOFTWARE = ("numpy", "pandas", "pyarrow", "sqlalchemy", "torch", "scipy")


class ExportError(HcsfError):
    """The export cannot be written where asked."""


@dataclass(frozen=True)
class ExportSummary:
    path: Path
    participants: int
    sessions: int
    steps: int
    events: int
    responses: int
    #: Unfinished exports (``.NAME.partial``) left by killed exports, removed before this one.
    removed: tuple[Path, ...] = ()


def iso(moment: datetime | None) -> str:
    """ISO 8601 in UTC with a Z, or '' for no time (SQLite hands back naive UTC datetimes)."""
    if moment is None:
        return ""
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=UTC)
    return moment.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _software() -> dict[str, str]:
    out = {"hcsf": _version("hcsf-study"), "python": platform.python_version()}
    for name in SOFTWARE:
        out[name] = _version(name)
    return out


def _version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return ""


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[tuple]) -> None:
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(columns)
        writer.writerows(rows)


def _fmt(value: object) -> object:
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return ""
    return value


def export_study(engine: Engine, study_id: str, target: Path, actor: str) -> ExportSummary:
    """Write study `study_id` to folder `target`, which must not exist yet or be empty.

    The data are read from one snapshot that never blocks a session being recorded;
    the export's audit row is written afterwards in its own short transaction. Unfinished
    exports that killed exports left in the same folder are removed first.
    """
    target = Path(target)
    if is_staging_name(target.name):
        raise ExportError(f"{target}: names .NAME.partial are kept for unfinished exports")
    if target.exists() and (not target.is_dir() or any(target.iterdir())):
        raise ExportError(f"{target} already exists and is not an empty folder; choose a new one")
    staging = target.with_name(f".{target.name}.partial")
    with read_only(engine) as session:
        study = session.get(Study, study_id)
        if study is None:
            raise ExportError(f"no study {study_id!r} in the database")
        removed = tuple(remove_abandoned(target.parent))
        lock = _start_staging(staging, target)
        try:
            counts = _write_all(session, study, staging)
            if target.exists():
                target.rmdir()
            staging.rename(target)
            (target / INCOMPLETE_MARKER).unlink()
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
        finally:
            os.close(lock)
    summary = ExportSummary(target, *counts, removed=removed)
    with transaction(engine) as session:
        audit.record(
            session,
            "export",
            actor,
            study_id=study_id,
            path=str(target.resolve()),
            participants=summary.participants,
            sessions=summary.sessions,
            steps=summary.steps,
            events=summary.events,
            responses=summary.responses,
        )
    return summary


def is_staging_name(name: str) -> bool:
    """True for ``.NAME.partial``, the name an export is built under."""
    return name.startswith(".") and name.endswith(".partial") and len(name) > len("..partial")


def _start_staging(staging: Path, target: Path) -> int:
    """Create the staging folder with its marker, locked; returns the lock's file descriptor.

    The marker is locked under a temporary name and then renamed, so that no other export
    ever sees it unlocked.
    """
    try:
        staging.mkdir(parents=True)
    except FileExistsError:
        raise ExportError(
            f"{staging} exists: another `hcsf export` to {target} is running, "
            "or the folder is not an export's (move it away)"
        ) from None
    except OSError as exc:
        raise ExportError(f"cannot create {staging}: {exc.strerror}") from None
    claim = staging / f"{INCOMPLETE_MARKER}.{os.getpid()}"
    lock = os.open(claim, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.write(lock, f"hcsf export to {target.name} in progress, pid {os.getpid()}\n".encode())
        claim.rename(staging / INCOMPLETE_MARKER)
    except BaseException:
        os.close(lock)
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return lock


def remove_abandoned(folder: Path) -> list[Path]:
    """Remove the unfinished exports (``.NAME.partial``) that killed exports left in `folder`.

    One is abandoned when no process holds the lock on its marker (the lock dies with its
    process), or, left by a version before the marker, when it holds only export files.
    An export still running, and any other folder, are left alone. Returns those removed.
    """
    if not folder.is_dir():
        return []
    removed = []
    for entry in sorted(folder.iterdir()):
        staging = is_staging_name(entry.name) and entry.is_dir() and not entry.is_symlink()
        if staging and _remove_if_abandoned(entry):
            removed.append(entry)
    return removed


def _remove_if_abandoned(staging: Path) -> bool:
    """Remove one staging folder if no running export owns it; True if it is gone."""
    marker = staging / INCOMPLETE_MARKER
    try:
        lock = os.open(marker, os.O_RDONLY)
    except FileNotFoundError:
        names = {p.name for p in staging.iterdir()}
        if not names or not names <= set(EXPORT_FILES):
            return False
        shutil.rmtree(staging, ignore_errors=True)
        return not staging.exists()
    except OSError:
        return False
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        if not os.path.samestat(os.fstat(lock), os.stat(marker)):
            return False  # renamed into a finished export while we waited
        shutil.rmtree(staging, ignore_errors=True)
        return not staging.exists()
    except OSError:  # locked by a running export, or the marker went with its folder
        return False
    finally:
        os.close(lock)


def _write_all(session: Session, study: Study, out: Path) -> tuple[int, ...]:
    arms = current_arms(session, study.id)
    people = session.scalars(
        select(Participant).where(Participant.study_id == study.id).order_by(Participant.id)
    ).all()
    codes = {p.id: p.code for p in people}
    assigned_at = dict(
        session.execute(
            select(Assignment.participant_id, Assignment.created_at)
            .where(Assignment.study_id == study.id)
            .order_by(Assignment.sequence)
        ).all()
    )
    participants = [
        (p.code, arms[p.id], p.skill, iso(assigned_at[p.id])) for p in people if p.id in arms
    ]
    _write_csv(out / "participants.csv", PARTICIPANT_COLUMNS, participants)

    runs = session.scalars(
        select(SessionRun).where(SessionRun.study_id == study.id).order_by(SessionRun.id)
    ).all()
    _write_csv(
        out / "sessions.csv",
        SESSION_COLUMNS,
        [
            (
                codes[r.participant_id],
                r.session,
                r.condition,
                r.status,
                iso(r.started_at),
                iso(r.ended_at),
                _fmt(r.duration_s),
            )
            for r in runs
        ],
    )
    run_keys = {r.id: (codes[r.participant_id], r.session) for r in runs}
    events = session.execute(
        select(Event.session_run_id, Event.t, Event.kind, Event.value)
        .where(Event.session_run_id.in_(run_keys))
        .order_by(Event.session_run_id, Event.t, Event.id)
    )
    event_rows = [(*run_keys[rid], t, kind, _fmt(value)) for rid, t, kind, value in events]
    _write_csv(out / "events.csv", EVENT_COLUMNS, event_rows)

    responses = session.execute(
        select(
            QuestionnaireResponse.participant_id,
            QuestionnaireResponse.session,
            QuestionnaireResponse.item_id,
            QuestionnaireItem.metric,
            QuestionnaireItem.polarity,
            QuestionnaireResponse.rating,
            QuestionnaireResponse.answered_at,
        )
        .join(
            QuestionnaireItem,
            (QuestionnaireItem.study_id == QuestionnaireResponse.study_id)
            & (QuestionnaireItem.item_id == QuestionnaireResponse.item_id),
        )
        .where(QuestionnaireResponse.study_id == study.id)
        .order_by(
            QuestionnaireResponse.participant_id,
            QuestionnaireResponse.session,
            QuestionnaireResponse.id,
        )
    )
    response_rows = [(codes[p], s, i, m, pol, r, iso(at)) for p, s, i, m, pol, r, at in responses]
    _write_csv(out / "responses.csv", RESPONSE_COLUMNS, response_rows)

    steps = _write_steps(session, run_keys, out / "steps.parquet")
    meta = {
        "study": study.id,
        "title": study.title,
        "exported_at": iso(datetime.now(UTC)),
        "protocol": study.protocol,
        "software": _software(),
        "unassigned_participants": len(people) - len(participants),
    }
    (out / "study.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return len(participants), len(runs), steps, len(event_rows), len(response_rows)


def _write_steps(session: Session, run_keys: dict[int, tuple[str, int]], path: Path) -> int:
    """Stream steps run by run into one Parquet file, in row groups of at most STEP_BATCH."""
    value_columns = [c for c in STEP_SCHEMA.names if c not in ("participant", "session")]
    total = 0
    with pq.ParquetWriter(path, STEP_SCHEMA, compression="zstd") as writer:
        for run_id, (code, number) in run_keys.items():
            query = (
                select(*(getattr(Step, c) for c in value_columns))
                .where(Step.session_run_id == run_id)
                .order_by(Step.step)
            )
            result = session.execute(query, execution_options={"yield_per": STEP_BATCH})
            for chunk in result.partitions(STEP_BATCH):
                columns = list(zip(*chunk, strict=True))
                n = len(chunk)
                arrays = [pa.array([code] * n, pa.string()), pa.array([number] * n, pa.int64())]
                for name, values in zip(value_columns, columns, strict=True):
                    arrays.append(pa.array(values, STEP_SCHEMA.field(name).type, from_pandas=True))
                writer.write_table(pa.Table.from_arrays(arrays, schema=STEP_SCHEMA))
                total += n
    return total
