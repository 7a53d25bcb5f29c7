"""Load a study export folder into validated, tidy frames (`StudyData`).

Every file is optional: a missing file gives an empty frame and a note. A file that is
present must follow docs/data-format.md; bad values raise `ExportError` naming the file,
column and line/row. Extra columns are tolerated. String columns are read with
``keep_default_na=False`` so that no label ever turns into NaN. The groups and session
conditions must be the conditions study.json declares (``hcsf_analysis.conditions``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hcsf_analysis.conditions import (
    Conditions,
    ConditionsError,
    declared_conditions,
    inferred_conditions,
    is_na_like,
)
from hcsf_analysis.export_folder import ExportError, check_export_folder
from hcsf_analysis.labels import MetricLabels
from hcsf_analysis.metric_table import metric_table
from hcsf_analysis.questionnaire import (
    NO_QUESTIONNAIRE,
    check_against,
    declared_items,
    metric_labels,
    unlabelled_note,
)
from hcsf_analysis.schema import CONDITION_COLUMNS, FILES, Column

__all__ = ["ExportError", "StudyData", "empty_frame", "load_export"]


@dataclass
class StudyData:
    """Everything the analysis reads, whatever the source (export folder or database).

    Attributes
    ----------
    study : dict
        Contents of study.json (empty when absent).
    participants, sessions, steps, events, responses, ablation : pandas.DataFrame
        One frame per export file, typed as in ``hcsf_analysis.schema``; empty (with the
        documented columns) when the file was absent.
    conditions : Conditions
        The study's conditions (code, label, filter kind, colour) in protocol order, from
        study.json; inferred from the codes in the data when study.json declares none.
    notes : list of str
        What was missing or inferred while loading, for the report.
    present : set of str
        Names of the files that were found (e.g. ``"events.csv"``).
    """

    study: dict[str, Any]
    participants: pd.DataFrame
    sessions: pd.DataFrame
    steps: pd.DataFrame
    events: pd.DataFrame
    responses: pd.DataFrame
    ablation: pd.DataFrame
    conditions: Conditions
    notes: list[str] = field(default_factory=list)
    present: set[str] = field(default_factory=set)

    def has(self, file: str) -> bool:
        """Whether ``file`` (e.g. ``"steps.parquet"``) was part of the export."""
        return file in self.present

    def group_of(self) -> pd.Series:
        """Participant code → group code."""
        return self.participants.set_index("participant")["group"]

    @property
    def metric_labels(self) -> MetricLabels:
        """The metrics' display names: the labels of study.json's questionnaire, else a
        readable form of each id (``hcsf_analysis.questionnaire.metric_labels``)."""
        return metric_labels(self.study)


_DTYPES = {"str": "str", "int": "int64", "float": "float64", "bool": "bool"}


def empty_frame(file: str) -> pd.DataFrame:
    """An empty frame with the documented columns and dtypes of ``file``."""
    cols = FILES[file]
    return pd.DataFrame({c.name: pd.Series(dtype=_nullable_dtype(c)) for c in cols})


def _nullable_dtype(col: Column, *, absent: bool = False) -> str:
    """The dtype of ``col``: one that holds missing values where it may be empty, or is
    ``absent`` from the file (an optional column left out reads as empty)."""
    if col.kind == "int" and (col.nullable or absent):
        return "Int64"
    if col.kind == "bool" and (col.nullable or absent):
        return "boolean"
    return _DTYPES[col.kind]


def _where(file: str, index: int) -> str:
    """Human position of data row ``index``: a line number for CSV (header = line 1)."""
    return f"line {index + 2}" if file.endswith(".csv") else f"row {index}"


def _plain(value: Any) -> Any:
    """A numpy scalar as its Python value, so messages read 1 rather than np.int64(1)."""
    return value.item() if isinstance(value, np.generic) else value


def _fail(file: str, col: str, mask: np.ndarray, values: pd.Series, problem: str) -> None:
    idx = int(np.flatnonzero(mask)[0])
    count = int(mask.sum())
    more = f" ({count - 1} more such rows)" if count > 1 else ""
    got = _plain(values.iloc[idx])
    raise ExportError(f"{file}: column '{col}', {_where(file, idx)}: {problem} (got {got!r}){more}")


def _is_blank(values: pd.Series) -> np.ndarray:
    if values.dtype.kind in "biufc":
        return values.isna().to_numpy()
    text = values.astype("str")
    return (values.isna() | (text.str.strip() == "")).to_numpy()


def _coerce_categorical(values: pd.Series, col: Column, file: str) -> pd.Series:
    """Check a dictionary-encoded string column through its categories (fast on big files)."""
    cats = pd.Series(values.cat.categories.astype("str")).str.strip()
    codes = values.cat.codes.to_numpy()
    blank = codes < 0
    if len(cats):  # a column of nulls only has no categories
        blank |= cats.to_numpy()[np.maximum(codes, 0)] == ""
    if blank.any() and not col.nullable:
        _fail(file, col.name, blank, values, "empty value")
    if col.choices:
        bad_cat = ~cats.isin(col.choices).to_numpy()
        bad = bad_cat[np.maximum(codes, 0)] & ~blank
        if bad.any():
            _fail(file, col.name, bad, values, f"not one of {list(col.choices)}")
    names = cats.to_numpy()
    if (codes < 0).any():  # nulls read as "", as an empty cell does
        if "" not in set(names):
            names = np.append(names, "")
        codes = np.where(codes < 0, int(np.flatnonzero(names == "")[0]), codes)
    return pd.Series(pd.Categorical.from_codes(codes, categories=names), name=col.name)


def _coerce_bool(values: pd.Series, col: Column, file: str, blank: np.ndarray) -> pd.Series:
    """A boolean column: numpy bool as is; a nullable one as pandas' "boolean" (NA if empty)."""
    if values.dtype == bool:
        return values.astype("boolean") if col.nullable else values
    if isinstance(values.dtype, pd.BooleanDtype) and col.nullable:
        return values
    if values.dtype == object and col.nullable:
        try:  # Parquet booleans with nulls arrive as True/False/None objects
            return pd.Series(pd.array(values.to_numpy(), dtype="boolean"), name=col.name)
        except (TypeError, ValueError):
            pass  # text such as "true": parsed below
    text = values.astype("str").str.strip().str.lower()
    mapping = {"true": True, "false": False, "1": True, "0": False}
    bad = ~text.isin(list(mapping)).to_numpy() & ~blank
    if bad.any():
        _fail(file, col.name, bad, values, "not a boolean (true/false)")
    out = text.map(mapping)
    return out.astype("boolean") if col.nullable else out.astype(bool)


