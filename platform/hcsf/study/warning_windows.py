"""How early the monitor warns before failures it only watches: ``warnings.csv``.

On the unassisted drives of `hcsf evaluate-filters` the monitor watches without acting (the
``none`` filter logs Q(x, u_human) and V(x) each tick). Each *alarm* is what one filter would
make of those values: V(x) ≤ 0; an LRSF condition's switch, V(x) ≤ threshold; an HCSF
condition's constraint violated at the human input, Q(x, u_human) < γ·V(x). For every alarm
the table gives the share of the ticks on which it fires in the windows 0–0.5, 0.5–1, 1–2
and 2–4 s before each failure, on the ticks more than 4 s before any failure (false alarms),
and the median over the failures of its warning time: how long it has fired without a break
when the failure happens.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from hcsf.safety.filters import SafetyFilter

#: Lead-time windows before a failure (s): (low, high], and the false-alarm bound.
WINDOWS_S = ((0.0, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 4.0))
FAR_S = 4.0
WINDOW_COLUMNS = tuple(f"share_{lo:g}_{hi:g}s" for lo, hi in WINDOWS_S)
WARNING_COLUMNS = (
    "condition",
    "skill",
    "alarm",
    "rule",
    "failures",
    *WINDOW_COLUMNS,
    "share_far",
    "ticks_far",
    "warning_median_s",
)


@dataclass(frozen=True)
class Alarm:
    """One filter's reading of the watched Q and V: HCSF's constraint or a V threshold."""

    rule: str
    gamma: float | None = None  # HCSF: fires when Q(x, u_human) < γ·V(x)
    threshold: float | None = None  # LRSF and "V <= 0": fires when V(x) <= threshold

    def fires(self, q_human: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Per tick whether the alarm fires (never on a tick without Q and V)."""
        with np.errstate(invalid="ignore"):
            out = q_human < self.gamma * v if self.gamma is not None else v <= self.threshold
        return out & np.isfinite(q_human) & np.isfinite(v)


def alarms_of(filters: Mapping[str, SafetyFilter]) -> dict[str, Alarm]:
    """ "V <= 0" and one alarm per HCSF or LRSF condition (by code), with its parameters."""
    out = {"v_nonpositive": Alarm("V <= 0", threshold=0.0)}
    for code, f in filters.items():
        if f.kind == "hcsf":
            out[code] = Alarm(f"Q(x,u_human) < {f.params.gamma:g}·V(x)", gamma=f.params.gamma)
        elif f.kind == "lrsf":
            out[code] = Alarm(f"V <= {f.params.threshold:g}", threshold=f.params.threshold)
    return out


def lead_times(
    t: np.ndarray, failures: np.ndarray, resets: np.ndarray, end_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per tick of one car: seconds until the failure that ends its episode (inf when the
    episode ends without one), and whether the tick counts at all (False for ticks in the
    drive's last `FAR_S` seconds with no failure ahead: what follows them is unknown)."""
    lead = np.full(t.size, np.inf)
    for tf in np.sort(failures):
        before = resets[resets < tf]
        start = before[-1] if before.size else -np.inf
        in_episode = (t >= start) & (t < tf)
        lead[in_episode] = tf - t[in_episode]
    known = np.isfinite(lead) | (t < end_s - FAR_S)
    return lead, known


def warning_table(
    steps: pd.DataFrame,
    events: pd.DataFrame,
    seconds: float,
    watched: Mapping[str, str],
    alarms: Mapping[str, Alarm],
    skill: int,
) -> pd.DataFrame:
    """The rows of ``warnings.csv`` for one skill: each watched (unassisted) condition × alarm.

    ``watched`` maps the participant codes of the cars the monitor watched to their
    condition code; ``steps`` and ``events`` are `drive`'s record of them.
    """
    per_car = []
    for code, cond in watched.items():
        s = steps[steps["participant"] == code].sort_values("step")
        ev = events[events["participant"] == code]
        t = s["t"].to_numpy(np.float64)
        failures = ev.loc[ev["kind"].isin(["out_of_track", "collision"]), "t"].to_numpy(float)
        resets = np.sort(ev.loc[ev["kind"] == "reset", "t"].to_numpy(float))
        lead, known = lead_times(t, failures, resets, seconds)
        q = s["q_human"].to_numpy(np.float64, na_value=np.nan)
        v = s["v"].to_numpy(np.float64, na_value=np.nan)
        per_car.append((cond, t, lead, known, q, v, failures))
    rows = []
    for cond in dict.fromkeys(watched.values()):
        cars = [c for c in per_car if c[0] == cond]
        for key, alarm in alarms.items():
            fired = [alarm.fires(q, v) for _, _, _, _, q, v, _ in cars]
            lead = np.concatenate([c[2] for c in cars])
            known = np.concatenate([c[3] for c in cars])
            hit = np.concatenate(fired)
            row: dict[str, object] = {
                "condition": cond,
                "skill": skill,
                "alarm": key,
                "rule": alarm.rule,
                "failures": sum(c[6].size for c in cars),
            }
            for col, (lo, hi) in zip(WINDOW_COLUMNS, WINDOWS_S, strict=True):
                sel = (lead > lo) & (lead <= hi)
                row[col] = float(hit[sel].mean()) if sel.any() else np.nan
            far = (lead > FAR_S) & known
            row["share_far"] = float(hit[far].mean()) if far.any() else np.nan
            row["ticks_far"] = int(far.sum())
            warn = [
                warning_s(c[1], c[2], f, tf)
                for c, f in zip(cars, fired, strict=True)
                for tf in c[6]
            ]
            row["warning_median_s"] = float(np.median(warn)) if warn else np.nan
            rows.append(row)
    return pd.DataFrame(rows, columns=list(WARNING_COLUMNS))


def warning_s(t: np.ndarray, lead: np.ndarray, fired: np.ndarray, t_fail: float) -> float:
    """Seconds before the failure at ``t_fail`` since the alarm last started firing without a
    break up to the failure's tick (0 when it did not fire on that tick)."""
    ticks = np.flatnonzero(np.isclose(t + lead, t_fail))
    if not ticks.size or not fired[ticks[-1]]:
        return 0.0
    quiet = ticks[~fired[ticks]]
    first = quiet[-1] + 1 if quiet.size else ticks[0]
    return float(t_fail - t[first])


def watched_cars(
    codes: Sequence[str], conditions: Sequence[str], filters: Sequence[SafetyFilter]
) -> dict[str, str]:
    """Participant code → condition code of the cars whose filter only watches (kind
    ``none`` with a monitor, so that Q and V were logged)."""
    return {
        p: c
        for p, c, f in zip(codes, conditions, filters, strict=True)
        if f.kind == "none" and f.monitor is not None
    }
