"""Load and validate the study protocol (study_protocol/*.toml) into typed objects.

The default protocol, the paper's study, is the top-level study_protocol/ of the source tree
(in the wheel: the package ``hcsf.study_protocol``); a lab's own protocol is a copy of that
folder, named by ``--protocol`` / HCSF_PROTOCOL_DIR.
No folder is ever picked up from the working directory: once a study exists, the copy pinned
to it in the database is the one in use (docs/protocol-format.md, "Which protocol is in use").

The protocol is data: a lab changes durations, conditions or questionnaire items
by editing TOML, never code. Anything malformed or inconsistent is refused at
load with a `ProtocolError` naming the file, the key and the problem.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import string
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_validator,
)

from hcsf.errors import HcsfError

NA_LIKE = {"", "none", "na", "n/a", "nan", "null", "nil", "<na>", "-nan"}
"""Strings that pandas reads as missing by default: never allowed as codes."""

ASSIGNED = "assigned"
PROTOCOL_FILES = ("protocol.toml", "questionnaire.toml", "skill_scale.toml")
PACKAGED = "packaged"
"""The source of the protocol shipped in the package (else a source is a folder's full path)."""

FILTER_KINDS = ("hcsf", "lrsf", "none")
"""The filter kinds a condition can run (``conditions.filter``)."""

LIKERT_UNIT = "points"
"""The unit of every questionnaire metric's score and margin (Likert points)."""

TRAJECTORY_METRICS: dict[str, tuple[str, float, tuple[str, ...]]] = {
    "failures_per_min": ("1/min", 0.1, FILTER_KINDS),
    "out_of_track_per_min": ("1/min", 0.1, FILTER_KINDS),
    "collisions_per_min_near_opponent": ("1/min", 0.5, FILTER_KINDS),
    "final_lap_time": ("s", 2.0, FILTER_KINDS),
    "im_mean": ("action", 0.05, ("hcsf", "lrsf")),
    "intervention_frequency": ("fraction", 0.05, ("hcsf", "lrsf")),
    "id_mean": ("action^2", 0.001, FILTER_KINDS),
    "id_mean_intervened": ("action^2", 0.005, ("hcsf", "lrsf")),
    "jerk_mean": ("m/s^3", 0.5, FILTER_KINDS),
    "jerk_mean_intervened": ("m/s^3", 0.5, ("hcsf", "lrsf")),
}
"""The trajectory metrics the analysis tests: id → (unit, default equivalence margin, the
filter kinds of the conditions it exists under). docs/protocol-format.md, "[analysis]"."""

LIKERT_MARGIN = 0.5
"""The default equivalence margin of a questionnaire metric: half a Likert point."""


class ProtocolError(HcsfError):
    """The study protocol is malformed or inconsistent."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Code = Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$", max_length=40)]


class StudyInfo(_Strict):
    id: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", max_length=64)]
    title: str = ""
    control_rate_hz: Annotated[float, Field(gt=0, le=1000)]
    allocation_seed: Annotated[int, Field(ge=0)] = 0


class AssignmentSpec(_Strict):
    method: Literal["minimization", "permuted_block"] = "minimization"
    covariate: Literal["skill"] = "skill"
    p_best: Annotated[float, Field(gt=1 / 3, le=1.0)] = 0.8
    size_cap: Annotated[int, Field(ge=1)] = 2
    mean_skill_cap: Annotated[float, Field(gt=0)] = 0.10
    cap_after: Annotated[int, Field(ge=0)] = 8
    block_size: Annotated[int, Field(ge=1)] = 6


class Condition(_Strict):
    code: Code
    label: Annotated[str, Field(min_length=1)]
    filter: Literal["hcsf", "lrsf", "none"]
    gamma: Annotated[float, Field(ge=0, le=1)] | None = None
    candidates: Annotated[int, Field(ge=2)] | None = None
    threshold: float | None = None

    @model_validator(mode="after")
    def _parameters_fit_filter(self) -> Condition:
        if self.code.lower() in NA_LIKE or self.label.strip().lower() in {"", "nan", "null"}:
            raise ValueError(f"code {self.code!r} reads as missing in pandas; choose another")
        if self.filter == "hcsf" and (self.gamma is None or self.candidates is None):
            raise ValueError("an hcsf condition needs gamma and candidates")
        if self.filter != "hcsf" and (self.gamma is not None or self.candidates is not None):
            raise ValueError(f"gamma and candidates apply to hcsf only, not {self.filter}")
        if self.filter != "lrsf" and self.threshold is not None:
            raise ValueError(f"threshold applies to lrsf only, not {self.filter}")
        return self


BRIEFING_FIELDS = ("duration",)
"""What a briefing may name in braces: ``{duration}``, the session's length in words."""


def duration_words(seconds: float) -> str:
    """A session's length as a participant reads it: "5 minutes", "15 seconds", "1 minute 30 seconds"."""
    whole = max(round(seconds), 1)
    minutes, rest = divmod(whole, 60)

    def unit(n: int, word: str) -> str:
        return f"{n} {word}" if n == 1 else f"{n} {word}s"

    parts = ([unit(minutes, "minute")] if minutes else []) + (
        [unit(rest, "second")] if rest else []
    )
    return " ".join(parts)


class Session(_Strict):
    number: Annotated[int, Field(ge=1)]
    duration_min: Annotated[float, Field(gt=0)]
    condition: str
    briefing: str = ""
    questionnaire: list[str] = []

    @field_validator("briefing")
    @classmethod
    def _briefing_fields_known(cls, briefing: str) -> str:
        try:
            named = [f for _, f, _, _ in string.Formatter().parse(briefing) if f is not None]
        except ValueError as e:
            raise ValueError(f"{e} (write a literal brace as {{{{ or }}}})") from None
        unknown = [f for f in named if f not in BRIEFING_FIELDS]
        if unknown:
            raise ValueError(
                f"unknown placeholder {{{unknown[0]}}}; only {{duration}} is filled in"
            )
        return briefing

    @property
    def duration_s(self) -> float:
        return self.duration_min * 60.0

    def briefing_for(self, minutes_scale: float = 1.0) -> str:
        """The briefing with ``{duration}`` filled in: the length this session really runs."""
        return self.briefing.format(duration=duration_words(self.duration_s * minutes_scale))


class Metric(_Strict):
    id: Code
    label: str
    group: Code


class Item(_Strict):
    id: Code
    metric: Code
    polarity: Literal["affirmative", "negated"]
    text: Annotated[str, Field(min_length=1)]


class Scale(_Strict):
    points: Literal[5] = 5
    labels: list[str]

    @model_validator(mode="after")
    def _one_label_per_point(self) -> Scale:
        if len(self.labels) != self.points:
            raise ValueError(
                f"{self.points} points need {self.points} labels, got {len(self.labels)}"
            )
        return self


class Questionnaire(_Strict):
    scale: Scale
    metrics: list[Metric]
    items: list[Item]

    @model_validator(mode="after")
    def _consistent(self) -> Questionnaire:
        _no_duplicates("metrics", [m.id for m in self.metrics])
        _no_duplicates("items", [i.id for i in self.items])
        known = {m.id for m in self.metrics}
        for k, item in enumerate(self.items):
            if item.metric not in known:
                raise ValueError(f"items[{k}] ({item.id}): unknown metric {item.metric!r}")
        for metric in self.metrics:
            polarities = sorted(i.polarity for i in self.items if i.metric == metric.id)
            if polarities != ["affirmative", "negated"]:
                raise ValueError(
                    f"metric {metric.id!r} needs exactly one affirmative and one negated item, "
                    f"has {polarities or 'none'}"
                )
        return self

    def items_for(self, groups: list[str]) -> list[Item]:
        """The items asked for the given metric groups, in file order."""
        metrics = {m.id for m in self.metrics if m.group in groups}
        return [i for i in self.items if i.metric in metrics]


SKILL_LEVELS = (1, 2, 3, 4, 5)
"""The levels skill_scale.toml must define, in order: the paper's scale, which the database's
CHECK on a participant's skill mirrors (``hcsf.store.models.Participant``)."""


class SkillLevel(_Strict):
    level: Annotated[int, Field(ge=SKILL_LEVELS[0], le=SKILL_LEVELS[-1])]
    text: Annotated[str, Field(min_length=1)]


class SkillScale(_Strict):
    levels: list[SkillLevel]

    @model_validator(mode="after")
    def _levels_one_to_five(self) -> SkillScale:
        got = [lv.level for lv in self.levels]
        if tuple(got) != SKILL_LEVELS:
            raise ValueError(
                f"levels must be {', '.join(map(str, SKILL_LEVELS))} in order, got {got}"
            )
        return self

    @property
    def values(self) -> tuple[int, ...]:
        """The levels, lowest first: what a participant's (or a synthetic driver's) skill may be."""
        return tuple(lv.level for lv in self.levels)

    def span(self) -> str:
        """The scale as a person reads it in a message: "1–5"."""
        return f"{self.levels[0].level}–{self.levels[-1].level}"


class MetricAnalysis(_Strict):
    """One row of the metric table: the unit of the margin, the equivalence margin (the
    largest difference still called "no worse"), and the filter kinds it exists under."""

    unit: str | None = None
    margin: float | None = None
    filters: Annotated[list[Literal["hcsf", "lrsf", "none"]], Field(min_length=1)] = list(
        FILTER_KINDS
    )


class AnalysisSpec(_Strict):
    """The [analysis] section: the TOST level and the metric table (docs/protocol-format.md)."""

    equivalence_alpha: Annotated[float, Field(gt=0, lt=0.5)] = 0.05
    metrics: dict[str, MetricAnalysis] = {}


def default_analysis(questionnaire: Questionnaire) -> AnalysisSpec:
    """The documented defaults: half a Likert point for every questionnaire metric, the
    `TRAJECTORY_METRICS` margins for the trajectory metrics."""
    rows = {
        m.id: MetricAnalysis(unit=LIKERT_UNIT, margin=LIKERT_MARGIN) for m in questionnaire.metrics
    }
    for metric, (unit, margin, kinds) in TRAJECTORY_METRICS.items():
        rows[metric] = MetricAnalysis(unit=unit, margin=margin, filters=list(kinds))
    return AnalysisSpec(metrics=rows)


def analysis_problem(analysis: AnalysisSpec, questionnaire: Questionnaire) -> str | None:
    """What is wrong with the metric table, in one line naming the metric (None: nothing):
    a metric without a row or a margin, a margin not above 0, a unit not the metric's."""
    units = {m.id: LIKERT_UNIT for m in questionnaire.metrics}
    units.update({metric: row[0] for metric, row in TRAJECTORY_METRICS.items()})
    for metric, row in analysis.metrics.items():
        where = f"analysis.metrics.{metric}"
        if metric not in units:
            return f"{where}: not a metric of this study (known: {', '.join(units)})"
        if row.margin is None:
            return f"{where}: margin missing (in {units[metric]})"
        if not row.margin > 0:
            return f"{where}: margin must be greater than 0, got {row.margin:g}"
        if not math.isfinite(row.margin):  # an infinite margin would call anything equivalent
            return f"{where}: margin must be finite, got {row.margin:g}"
        if row.unit != units[metric]:
            return (
                f"{where}: margin given in {row.unit!r}, but {metric} is in {units[metric]!r}"
                if row.unit
                else f"{where}: unit missing (the margin is in {units[metric]!r})"
            )
    for metric, unit in units.items():
        if metric not in analysis.metrics:
            return f"analysis.metrics.{metric}: margin missing (in {unit})"
    return None


class StudyFile(_Strict):
    study: StudyInfo
    assignment: AssignmentSpec = AssignmentSpec()
    conditions: list[Condition]
    sessions: list[Session]
    analysis: AnalysisSpec | None = None


class Protocol(_Strict):
    """The whole study protocol: study, conditions, sessions, questionnaire, skill scale."""

    study: StudyInfo
    assignment: AssignmentSpec
    conditions: list[Condition]
    sessions: list[Session]
    questionnaire: Questionnaire
    skill_scale: SkillScale
    analysis: AnalysisSpec
    _source: str = PrivateAttr(default=PACKAGED)

    @model_validator(mode="before")
    @classmethod
    def _default_analysis(cls, data: object) -> object:
        """A protocol stored before the [analysis] section existed gets the defaults."""
        if not isinstance(data, dict) or data.get("analysis") is not None:
            return data
        try:
            questionnaire = Questionnaire.model_validate(data.get("questionnaire"))
        except ValidationError:
            return data  # the questionnaire's own error is reported
        return {**data, "analysis": default_analysis(questionnaire)}

    @model_validator(mode="after")
    def _analysis_fits(self) -> Protocol:
        problem = analysis_problem(self.analysis, self.questionnaire)
        if problem:
            raise ValueError(problem)
        return self

    @property
    def source(self) -> str:
        """Where this protocol was read from: a folder's full path, or "packaged" (not part of
        its content, so not of its fingerprint)."""
        return self._source

    def from_source(self, source: str) -> Protocol:
        """This protocol, marked as read from `source`."""
        self._source = source
        return self

    @property
    def condition_codes(self) -> list[str]:
        return [c.code for c in self.conditions]

    @property
    def session_numbers(self) -> list[int]:
        return [s.number for s in self.sessions]

    def condition(self, code: str) -> Condition:
        for c in self.conditions:
            if c.code == code:
                return c
        raise ProtocolError(f"unknown condition {code!r}; known: {', '.join(self.condition_codes)}")

    def session(self, number: int) -> Session:
        for s in self.sessions:
            if s.number == number:
                return s
        raise ProtocolError(f"unknown session {number}; known: {self.session_numbers}")

    def condition_for(self, session: int, group: str) -> str:
        """The condition code a participant of `group` drives in `session`."""
        rule = self.session(session).condition
        return group if rule == ASSIGNED else rule

    def to_json(self) -> dict:
        return self.model_dump(mode="json")

    def sha256(self) -> str:
        """A fingerprint of the protocol's content, stored with the study.

        The [analysis] section counts only where it differs from the defaults
        (`default_analysis`): a study pinned before the section existed keeps its
        fingerprint, and so does a protocol that states the defaults."""
        body = self.to_json()
        if self.analysis == default_analysis(self.questionnaire):
            body.pop("analysis")
        text = json.dumps(body, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def _no_duplicates(key: str, ids: list) -> None:
    seen: set = set()
    for k, value in enumerate(ids):
        if value in seen:
            raise ValueError(f"{key}[{k}]: duplicate id {value!r}")
        seen.add(value)


def packaged_protocol_dir() -> Path:
    """The default protocol (the paper's study): the top-level study_protocol/ of the source
    tree, carried into the wheel as the package ``hcsf.study_protocol`` (setup.py)."""
    return Path(str(resources.files("hcsf.study_protocol"))).resolve()


def default_protocol_dir() -> Path:
    """HCSF_PROTOCOL_DIR, else the protocol shipped in the package (never the working directory)."""
    env = os.environ.get("HCSF_PROTOCOL_DIR")
    return Path(env) if env else packaged_protocol_dir()


def source_of(directory: Path) -> str:
    """How a protocol folder is named in the study row and in messages: "packaged" for the
    shipped one, else its full path."""
    resolved = directory.resolve()
    return PACKAGED if resolved == packaged_protocol_dir() else str(resolved)


def folder_of(source: str) -> str:
    """The folder a source names, as a command line takes it (the packaged one's full path)."""
    return str(packaged_protocol_dir()) if source == PACKAGED else source


def fingerprint(sha256: str) -> str:
    """The short form of a protocol's sha256 that messages show (its first 12 hex digits)."""
    return sha256[:12]


def stored_protocol(data: dict, source: str) -> Protocol:
    """The protocol a study row keeps (its JSON), rebuilt and validated; `source` is where it
    first came from."""
    try:
        return Protocol.model_validate(data).from_source(source)
    except ValidationError as e:
        err = e.errors()[0]
        raise ProtocolError(
            f"the protocol stored with the study no longer validates "
            f"({_format_loc(err['loc']) or '(top level)'}: {err['msg']}); pin the study again "
            f"with `hcsf protocol adopt {folder_of(source)} --yes`"
        ) from None


def _read_toml(path: Path) -> dict:
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ProtocolError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ProtocolError(f"{path}: not valid TOML: {e}") from None


def _parse(model: type[BaseModel], path: Path, data: dict) -> BaseModel:
    try:
        return model.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        loc = _format_loc(err["loc"]) or "(top level)"
        msg = err["msg"].removeprefix("Value error, ")
        raise ProtocolError(f"{path}: {loc}: {msg}") from None


def _format_loc(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _check_cross_file(path: Path, study: StudyFile, questionnaire: Questionnaire) -> None:
    """Consistency between protocol.toml and questionnaire.toml."""
    _wrap(
        path, "conditions", lambda: _no_duplicates("conditions", [c.code for c in study.conditions])
    )
    _wrap(path, "sessions", lambda: _no_duplicates("sessions", [s.number for s in study.sessions]))
    if not study.conditions:
        raise ProtocolError(f"{path}: conditions: at least one condition is needed")
    if not study.sessions:
        raise ProtocolError(f"{path}: sessions: at least one session is needed")
    numbers = sorted(s.number for s in study.sessions)
    if numbers != list(range(1, len(numbers) + 1)):
        raise ProtocolError(f"{path}: sessions: numbers must run 1..{len(numbers)}, got {numbers}")
    codes = {c.code for c in study.conditions}
    groups = {m.group for m in questionnaire.metrics}
    for k, s in enumerate(study.sessions):
        if s.condition != ASSIGNED and s.condition not in codes:
            raise ProtocolError(
                f"{path}: sessions[{k}].condition: refers to missing condition {s.condition!r}"
            )
        for group in s.questionnaire:
            if group not in groups:
                raise ProtocolError(
                    f"{path}: sessions[{k}].questionnaire: unknown metric group {group!r}"
                )
    if study.analysis is not None:
        problem = analysis_problem(study.analysis, questionnaire)
        if problem:
            raise ProtocolError(f"{path}: {problem}")


def _wrap(path: Path, key: str, check) -> None:
    try:
        check()
    except ValueError as e:
        raise ProtocolError(f"{path}: {e}") from None


def load_protocol(directory: Path | str | None = None) -> Protocol:
    """Load protocol.toml, questionnaire.toml and skill_scale.toml from `directory`."""
    root = Path(directory) if directory is not None else default_protocol_dir()
    paths = [root / name for name in PROTOCOL_FILES]
    study = _parse(StudyFile, paths[0], _read_toml(paths[0]))
    questionnaire = _parse(Questionnaire, paths[1], _read_toml(paths[1]))
    skill_scale = _parse(SkillScale, paths[2], _read_toml(paths[2]))
    _check_cross_file(paths[0], study, questionnaire)
    protocol = Protocol(
        study=study.study,
        assignment=study.assignment,
        conditions=study.conditions,
        sessions=sorted(study.sessions, key=lambda s: s.number),
        questionnaire=questionnaire,
        skill_scale=skill_scale,
        analysis=study.analysis or default_analysis(questionnaire),
    )
    return protocol.from_source(source_of(root))