def _coerce(values: pd.Series, col: Column, file: str) -> pd.Series:
    """Convert one column to its documented type and check its range or allowed values."""
    values = values.reset_index(drop=True)
    if col.kind == "str" and isinstance(values.dtype, pd.CategoricalDtype):
        return _coerce_categorical(values, col, file)
    blank = _is_blank(values)
    if blank.any() and not col.nullable:
        _fail(file, col.name, blank, values, "empty value")
    if col.kind == "str":
        out = values.astype("str").str.strip()
        out[blank] = ""
        if col.choices:
            bad = ~out.isin(col.choices).to_numpy() & ~blank
            if bad.any():
                _fail(file, col.name, bad, values, f"not one of {list(col.choices)}")
        return out
    if col.kind == "bool":
        return _coerce_bool(values, col, file, blank)
    if values.dtype == "float64":
        numbers = values
    elif values.dtype.kind in "biuf":
        numbers = values.astype("float64")
    else:
        numbers = pd.to_numeric(
            values.astype("str").str.strip().replace("", np.nan), errors="coerce"
        )
    bad = numbers.isna().to_numpy() & ~blank
    if bad.any():
        _fail(file, col.name, bad, values, f"not a number ({col.kind})")
    valid = ~numbers.isna().to_numpy()
    if not col.nullable and (~valid).any():
        _fail(file, col.name, ~valid, values, "missing value")
    arr = numbers.to_numpy(dtype="float64")
    if col.kind == "int":
        frac = valid & (np.floor(np.where(valid, arr, 0.0)) != np.where(valid, arr, 0.0))
        if frac.any():
            _fail(file, col.name, frac, values, "not an integer")
    with np.errstate(invalid="ignore"):
        if col.lo is not None and (low := valid & (arr < col.lo)).any():
            _fail(file, col.name, low, values, f"below the minimum {col.lo:g}")
        if col.hi is not None and (high := valid & (arr > col.hi)).any():
            _fail(file, col.name, high, values, f"above the maximum {col.hi:g}")
    if col.kind == "int":
        if values.dtype.kind in "iu" and not col.nullable:
            return values.astype("int64")
        return numbers.astype("Int64" if col.nullable else "int64")
    return numbers


