"""The paper's Table I: group sizes and skill per group, with a one-way ANOVA and Tukey HSD.

The platform's one implementation of these two tests, used at run time (``hcsf balance``, the
dashboard's balance page) wherever the platform needs them: scipy's ``f_oneway`` and ``tukey_hsd``
(Tukey–Kramer for unequal n). The offline reference is ``hcsf_analysis.stats``, which the
platform may not import; tests/study/test_balance.py checks this module against the same
published values and the same data set as tests/analysis/test_stats.py, and against it.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from typing import TYPE_CHECKING

import numpy as np

from hcsf.store.participants import list_participants

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

    from hcsf.protocol import Protocol


@dataclass(frozen=True)
class GroupSkill:
    group: str
    n: int
    mean: float
    sd: float


@dataclass(frozen=True)
class BalanceTable:
    groups: list[GroupSkill]
    anova_f: float | None
    anova_p: float | None
    tukey_p: dict[tuple[str, str], float]


def balance_table(skills_by_group: dict[str, list[int]]) -> BalanceTable:
    """n and mean ± sd (ddof = 1) of skill per group; ANOVA and Tukey–Kramer when every group has ≥ 2."""
    groups = [
        GroupSkill(
            g,
            len(v),
            float(np.mean(v)) if v else float("nan"),
            float(np.std(v, ddof=1)) if len(v) > 1 else float("nan"),
        )
        for g, v in skills_by_group.items()
    ]
    samples = [np.asarray(v, dtype=float) for v in skills_by_group.values()]
    testable = len(samples) >= 2 and all(len(s) >= 2 for s in samples)
    if not testable or np.ptp(np.concatenate(samples)) == 0:
        return BalanceTable(groups, None, None, {})
    from scipy import stats  # here, not at import: scipy.stats costs the CLI seconds to start

    f, p = stats.f_oneway(*samples)
    tukey = stats.tukey_hsd(*samples)
    names = list(skills_by_group)
    pairs = {
        (names[i], names[j]): float(tukey.pvalue[i, j])
        for i, j in combinations(range(len(names)), 2)
    }
    return BalanceTable(groups, float(f), float(p), pairs)


def study_balance(session: Session, protocol: Protocol) -> BalanceTable:
    """Table I of the protocol's study as stored: each assigned participant's skill under their
    current group (an override counts where it put them); every condition is a column, in the
    protocol's order, even when empty; unassigned participants are left out."""
    by_group: dict[str, list[int]] = {code: [] for code in protocol.condition_codes}
    for row in list_participants(session, protocol.study.id):  # registration order
        if row.group is not None:
            by_group.setdefault(row.group, []).append(row.skill)
    return balance_table(by_group)


def balance_labels(protocol: Protocol) -> dict[str, str]:
    """Each condition's display label, by code, for `format_balance`."""
    return {condition.code: condition.label for condition in protocol.conditions}


def format_balance(table: BalanceTable, labels: dict[str, str] | None = None) -> str:
    """A plain-text rendering of the table for the terminal."""
    labels = labels or {}
    names = [labels.get(g.group, g.group) for g in table.groups]
    width = max(10, *(len(n) for n in names))
    head = "".ljust(28) + "".join(n.rjust(width + 2) for n in names)
    n_row = "Number of participants".ljust(28) + "".join(
        str(g.n).rjust(width + 2) for g in table.groups
    )
    s_row = "Average initial skill level".ljust(28) + "".join(
        (f"{g.mean:.2f}±{g.sd:.2f}" if g.n > 1 else (f"{g.mean:.2f}" if g.n else "–")).rjust(
            width + 2
        )
        for g in table.groups
    )
    lines = [head, n_row, s_row, ""]
    if table.anova_p is None:
        lines.append(
            "One-way ANOVA: needs at least two participants with varying skill in every group."
        )
    else:
        lines.append(f"One-way ANOVA on skill: F = {table.anova_f:.3f}, p = {table.anova_p:.3f}")
        for (a, b), p in table.tukey_p.items():
            lines.append(f"Tukey HSD {labels.get(a, a)} vs {labels.get(b, b)}: p = {p:.3f}")
    return "\n".join(lines)
