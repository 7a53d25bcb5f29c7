"""A whole study in simulation through the real store: register, assign, drive, answer, finish.

Every participant is registered and assigned with the lab's own functions, every session is
opened with ``start_session`` (so the protocol decides its condition), driven in the embedded
simulator by a synthetic driver of the participant's skill through the filter the protocol's
condition names (``hcsf.study.conditions.filter_for``), its steps written by the real
``StepWriter`` and its incidents as events. The questionnaire answers come from the analysis
package's synthetic answer model (``hcsf_analysis.synthetic.synthetic_responses``), with the
Likert shifts a test plants, mapped onto the protocol's item ids.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd
from sqlalchemy import Engine

from hcsf.protocol import Protocol
from hcsf.safety.monitor import SafetyMonitor
from hcsf.sim.core import CoreConfig, racing_line
from hcsf.sim.drivers import SyntheticDriver
from hcsf.sim.track import Track
from hcsf.store import migrate
from hcsf.store.db import transaction
from hcsf.store.participants import add_participant, list_participants
from hcsf.store.sessions import finish_session, record_answers, record_events
from hcsf.store.steps import VALUE_COLUMNS, StepWriter
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import assign
from hcsf.study.conditions import filter_for
from hcsf.study.demo import paper_like_skills
from hcsf.study.schedule import start_session
from hcsf.study.simulated_drive import drive
from hcsf_analysis.synthetic import SyntheticConfig, synthetic_responses


def register_and_assign(engine: Engine, protocol: Protocol, n: int, seed: int) -> pd.DataFrame:
    """Register ``n`` participants P001… with paper-like skills and assign each: code, skill, group."""
    migrate.upgrade(engine)
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "simulation")
        for i, skill in enumerate(paper_like_skills(n, seed), start=1):
            add_participant(s, study.id, f"P{i:03d}", skill, "simulation")
            assign(s, protocol, study, f"P{i:03d}", "simulation")
        rows = list_participants(s, study.id)
    return pd.DataFrame(
        [(r.code, r.skill, r.group) for r in rows], columns=["participant", "skill", "group"]
    )


def drive_sessions(
    engine: Engine,
    protocol: Protocol,
    people: pd.DataFrame,
    track: Track,
    monitor: SafetyMonitor,
    seed: int,
) -> None:
    """Drive every protocol session of every participant, as long as the protocol says, in order.

    Participants of one skill drive together in one batched race, each car behind the filter
    of its own session's condition.
    """
    line = racing_line(track, CoreConfig().ego, CoreConfig().line_grip)
    for number in protocol.session_numbers:
        for skill, cohort in people.groupby("skill", sort=True):
            codes = cohort["participant"].tolist()
            with transaction(engine) as s:
                study = ensure_study(s, protocol, "simulation")
                runs = [
                    start_session(s, protocol, study, c, number, "embedded", "sim") for c in codes
                ]
                opened = [(run.id, run.condition) for run in runs]
            filters = [filter_for(protocol.condition(cond), monitor) for _, cond in opened]
            driver = SyntheticDriver(
                line, int(skill), n_cars=len(codes), session=number - 1, seed=seed + 7 * number
            )
            record = drive(
                track, driver, filters, codes, protocol.session(number).duration_s, session=number,
                seed=seed + 100 * number + int(skill),
            )  # fmt: skip
            for code, (run_id, _) in zip(codes, opened, strict=True):
                _store_run(engine, run_id, code, record.steps, record.events, record.seconds)


def _store_run(
    engine: Engine,
    run_id: int,
    code: str,
    steps: pd.DataFrame,
    events: pd.DataFrame,
    seconds: float,
) -> None:
    """One participant's recorded drive into the store, then the run closed as completed."""
    mine = steps.loc[steps["participant"] == code, list(VALUE_COLUMNS)]
    with StepWriter(engine, run_id) as writer:
        writer.extend(mine.astype(object).where(mine.notna(), None).to_dict("records"))
    incidents = events[events["participant"] == code]
    with transaction(engine) as s:
        record_events(
            s,
            run_id,
            [
                (float(t), str(kind), None if _is_nan(value) else float(value))
                for t, kind, value in incidents[["t", "kind", "value"]].itertuples(index=False)
            ],
        )
        finish_session(s, run_id, "completed", seconds, "sim")


def answer_questionnaires(
    engine: Engine,
    protocol: Protocol,
    people: pd.DataFrame,
    likert_shift: Mapping[str, Mapping[str, float]],
    seed: int,
) -> int:
    """Answer every questionnaire the protocol asks after each session; returns the answers stored.

    ``likert_shift`` is metric → condition code → shift of the latent score in the assisted
    session (as ``SyntheticConfig.likert_shift``).
    """
    assisted = next(s.number for s in protocol.sessions if s.condition == "assigned")
    cfg = SyntheticConfig(
        likert_shift={m: dict(v) for m, v in likert_shift.items()}, assisted_session=assisted
    )
    metrics = tuple(m.id for m in protocol.questionnaire.metrics)
    answers = synthetic_responses(cfg, people, np.random.default_rng(seed), metrics)
    stored = 0
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "simulation")
        for number in protocol.session_numbers:
            items = protocol.questionnaire.items_for(protocol.session(number).questionnaire)
            item_of = {(i.metric, i.polarity): i.id for i in items}
            mine = answers[answers["session"] == number]
            for code, page in mine.groupby("participant", sort=True):
                ratings = {
                    item_of[(m, p)]: int(r)
                    for m, p, r in page[["metric", "polarity", "rating"]].itertuples(index=False)
                    if (m, p) in item_of
                }
                stored += record_answers(s, protocol, study, str(code), number, ratings)
    return stored


def _is_nan(value: object) -> bool:
    return isinstance(value, float) and value != value