def _validate(raw: pd.DataFrame, file: str) -> pd.DataFrame:
    """Type-check every documented column of ``raw``; keep extra columns untouched."""
    spec = FILES[file]
    missing = [c.name for c in spec if c.required and c.name not in raw.columns]
    if missing:
        raise ExportError(f"{file}: missing required column(s) {missing}")
    # Column-by-column assignment: cheap on the split blocks of a Parquet read, and it
    # never builds a second consolidated copy of millions of rows.
    out = raw.reset_index(drop=True)
    for col in spec:
        if col.name in out.columns:
            out[col.name] = _coerce(out[col.name], col, file)
        elif col.kind == "str":  # an absent text column reads as empty, as an empty cell does
            out[col.name] = pd.Series("", index=out.index, dtype="str")
        else:
            missing = pd.Series(np.nan, index=out.index)
            out[col.name] = missing.astype(_nullable_dtype(col, absent=True))
    return out


def _check_condition_codes(frame: pd.DataFrame, file: str, conditions: Conditions | None) -> None:
    """The file's condition column holds only the study's condition codes (any code that does
    not read as missing, when study.json declares no conditions)."""
    name = CONDITION_COLUMNS.get(file)
    if name is None or frame.empty:
        return
    values = frame[name]
    if conditions is None:
        bad = values.map(is_na_like).to_numpy(dtype=bool)
        if bad.any():
            _fail(file, name, bad, values, "reads as missing in pandas, not a condition code")
        return
    bad = ~values.isin(conditions.codes).to_numpy()
    if bad.any():
        labels = {c.label: c.code for c in conditions.items if c.label != c.code}
        got = values[bad].iloc[0]
        hint = (
            f"; {got!r} is the label of condition {labels[got]!r}, the files hold codes"
            if got in labels
            else ""
        )
        _fail(
            file,
            name,
            bad,
            values,
            f"not one of the study's conditions {list(conditions.codes)} (study.json){hint}",
        )


def _study_conditions(study: dict[str, Any]) -> Conditions | None:
    try:
        return declared_conditions(study)
    except ConditionsError as exc:
        raise ExportError(f"study.json: {exc}") from None


def _read_csv(path: Path) -> pd.DataFrame:
    try:
        frame = pd.read_csv(
            path, dtype=str, keep_default_na=False, na_filter=False, encoding="utf-8-sig"
        )
    except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as exc:
        raise ExportError(f"{path.name}: cannot be read as UTF-8 CSV: {exc}") from exc
    frame.columns = [str(c).strip() for c in frame.columns]  # spreadsheets pad headers
    return frame


def _read_steps(path: Path) -> pd.DataFrame:
    """Read only the documented columns of steps.parquet (it can hold millions of rows)."""
    try:
        names = set(pq.read_schema(path).names)
        wanted = [c.name for c in FILES["steps.parquet"] if c.name in names]
        text = [c for c in ("participant", "fault") if c in names]  # few distinct values
        table = pq.read_table(path, columns=wanted, read_dictionary=text)
    except Exception as exc:  # pyarrow raises several unrelated types for a corrupt file
        raise ExportError(f"steps.parquet: cannot be read as Parquet: {exc}") from exc
    nullable_bools = {}
    for col in FILES["steps.parquet"]:
        if col.kind == "bool" and col.nullable and col.name in names:
            i = table.schema.get_field_index(col.name)
            if pa.types.is_boolean(table.schema.field(i).type):
                nullable_bools[i] = (col.name, _boolean_array(table.column(i)))
                table = table.remove_column(i)
    frame = table.to_pandas(split_blocks=True, self_destruct=True)
    for i, (name, values) in sorted(nullable_bools.items()):
        frame.insert(i, name, values)
    return frame


