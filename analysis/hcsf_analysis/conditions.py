"""The study's conditions as data: code, display label, filter kind and colour of each group.

The conditions come from the export's study.json (``protocol.conditions``, in protocol order,
as the platform writes them); no condition code is listed in this package. What is code here
is the filter *kinds* (``hcsf``, ``lrsf``, ``none``: the filters the platform implements),
which the hypotheses use to find "the human-centred filter", "the last-resort filter" and "no
filter", and the colours: the first condition of each kind has its kind's colour, every
other condition the next colour of `PALETTE`.

An export whose study.json declares no conditions is still analysed: its groups are the codes
found in the data, labelled by their codes, with no known kind (see `inferred_conditions`).
Condition codes are never NA-like strings (``None``, ``NA``, ...): pandas reads those as
missing and the whole group would silently vanish from an ANOVA.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    "FILTER_KINDS",
    "KIND_COLORS",
    "NA_LIKE",
    "PALETTE",
    "Condition",
    "Conditions",
    "ConditionsError",
    "declared_conditions",
    "inferred_conditions",
    "is_na_like",
    "parse_conditions",
]

FILTER_KINDS: tuple[str, ...] = ("hcsf", "lrsf", "none")
"""The filter kinds a condition can name (protocol key ``filter``)."""

KIND_COLORS: dict[str, str] = {"hcsf": "#1f77b4", "lrsf": "#d62728", "none": "#7f7f7f"}
"""The colour of the first condition of each kind (the paper's HCSF, LRSF and no filter)."""

PALETTE: tuple[str, ...] = (
    "#ff7f0e",
    "#2ca02c",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#bcbd22",
    "#17becf",
    "#aec7e8",
    "#98df8a",
    "#c5b0d5",
)
"""Colours of every further condition, in protocol order (cycled when there are more)."""

NA_LIKE: frozenset[str] = frozenset(
    {"", "none", "na", "n/a", "nan", "null", "nil", "<na>", "-nan", "#n/a", "1.#ind", "1.#qnan"}
)
"""Strings (lower-cased) that pandas reads as missing by default: never a condition code."""


class ConditionsError(ValueError):
    """study.json's conditions are malformed; the message names the entry and the key."""


@dataclass(frozen=True)
class Condition:
    """One condition (group) of the study.

    Attributes
    ----------
    code : str
        The code the export's files hold (``participants.group``, ``sessions.condition``).
    label : str
        What figures and tables print.
    kind : str or None
        The filter kind (one of `FILTER_KINDS`); None when the export does not declare it.
    color : str
        ``#rrggbb`` colour of the group in every figure.
    """

    code: str
    label: str
    kind: str | None
    color: str


@dataclass(frozen=True)
class Conditions:
    """The study's conditions in protocol order, and whether study.json declared them."""

    items: tuple[Condition, ...]
    declared: bool

    @property
    def codes(self) -> tuple[str, ...]:
        return tuple(c.code for c in self.items)

    def get(self, code: str) -> Condition | None:
        return next((c for c in self.items if c.code == code), None)

    def label(self, code: str) -> str:
        """Display label of ``code`` (the code itself for a code the study does not list)."""
        c = self.get(code)
        return c.label if c is not None else code

    def color(self, code: str) -> str:
        """Colour of ``code``; a code the study does not list gets the palette's last colour."""
        c = self.get(code)
        return c.color if c is not None else PALETTE[-1]

    def of_kind(self, kind: str) -> tuple[Condition, ...]:
        """The conditions whose filter is ``kind``, in protocol order (empty when undeclared)."""
        return tuple(c for c in self.items if c.kind == kind)

    def no_filter_codes(self) -> frozenset[str]:
        """Codes of the conditions of kind ``none``."""
        return frozenset(c.code for c in self.of_kind("none"))

    def filtered_codes(self) -> tuple[str, ...]:
        """Codes of the conditions that may intervene: every kind but ``none`` (unknown too)."""
        return tuple(c.code for c in self.items if c.kind != "none")

    def order(self, codes: Iterable[str]) -> list[str]:
        """The distinct ``codes`` in protocol order; codes the study does not list come last, sorted."""
        have = set(codes)
        listed = [c for c in self.codes if c in have]
        return listed + sorted(have - set(listed))


def _colors(kinds: list[str | None]) -> list[str]:
    """The first condition of each kind gets its kind's colour, the others the palette's next."""
    seen: set[str] = set()
    out, k = [], 0
    for kind in kinds:
        if kind is not None and kind not in seen:
            seen.add(kind)
            out.append(KIND_COLORS[kind])
        else:
            out.append(PALETTE[k % len(PALETTE)])
            k += 1
    return out


def is_na_like(code: str) -> bool:
    """Whether pandas would read ``code`` as a missing value."""
    return code.strip().lower() in NA_LIKE


def _entry(k: int, entry: Any) -> tuple[str, str, str]:
    where = f"protocol.conditions[{k}]"
    if not isinstance(entry, Mapping):
        raise ConditionsError(f"{where}: must be an object with code, label and filter")
    values = []
    for key in ("code", "label", "filter"):
        value = entry.get(key)
        if not isinstance(value, str) or not value.strip():
            raise ConditionsError(f"{where}.{key}: must be a non-empty string (got {value!r})")
        values.append(value.strip())
    code, label, kind = values
    if is_na_like(code):
        raise ConditionsError(f"{where}.code: {code!r} reads as missing in pandas; choose another")
    if kind not in FILTER_KINDS:
        raise ConditionsError(f"{where}.filter: {kind!r} is not one of {list(FILTER_KINDS)}")
    return code, label, kind


def declared_conditions(study: Mapping[str, Any]) -> Conditions | None:
    """The conditions study.json declares (``protocol.conditions``), or None when it declares none.

    Raises
    ------
    ConditionsError
        An entry lacks its code, label or filter, names an unknown filter kind, or repeats a
        code; or a code reads as missing in pandas.

    Examples
    --------
    >>> study = {"protocol": {"conditions": [
    ...     {"code": "hcsf", "label": "HCSF", "filter": "hcsf"},
    ...     {"code": "hcsf_g09", "label": "HCSF (gamma 0.9)", "filter": "hcsf"},
    ...     {"code": "unassisted", "label": "None", "filter": "none"}]}}
    >>> c = declared_conditions(study)
    >>> c.codes, c.label("unassisted"), [x.code for x in c.of_kind("hcsf")]
    (('hcsf', 'hcsf_g09', 'unassisted'), 'None', ['hcsf', 'hcsf_g09'])
    >>> [x.color for x in c.items]
    ['#1f77b4', '#ff7f0e', '#7f7f7f']
    """
    protocol = study.get("protocol")
    if not isinstance(protocol, Mapping) or "conditions" not in protocol:
        return None
    return parse_conditions(protocol["conditions"])


def parse_conditions(entries: Any) -> Conditions:
    """Conditions from protocol-shaped entries (``code``, ``label``, ``filter``, parameters).

    Raises
    ------
    ConditionsError
        As `declared_conditions`.
    """
    if not isinstance(entries, list | tuple) or not entries:
        raise ConditionsError("protocol.conditions: must be a non-empty list")
    parsed = [_entry(k, e) for k, e in enumerate(entries)]
    seen: set[str] = set()
    for k, (code, _, _) in enumerate(parsed):
        if code in seen:
            raise ConditionsError(f"protocol.conditions[{k}].code: duplicate code {code!r}")
        seen.add(code)
    colors = _colors([kind for _, _, kind in parsed])
    items = tuple(
        Condition(code, label, kind, color)
        for (code, label, kind), color in zip(parsed, colors, strict=True)
    )
    return Conditions(items, declared=True)


def inferred_conditions(codes: Iterable[str]) -> Conditions:
    """Conditions for an export that declares none: the codes found, sorted, labelled by
    themselves, kind unknown, colours from the palette."""
    ordered = sorted({c for c in codes if c})
    colors = _colors([None] * len(ordered))
    items = tuple(Condition(c, c, None, color) for c, color in zip(ordered, colors, strict=True))
    return Conditions(items, declared=False)
