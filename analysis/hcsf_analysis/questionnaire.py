"""The questionnaire study.json declares, and the answers of responses.csv checked against it.

A score reverse-codes the negated statement of each metric, so an answer filed under the
wrong metric or polarity would silently move a score. The protocol's questionnaire
(study.json's ``protocol.questionnaire.items``: id, metric, polarity) is the authority: every
answered item must be one of its items, recorded under that item's metric and polarity.
Exports without it (hand-built ones, or written before the export documented it) are read
as before, with a note: their items are then only checked against each other.

The questionnaire's ``metrics`` (id, label) name the metrics in the report: `metric_labels`
reads them; a metric without a label is shown by a readable form of its id, with a note.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import pandas as pd

from hcsf_analysis.export_folder import ExportError
from hcsf_analysis.labels import LIKERT_METRICS, POLARITIES, MetricLabels

__all__ = [
    "NO_QUESTIONNAIRE",
    "check_against",
    "declared_items",
    "declared_metric_labels",
    "metric_labels",
    "unlabelled_note",
]

NO_QUESTIONNAIRE = (
    "study.json declares no questionnaire (protocol.questionnaire.items): each answered "
    "item's metric and polarity were checked against the other rows of responses.csv only, "
    "not against the protocol."
)


def _questionnaire(study: Mapping[str, Any]) -> Any:
    """study.json's ``protocol.questionnaire`` as written (None when absent)."""
    protocol = study.get("protocol")
    return protocol.get("questionnaire") if isinstance(protocol, dict) else None


def declared_items(study: Mapping[str, Any]) -> dict[str, tuple[str, str]] | None:
    """Item id → (metric, polarity) of study.json's questionnaire; None when it has none."""
    questionnaire = _questionnaire(study)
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


def declared_metric_labels(study: Mapping[str, Any]) -> dict[str, str]:
    """Metric id → label of study.json's questionnaire (``protocol.questionnaire.metrics``).

    A metric with an empty label, or an export without the list, gives no entry (the report
    then shows a readable form of the id); metrics the analysis does not score are left out.

    Raises
    ------
    ExportError
        The list or one of its entries is malformed (not an object, an id that is not a
        string, a label that is neither a string nor absent).
    """
    questionnaire = _questionnaire(study)
    if not isinstance(questionnaire, dict) or questionnaire.get("metrics") is None:
        return {}
    metrics = questionnaire["metrics"]
    if not isinstance(metrics, list):
        raise ExportError("study.json: protocol.questionnaire.metrics must be a list of metrics")
    out: dict[str, str] = {}
    for k, entry in enumerate(metrics):
        where = f"study.json: protocol.questionnaire.metrics[{k}]"
        if not isinstance(entry, dict) or not isinstance(entry.get("id"), str):
            raise ExportError(f"{where}: needs the string id (and a label)")
        label = entry.get("label")
        if label is not None and not isinstance(label, str):
            raise ExportError(f"{where} ({entry['id']}): label must be a string, got {label!r}")
        if entry["id"] in LIKERT_METRICS and label and label.strip():
            out[entry["id"]] = label.strip()
    return out


def metric_labels(study: Mapping[str, Any]) -> MetricLabels:
    """The metrics' display names of this study: the questionnaire's labels, else readable ids."""
    return MetricLabels(declared_metric_labels(study))


def unlabelled_note(names: MetricLabels, answered: Iterable[str]) -> str | None:
    """The note for answered metrics the questionnaire gives no label; None when all have one."""
    missing = names.unlabelled(answered)
    if not missing:
        return None
    shown = ", ".join(f"{m} as {names.label(m)!r}" for m in missing)
    return (
        f"No label in study.json (protocol.questionnaire.metrics) for {', '.join(missing)}: "
        f"the report names them by their ids in words ({shown})."
    )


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