def _boolean_array(column: pa.ChunkedArray) -> pd.arrays.BooleanArray:
    """A Parquet boolean column with nulls as pandas' nullable booleans, without Python objects."""
    values = pc.fill_null(column, False).to_numpy(zero_copy_only=False)
    return pd.arrays.BooleanArray(values, pc.is_null(column).to_numpy(zero_copy_only=False))


def _read_study(path: Path, notes: list[str]) -> dict[str, Any]:
    if not path.exists():
        notes.append("study.json is missing: no study name or protocol in the report.")
        return {}
    try:
        study = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ExportError(f"study.json: not valid JSON: {exc}") from exc
    if not isinstance(study, dict):
        raise ExportError("study.json: the top level must be an object")
    return study


def _load_file(
    folder: Path, file: str, conditions: Conditions | None, notes: list[str]
) -> pd.DataFrame:
    path = folder / file
    if not path.exists():
        notes.append(f"{file} is missing: the analyses that need it are skipped.")
        return empty_frame(file)
    raw = _read_steps(path) if file.endswith(".parquet") else _read_csv(path)
    frame = _validate(raw, file)
    _check_condition_codes(frame, file, conditions)
    return frame


def _check_unique(frame: pd.DataFrame, keys: list[str], file: str) -> None:
    dup = frame.duplicated(keys).to_numpy()
    if dup.any():
        idx = int(np.flatnonzero(dup)[0])
        row = frame.iloc[idx]
        what = ", ".join(f"{k}={_plain(row[k])!r}" for k in keys)
        raise ExportError(f"{file}: {_where(file, idx)}: duplicate {what}")


def _check_known(frame: pd.DataFrame, keys: list[str], known: pd.DataFrame, file: str, ref: str):
    """Every key combination of ``frame`` must appear in ``known`` (the referenced file)."""
    if frame.empty:
        return
    uniq = frame[keys].drop_duplicates()  # keeps each key's first row label
    for k in keys:
        if isinstance(uniq[k].dtype, pd.CategoricalDtype):
            uniq[k] = uniq[k].astype("str")
    merged = uniq.reset_index().merge(
        known[keys].drop_duplicates(), on=keys, how="left", indicator=True
    )
    bad_keys = merged[merged["_merge"] == "left_only"]
    if not bad_keys.empty:
        idx = int(bad_keys["index"].min())
        what = ", ".join(f"{k} {_plain(frame[k].iloc[idx])!r}" for k in keys)
        raise ExportError(f"{file}: {_where(file, idx)}: {what} is not in {ref}")


_ANSWER = ["participant", "session", "metric", "polarity"]


def _checked_responses(responses: pd.DataFrame, notes: list[str]) -> pd.DataFrame:
    """Refuse conflicting answers; collapse identical repeats with a note.

    A score takes one rating per (participant, session, metric, polarity): two different
    ratings there are an error naming the rows (averaging them would invent an answer),
    the same rating twice is kept once. An item id must keep one metric and polarity.
    """
    if responses.empty:
        return responses
    named = responses[responses["item"] != ""]
    meanings = named.groupby("item")[["metric", "polarity"]].nunique()
    odd = meanings[(meanings > 1).any(axis=1)]
    if len(odd):
        item = odd.index[0]
        pairs = named.loc[named["item"] == item, ["metric", "polarity"]].drop_duplicates()
        listed = ", ".join(f"{m}/{pol}" for m, pol in pairs.itertuples(index=False))
        raise ExportError(
            f"responses.csv: item {item!r} is recorded under several metrics or polarities "
            f"({listed}); an item has one of each (questionnaire.toml)"
        )
    repeated = responses[responses.duplicated(_ANSWER, keep=False)]
    if repeated.empty:
        return responses
    ratings = repeated.groupby(_ANSWER, sort=False)["rating"].nunique()
    conflicts = ratings[ratings > 1]
    if len(conflicts):
        key = conflicts.index[0]
        rows = repeated[(repeated[_ANSWER] == pd.Series(key, index=_ANSWER)).all(axis=1)]
        lines = ", ".join(str(i + 2) for i in rows.index)
        values = ", ".join(str(int(r)) for r in rows["rating"])
        more = f" ({len(conflicts) - 1} more such answers)" if len(conflicts) > 1 else ""
        raise ExportError(
            f"responses.csv: lines {lines}: participant {key[0]!r} session {key[1]} answered "
            f"the {key[3]} {key[2]} statement {len(rows)} times with different ratings "
            f"({values}); keep the one that counts{more}"
        )
    collapsed = responses.duplicated(_ANSWER, keep="first")
    notes.append(
        f"responses.csv: {int(collapsed.sum())} repeated answer(s) with the same rating as "
        "an earlier row (same participant, session, metric and polarity) were counted once."
    )
    return responses[~collapsed].reset_index(drop=True)


