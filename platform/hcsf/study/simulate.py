"""Whole simulated studies: N synthetic participants through the real protocol (docs/simulate.md).

`simulate_study` registers and assigns every participant with the lab's own functions (in code
order, in this process, so the allocation is the same whatever the worker count), then hands
the participants to worker processes. Each worker has its own engine, protocol, monitor and
response model; for each participant it runs every protocol session through the session
runner (``hcsf.study.runner.run_session``) on the virtual clock, with the embedded rig and a
synthetic driver of the participant's skill, and after each session stores the questionnaire
answers of the response model (``hcsf.study.responses``) with ``record_answers``. Every random
draw comes from ``(seed, participant number, session, purpose)``, so the recorded study is the
same for any number of workers. A participant whose simulation fails is reported by code; the
others go on.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from sqlalchemy import func, select

from hcsf.errors import HcsfError
from hcsf.protocol import Protocol, load_protocol
from hcsf.store import migrate
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.models import Participant
from hcsf.store.participants import add_participant
from hcsf.store.sessions import record_answers
from hcsf.store.studies import ensure_study
from hcsf.study.assignment import assign
from hcsf.study.responses import (
    ResponseModel,
    answer,
    draw_traits,
    experience_of,
    load_model,
)

ACTOR = "simulation"
CODE_FORMAT = "P{:03d}"
# Purposes of the random streams, the last word of each SeedSequence entropy.
_SKILLS, _ALLOCATION, _TRAITS, _RIG, _DRIVER, _ANSWERS = range(6)


class SimulationError(HcsfError):
    """A simulated study cannot start (a database that already holds participants, bad options)."""


@dataclass(frozen=True)
class Person:
    """One synthetic participant: number (1-based), code, skill."""

    number: int
    code: str
    skill: int


@dataclass
class Outcome:
    """What the simulation of one participant stored, or the error that stopped it."""

    code: str
    group: str = ""
    sessions: list[tuple[int, str, int, int]] = field(default_factory=list)
    """(session, status, steps, failures) of each run."""
    answers: int = 0
    error: str | None = None


@dataclass(frozen=True)
class SimulationConfig:
    """What `simulate_study` needs to rebuild everything in a worker (plain, picklable values)."""

    url: str
    protocol_dir: str | None
    seed: int = 0
    minutes_scale: float = 1.0
    model_path: str | None = None


def rng_for(seed: int, *words: int) -> np.random.Generator:
    """A generator of its own for (seed, participant, session, purpose): no stream shared."""
    return np.random.default_rng(np.random.SeedSequence([seed, *words]))


def seed_for(seed: int, *words: int) -> int:
    """A 31-bit seed for a component that takes an int (rig, driver, allocation); never 0."""
    return int(np.random.SeedSequence([seed, *words]).generate_state(1)[0] % (2**31 - 1)) + 1


def draw_people(protocol: Protocol, model: ResponseModel, n: int, seed: int) -> list[Person]:
    """`n` participants P001… with skills drawn from the protocol's skill scale."""
    levels = [level.level for level in protocol.skill_scale.levels]
    skills = rng_for(seed, 0, 0, _SKILLS).choice(levels, size=n, p=model.skill_weights)
    return [Person(i, CODE_FORMAT.format(i), int(k)) for i, k in enumerate(skills, start=1)]


def register(cfg: SimulationConfig, protocol: Protocol, people: list[Person]) -> dict[str, str]:
    """Create the database if needed, the study, and register and assign everyone: code → group.

    Refused when the study already has participants: a simulated study never mixes with another.
    """
    engine = make_engine(cfg.url)
    try:
        migrate.upgrade(engine)
        with transaction(engine) as s:
            seed = seed_for(cfg.seed, 0, 0, _ALLOCATION)
            study = ensure_study(s, protocol, ACTOR, allocation_seed=seed)
            count = s.scalar(select(func.count()).where(Participant.study_id == study.id))
            if count:
                raise SimulationError(
                    f"study {study.id!r} in this database already has {count} participants; "
                    "simulate a study into a new database (--db)"
                )
            groups = {}
            for p in people:
                add_participant(s, study.id, p.code, p.skill, ACTOR)
                groups[p.code] = assign(s, protocol, study, p.code, ACTOR).arm
        return groups
    finally:
        engine.dispose()


@dataclass(frozen=True)
class Prepared:
    """A registered and assigned simulated study, ready for its sessions."""

    cfg: SimulationConfig
    people: list[Person]
    groups: dict[str, str]


def prepare(cfg: SimulationConfig, n: int) -> Prepared:
    """Check the options, draw `n` participants and register and assign them (nothing driven yet)."""
    protocol, model = check_config(cfg, n)
    people = draw_people(protocol, model, n, cfg.seed)
    return Prepared(cfg, people, register(cfg, protocol, people))


def check_config(cfg: SimulationConfig, n: int) -> tuple[Protocol, ResponseModel]:
    """The protocol and response model of a study of `n`, or the option that is wrong."""
    if n < 1:
        raise SimulationError(f"--participants must be at least 1, got {n}")
    if not (cfg.minutes_scale > 0 and np.isfinite(cfg.minutes_scale)):
        raise SimulationError(f"--minutes-scale must be a positive number, got {cfg.minutes_scale}")
    protocol = load_protocol(cfg.protocol_dir)
    _check_sessions(protocol, cfg.minutes_scale)
    return protocol, _model(cfg, protocol)


