"""The questionnaire study.json declares, and the answers of responses.csv checked against it.

A score reverse-codes the negated statement of each metric, so an answer filed under the
wrong metric or polarity would silently move a score. The protocol's questionnaire
(study.json's ``protocol.questionnaire.items``: id, metric, polarity) is the authority: every
answered item must be one of its items, recorded under that item's metric and polarity.
Exports without it (hand-built ones, or written before the export documented it) are read
as before, with a note: their items are then only checked against each other.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pandas as pd

from hcsf_analysis.export_folder import ExportError
from hcsf_analysis.labels import LIKERT_METRICS, POLARITIES

__all__ = ["NO_QUESTIONNAIRE", "check_against", "declared_items"]

NO_QUESTIONNAIRE = (
    "study.json declares no questionnaire (protocol.questionnaire.items): each answered "
    "item's metric and polarity were checked against the other rows of responses.csv only, "
    "not against the protocol."
)


def declared_items(study: Mapping[str, Any]) -> dict[str, tuple[str, str]] | None:
    """Item id → (metric, polarity) of study.json's questionnaire; None when it has none."""
    protocol = study.get("protocol")
    questionnaire = protocol.get("questionnaire") if isinstance(protocol, dict) else None
    if questionnaire is None:
        return None
    items = questionnaire.get("items") if isinstance(questionnaire, dict) else None
    if not isinstance(items, list) or not items:
        raise ExportError(
            "study.json: protocol.questionnaire.items must be a non-empty list of items"
        )
    out: dict[str, tuple[str, str]] = {}
    for k, item in enumerate(items):
        where = f"study.json: protocol.questionnaire.items[{k}]"
        if not isinstance(item, dict) or not all(
            isinstance(item.get(key), str) for key in ("id", "metric", "polarity")
        ):
            raise ExportError(f"{where}: needs the strings id, metric and polarity")
        if item["metric"] not in LIKERT_METRICS:
            raise ExportError(
                f"{where} ({item['id']}): metric {item['metric']!r} is not one of "
                f"{list(LIKERT_METRICS)}"
            )
        if item["polarity"] not in POLARITIES:
            raise ExportError(
                f"{where} ({item['id']}): polarity {item['polarity']!r} is not one of "
                f"{list(POLARITIES)}"
            )
        if item["id"] in out:
            raise ExportError(f"{where}: duplicate id {item['id']!r}")
        out[item["id"]] = (item["metric"], item["polarity"])
    return out


def check_against(responses: pd.DataFrame, items: Mapping[str, tuple[str, str]]) -> None:
    """Refuse the first answer (by line) whose item the questionnaire does not hold, or whose
    metric or polarity differs from the questionnaire's; a row without an item id must name a
    metric and polarity that some item has."""
    if responses.empty:
        return
    pairs = set(items.values())
    rows = responses[["item", "metric", "polarity"]].astype(str)
    for index, item, metric, polarity in rows.itertuples():
        line = f"responses.csv: line {index + 2}"
        if item == "":
            if (metric, polarity) not in pairs:
                raise ExportError(
                    f"{line}: no item of study.json's questionnaire is the {polarity} "
                    f"{metric} statement"
                )
            continue
        if item not in items:
            raise ExportError(
                f"{line}: item {item!r} is not in study.json's questionnaire "
                f"(protocol.questionnaire.items: {', '.join(sorted(items))})"
            )
        if items[item] != (metric, polarity):
            want_metric, want_polarity = items[item]
            raise ExportError(
                f"{line}: item {item!r} is recorded as {metric}/{polarity}, but the "
                f"questionnaire has it as {want_metric}/{want_polarity} (a negated statement "
                "is reverse-coded: its polarity decides the score)"
            )