def _check_items(data: StudyData, notes: list[str]) -> None:
    """Every answered item against study.json's questionnaire (metric and polarity), or a
    note where study.json declares none (``hcsf_analysis.questionnaire``); and a note for
    the answered metrics whose label the questionnaire does not give."""
    items = declared_items(data.study)
    unlabelled = unlabelled_note(data.metric_labels, data.responses["metric"].astype(str))
    if items is None:
        if not data.responses.empty:
            notes.append(NO_QUESTIONNAIRE)
    else:
        check_against(data.responses, items)
    if unlabelled is not None:
        notes.append(unlabelled)


def _infer_participants(
    sessions: pd.DataFrame, conditions: Conditions, notes: list[str]
) -> pd.DataFrame:
    """Without participants.csv, a participant's group is the condition they drove other than
    the no-filter ones (kind ``none``), or their one no-filter condition."""
    no_filter = conditions.no_filter_codes()
    rows = []
    for code, conds in sessions.groupby("participant", sort=True)["condition"]:
        driven = set(conds)
        candidates = sorted(driven - no_filter) or sorted(driven)
        if len(candidates) > 1:
            why = "" if conditions.declared else " (study.json declares no conditions)"
            raise ExportError(
                f"sessions.csv: participant {code!r} drove with several filters {candidates}; "
                f"cannot infer the group without participants.csv{why}"
            )
        rows.append({"participant": code, "group": candidates[0]})
    notes.append(
        "participants.csv is missing: groups inferred from sessions.csv conditions; no skill table."
    )
    out = empty_frame("participants.csv")
    inferred = pd.DataFrame(rows, columns=["participant", "group"])
    return pd.concat([out.drop(columns=["participant", "group"]), inferred], axis=0)[
        out.columns
    ].reset_index(drop=True)


def _conditions_from_data(frames: dict[str, pd.DataFrame], notes: list[str]) -> Conditions:
    """The codes found in participants.csv and sessions.csv, for an export without conditions."""
    codes = [*frames["participants.csv"]["group"], *frames["sessions.csv"]["condition"]]
    if codes:
        notes.append(
            "study.json declares no conditions (protocol.conditions): the groups are the codes "
            "found in the data, labelled by their codes, and the hypotheses (which need each "
            "condition's filter kind) are not testable."
        )
    return inferred_conditions(codes)


def _check_links(data: StudyData) -> None:
    """Cross-file consistency: unique keys and no rows for unknown participants or sessions."""
    _check_unique(data.participants, ["participant"], "participants.csv")
    _check_unique(data.sessions, ["participant", "session"], "sessions.csv")
    people = data.participants[["participant"]]
    known_people = not data.participants.empty
    if known_people:
        _check_known(data.sessions, ["participant"], people, "sessions.csv", "participants.csv")
    for file, frame in (
        ("events.csv", data.events),
        ("responses.csv", data.responses),
        ("steps.parquet", data.steps),
    ):
        if not data.sessions.empty:
            _check_known(frame, ["participant", "session"], data.sessions, file, "sessions.csv")
        elif known_people:
            _check_known(frame, ["participant"], people, file, "participants.csv")


def _note_condition_mismatches(data: StudyData, notes: list[str]) -> None:
    """Note sessions driven with a filter other than the participant's group (the analysis
    compares groups, as assigned)."""
    if data.sessions.empty or not data.conditions.declared:
        return
    merged = data.sessions.merge(data.participants[["participant", "group"]], on="participant")
    no_filter = list(data.conditions.no_filter_codes())
    odd = merged[~merged["condition"].isin(no_filter) & (merged["condition"] != merged["group"])]
    if len(odd):
        listed = ", ".join(
            f"{p} s{s} ran {c} (group {g})"
            for p, s, c, g in odd[["participant", "session", "condition", "group"]].itertuples(
                index=False
            )
        )
        notes.append(f"Sessions whose filter differs from the participant's group: {listed}.")


