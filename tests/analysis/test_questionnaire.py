"""The analysis reads the metrics' labels from the protocol the platform exports.

``hcsf_analysis`` may not import ``hcsf`` (test_boundary.py); this test, which may import
both, holds the protocol's questionnaire (questionnaire.toml → study.json's
``protocol.questionnaire``, as `hcsf export` writes it) and the analysis's reading together.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from hcsf.protocol import load_protocol, packaged_protocol_dir
from hcsf_analysis.labels import LIKERT_METRICS
from hcsf_analysis.questionnaire import declared_items, metric_labels


def _study_json(protocol_dir: Path) -> dict:
    """study.json's shape for this protocol: its JSON under ``protocol`` (store/export.py)."""
    return {"protocol": load_protocol(protocol_dir).to_json()}


def test_the_shipped_questionnaire_labels_every_metric_the_analysis_scores() -> None:
    study = _study_json(packaged_protocol_dir())
    names = metric_labels(study)
    shipped = {m["id"]: m["label"] for m in study["protocol"]["questionnaire"]["metrics"]}
    assert {m: names.label(m) for m in LIKERT_METRICS} == shipped
    assert names.unlabelled(LIKERT_METRICS) == []
    assert len(declared_items(study)) == 16


def test_a_label_changed_in_questionnaire_toml_is_the_label_the_analysis_shows(
    tmp_path: Path,
) -> None:
    protocol_dir = tmp_path / "study_protocol"
    shutil.copytree(packaged_protocol_dir(), protocol_dir)
    toml = protocol_dir / "questionnaire.toml"
    text = toml.read_text(encoding="utf-8")
    assert 'label = "Agency"' in text
    toml.write_text(text.replace('label = "Agency"', 'label = "Sense of control"'), "utf-8")
    names = metric_labels(_study_json(protocol_dir))
    assert names.label("agency") == "Sense of control"
    assert names.label("comfort") == "Comfort"