def run_participants(
    prepared: Prepared,
    *,
    workers: int | None = None,
    on_done: Callable[[Outcome], None] | None = None,
) -> list[Outcome]:
    """Simulate every prepared participant; their outcomes in code order.

    ``workers`` processes (default: one per core, at most one per participant) each simulate
    whole participants; ``workers=1`` runs them in this process. ``on_done`` is called as each
    participant finishes (a progress bar).
    """
    people = prepared.people
    workers = min(workers or os.cpu_count() or 1, len(people))
    if workers < 1:
        raise SimulationError(f"--workers must be at least 1, got {workers}")
    outcomes: dict[str, Outcome] = {}

    def done(outcome: Outcome) -> None:
        outcome.group = prepared.groups[outcome.code]
        outcomes[outcome.code] = outcome
        if on_done is not None:
            on_done(outcome)

    if workers == 1:
        _init_worker(prepared.cfg)
        for person in people:
            done(simulate_participant(person))
    else:
        context = get_context("spawn")  # no fork of a process holding threads, torch or engines
        with ProcessPoolExecutor(workers, context, initializer=_init_worker,
                                 initargs=(prepared.cfg,)) as pool:  # fmt: skip
            futures = {pool.submit(simulate_participant, p): p for p in people}
            for future in as_completed(futures):
                person = futures[future]
                try:
                    done(future.result())
                except Exception as e:  # the worker process itself died
                    done(Outcome(person.code, error=f"worker failed: {type(e).__name__}: {e}"))
    return [outcomes[p.code] for p in people]


def simulate_study(
    cfg: SimulationConfig,
    n: int,
    *,
    workers: int | None = None,
    on_done: Callable[[Outcome], None] | None = None,
) -> list[Outcome]:
    """`prepare` and `run_participants`: a whole simulated study of `n` participants."""
    return run_participants(prepare(cfg, n), workers=workers, on_done=on_done)


def _check_sessions(protocol: Protocol, minutes_scale: float) -> None:
    """Refuse a scale that leaves a session no tick, before anything is written."""
    from hcsf.study.runner import RunnerError, session_ticks

    for number in protocol.session_numbers:
        try:
            session_ticks(protocol, number, minutes_scale)
        except RunnerError as e:
            raise SimulationError(f"--minutes-scale: {e}") from None


def _model(cfg: SimulationConfig, protocol: Protocol) -> ResponseModel:
    metrics = [m.id for m in protocol.questionnaire.metrics]
    return load_model(Path(cfg.model_path) if cfg.model_path else None, metrics)


# --- one worker ---------------------------------------------------------------------------------


@dataclass
class _Worker:
    cfg: SimulationConfig
    protocol: Protocol
    model: ResponseModel
    engine: object
    monitor: object
    track: object


_worker: _Worker | None = None


def _init_worker(cfg: SimulationConfig) -> None:
    """Build this process's engine, protocol, model, monitor and track once, for all its
    participants (the track's distance field takes seconds to build)."""
    global _worker
    import torch

    from hcsf.safety.loading import load_monitor
    from hcsf.sim.track_io import default_circuit

    torch.set_num_threads(1)  # one core per worker: the monitor's networks are small
    protocol = load_protocol(cfg.protocol_dir)
    track = default_circuit()
    _worker = _Worker(cfg, protocol, _model(cfg, protocol), make_engine(cfg.url),
                      load_monitor(track=track), track)  # fmt: skip


def release_worker() -> None:
    """Dispose of this process's worker (its engine): a process that runs study after study."""
    global _worker
    if _worker is not None:
        _worker.engine.dispose()  # type: ignore[attr-defined]
        _worker = None


def simulate_participant(person: Person) -> Outcome:
    """Every protocol session of `person` through the runner, each followed by its answers."""
    w = _worker
    if w is None:
        raise RuntimeError("simulate_participant runs in a worker set up by _init_worker")
    outcome = Outcome(person.code)
    try:
        metrics = [m.id for m in w.protocol.questionnaire.metrics]
        traits = draw_traits(w.model, metrics, rng_for(w.cfg.seed, person.number, 0, _TRAITS))
        for number in w.protocol.session_numbers:
            result = _drive(w, person, number)
            outcome.sessions.append((number, result.status, result.steps, result.failures))
            if result.status != "completed":
                outcome.error = f"session {number} ended {result.status}: {result.message}"
                break
            outcome.answers += _answer(w, person, number, result.run_id, traits)
    except Exception as e:  # one participant's failure never stops the others
        outcome.error = f"{type(e).__name__}: {e}"
    return outcome


def _drive(w: _Worker, person: Person, number: int):
    """Session `number` of `person` on the embedded rig and the virtual clock."""
    from hcsf.rig import EmbeddedRig, SyntheticInput
    from hcsf.study.clock import VirtualClock
    from hcsf.study.runner import run_session

    words = (person.number, number)
    rig = EmbeddedRig(w.track, seed=seed_for(w.cfg.seed, *words, _RIG))  # one track: its SDF once
    try:
        source = SyntheticInput.of_skill(
            rig, person.skill, session=number - 1, seed=seed_for(w.cfg.seed, *words, _DRIVER)
        )
        return run_session(
            w.engine, w.protocol, person.code, number, rig=rig, source=source,
            clock=VirtualClock(w.protocol.study.control_rate_hz), monitor=w.monitor, actor=ACTOR,
            minutes_scale=w.cfg.minutes_scale,
        )  # fmt: skip
    finally:
        rig.close()


def _answer(w: _Worker, person: Person, number: int, run_id: int, traits) -> int:
    """The questionnaire after session `number`, answered from what the run recorded."""
    with read_only(w.engine) as s:
        experience = experience_of(s, run_id, w.model)
    items = w.protocol.questionnaire.items_for(w.protocol.session(number).questionnaire)
    rng = rng_for(w.cfg.seed, person.number, number, _ANSWERS)
    ratings = answer(w.model, items, experience, traits, rng)
    with transaction(w.engine) as s:
        study = ensure_study(s, w.protocol, ACTOR)
        return record_answers(s, w.protocol, study, person.code, number, ratings)
