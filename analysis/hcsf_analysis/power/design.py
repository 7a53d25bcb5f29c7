"""The simulated studies' design: group sizes, assumed effects, and the checks of the inputs.

``--effect METRIC=DELTA`` replaces the pilot's group differences of one metric by an
assumed one. METRIC is a row of the metric table (a trajectory measure such as
``failures_per_min``, or a questionnaire metric such as ``agency``); DELTA is the
difference of the claims' contrast in the metric's unit: in the assisted session, the
mean of every HCSF condition minus the mean of each condition it is compared with (so a
negative DELTA favours HCSF on a lower-is-better metric). The compared conditions all get
the pilot's mean of them in the assisted session, and in every other session all groups
get the pilot's mean over the groups: the session 1 → 2 change differs by DELTA too.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from hcsf_analysis.conditions import Conditions
from hcsf_analysis.export_folder import ExportError
from hcsf_analysis.hypotheses import SUBJECT_KIND

__all__ = [
    "EFFECT_MEANING",
    "Effect",
    "PowerInputError",
    "apply_effect",
    "check_sizes",
    "group_sizes",
    "parse_effects",
    "parse_sizes",
]


EFFECT_MEANING = (
    "DELTA = mean of each HCSF condition minus mean of each compared condition in the "
    "assisted session, in the metric's unit; the compared conditions share the pilot's mean "
    "of them there, and in every other session all groups share the pilot's mean"
)


class PowerInputError(ExportError):
    """An input of `hcsf power` cannot be used; the message names it (one line)."""


@dataclass(frozen=True)
class Effect:
    """An assumed effect: HCSF minus each compared condition, in ``key``'s unit."""

    key: str
    delta: float


def parse_effects(texts: Iterable[str], known: Iterable[str]) -> tuple[Effect, ...]:
    """``METRIC=DELTA`` strings as effects; a malformed one, an unknown metric or a metric
    named twice is refused, naming it."""
    names = list(known)
    out: dict[str, Effect] = {}
    for text in texts:
        key, sep, value = text.partition("=")
        key = key.strip()
        try:
            delta = float(value)
        except ValueError:
            delta = math.nan
        if not sep or not key or not math.isfinite(delta):
            raise PowerInputError(
                f"--effect {text!r}: expected METRIC=DELTA with a finite number, "
                "e.g. failures_per_min=-0.5"
            )
        if key not in names:
            raise PowerInputError(
                f"--effect {text!r}: {key!r} is not a metric of the claims "
                f"(one of {', '.join(names)})"
            )
        if key in out:
            raise PowerInputError(f"--effect {text!r}: {key!r} is given twice")
        out[key] = Effect(key, delta)
    return tuple(out.values())


def parse_sizes(text: str) -> tuple[int, ...]:
    """``30,45,60,83`` as sizes (distinct, ascending); anything else is refused."""
    try:
        sizes = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise PowerInputError(
            f"--participants {text!r}: expected whole numbers separated by commas, e.g. 30,45,60"
        ) from None
    if not sizes:
        raise PowerInputError(f"--participants {text!r}: no size given")
    return tuple(sorted(set(sizes)))


def check_sizes(sizes: Sequence[int], conditions: Conditions) -> None:
    """Every size must give each of the protocol's groups a participant at least."""
    k = len(conditions.codes)
    small = [n for n in sizes if n < k]
    if small:
        raise PowerInputError(
            f"--participants {small[0]}: below the protocol's {k} groups "
            f"({', '.join(conditions.codes)}); each group needs participants"
        )


def group_sizes(n: int, conditions: Conditions) -> dict[str, int]:
    """``n`` participants over the groups as balanced assignment leaves them: sizes differ
    by at most one, the extra participants in the first groups in protocol order."""
    codes = conditions.codes
    base, extra = divmod(n, len(codes))
    return {code: base + (i < extra) for i, code in enumerate(codes)}


def _mean(values: Iterable[float]) -> float:
    vals = list(values)
    return sum(vals) / len(vals)


def apply_effect(
    means: Mapping[tuple[str, int], float],
    delta: float,
    conditions: Conditions,
    assisted_session: int,
) -> dict[tuple[str, int], float]:
    """Cell means with the pilot's group differences replaced by ``delta`` (module doc)."""
    subject = {c.code for c in conditions.of_kind(SUBJECT_KIND)}
    out = dict(means)
    for session in sorted({s for _, s in means}):
        cells = [(g, s) for g, s in means if s == session]
        if session != assisted_session:
            base = _mean(means[c] for c in cells)
            out.update(dict.fromkeys(cells, base))
            continue
        others = [c for c in cells if c[0] not in subject]
        base = _mean(means[c] for c in (others or cells))
        for cell in cells:
            out[cell] = base + delta if cell[0] in subject else base
    return out