def _tidy_steps(steps: pd.DataFrame) -> pd.DataFrame:
    """Sort by participant, session, step (unless already so); reject repeated ticks; store
    participant codes as a categorical."""
    if not isinstance(steps["participant"].dtype, pd.CategoricalDtype):
        steps["participant"] = steps["participant"].astype("category")
    steps["participant"] = steps["participant"].cat.reorder_categories(
        sorted(steps["participant"].cat.categories)
    )
    if not _is_sorted(steps):
        steps = steps.sort_values(["participant", "session", "step"], kind="stable")
        steps = steps.reset_index(drop=True)
    dup = np.zeros(len(steps), dtype=bool)
    if len(steps) > 1:
        p = steps["participant"].cat.codes.to_numpy()
        s, k = steps["session"].to_numpy(), steps["step"].to_numpy()
        dup[1:] = (p[1:] == p[:-1]) & (s[1:] == s[:-1]) & (k[1:] == k[:-1])
    if dup.any():
        idx = int(np.flatnonzero(dup)[0])
        raise ExportError(
            f"steps.parquet: participant {steps['participant'].iloc[idx]!r} session "
            f"{steps['session'].iloc[idx]} repeats step {steps['step'].iloc[idx]}"
        )
    return steps


def _is_sorted(steps: pd.DataFrame) -> bool:
    """Whether (participant code, session, step) never decreases from one row to the next."""
    if len(steps) < 2:
        return True
    p = steps["participant"].cat.codes.to_numpy()
    s = steps["session"].to_numpy()
    k = steps["step"].to_numpy()
    dp, ds, dk = np.diff(p), np.diff(s), np.diff(k)
    return bool(np.all((dp > 0) | ((dp == 0) & ((ds > 0) | ((ds == 0) & (dk >= 0))))))


def load_export(path: str | Path) -> StudyData:
    """Load and validate an export folder.

    Parameters
    ----------
    path : str or Path
        Folder written by ``hcsf export`` (or built by hand to docs/data-format.md).

    Returns
    -------
    StudyData
        Typed frames; ``notes`` lists every missing file and inference made.

    Raises
    ------
    ExportError
        The folder does not exist or is an unfinished export, study.json's conditions are
        malformed, or a file has a bad type, range, unknown label or condition, duplicate key
        or a row for an unknown participant/session.

    Examples
    --------
    >>> data = load_export("export/")            # doctest: +SKIP
    >>> data.participants.groupby("group").size()  # doctest: +SKIP
    """
    folder = Path(path)
    check_export_folder(folder)
    notes: list[str] = []
    study = _read_study(folder / "study.json", notes)
    metric_table(study)  # a malformed metric table is refused here, naming the metric
    declared = _study_conditions(study)
    frames = {
        name: _load_file(folder, name, declared, notes) for name in FILES if name != "ablation.csv"
    }
    conditions = declared or _conditions_from_data(frames, notes)
    ablation_path = folder / "ablation.csv"
    ablation = (
        _validate(_read_csv(ablation_path), "ablation.csv")
        if ablation_path.exists()
        else empty_frame("ablation.csv")
    )
    data = StudyData(
        study=study,
        participants=frames["participants.csv"],
        sessions=frames["sessions.csv"],
        steps=frames["steps.parquet"],
        events=frames["events.csv"],
        responses=frames["responses.csv"],
        ablation=ablation,
        conditions=conditions,
        notes=notes,
        present={name for name in (*FILES, "study.json") if (folder / name).exists()},
    )
    if data.participants.empty and not data.sessions.empty:
        data.participants = _infer_participants(data.sessions, conditions, notes)
    _check_links(data)
    _check_items(data, notes)
    data.responses = _checked_responses(data.responses, notes)
    _note_condition_mismatches(data, notes)
    data.steps = _tidy_steps(data.steps)
    return data
