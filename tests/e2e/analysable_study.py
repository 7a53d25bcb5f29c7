"""Small simulated studies holding everything a study day can leave behind, made the platform's way.

A `Plan` names which sessions go wrong and how; `make_study` carries it out on a fresh SQLite
file with the platform's own functions: registration and assignment (``simulate.prepare``),
every session through the session runner (``run_session``) on the virtual clock with the
embedded rig and a synthetic driver, and the questionnaire answers of the response model.

- collisions: one participant's car starts overlapping the opponent (a start gap shorter than a
  car), so the rig reports a contact, the runner records it with a negative
  ``opponent_distance`` and resets the car;
- filter faults: one session's input source sends a non-number now and then (a loose
  connector); the filter refuses it and takes its safe path, recorded in ``fault``;
- paused: the experimenter pauses one session through its ``SessionControl`` and resumes it;
- aborted: the experimenter aborts one through its ``SessionControl``;
- interrupted: one session's runner is a forked process that dies (``os._exit``) while the
  session is paused; its run stays ``running`` until the store's ``sweep_orphans`` marks it
  ``interrupted`` (the next session's start, or at the end when ``Plan.swept``), else the export
  shows it ``running``, as an export taken mid-session does;
- unfinished: after one completed session only some items are answered, tap by tap
  (``save_answer``, the tablet's path), and the questionnaire is never finished.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import Engine

from hcsf.protocol import Protocol
from hcsf.rig import EmbeddedRig, SyntheticInput
from hcsf.rig.base import InputSource
from hcsf.safety.monitor import SafetyMonitor
from hcsf.sim.core import CoreConfig
from hcsf.sim.track import Track
from hcsf.store.answers import save_answer
from hcsf.store.db import make_engine, read_only, transaction
from hcsf.store.run_lock import sweep_orphans
from hcsf.store.sessions import record_answers
from hcsf.store.studies import ensure_study
from hcsf.study.clock import VirtualClock
from hcsf.study.control import SessionControl
from hcsf.study.responses import answer, draw_traits, experience_of, load_model
from hcsf.study.runner import Progress, RunResult, run_session
from hcsf.study.simulate import Person, SimulationConfig, prepare, rng_for, seed_for

ACTOR = "simulation"
SCALE = 0.01
"""Session lengths × this: 3 s, 6 s and 3 s of the shipped protocol (90, 180, 90 ticks)."""
CONTACT_GAP_M = (4.0, 4.2)
"""The opponent's start gap (m, centre ahead of centre) of the car that starts in contact."""
GLITCH_EVERY = 17
"""The glitching source sends a non-number every this many reads."""

Pair = tuple[int, int]
"""(participant number from 1, session number)."""


@dataclass(frozen=True)
class Plan:
    """What goes wrong in one small simulated study (participant numbers from 1)."""

    seed: int
    participants: int
    paused: Pair
    aborted: Pair
    interrupted: Pair
    unfinished: Pair
    faulty: Pair
    contact: int
    swept: bool = True


@dataclass
class Made:
    """A study made from a plan: its database URL and the outcome of each session driven."""

    url: str
    results: dict[Pair, RunResult]
    answers: dict[Pair, tuple[int, int]]
    """(answered, asked) of each questionnaire answered."""


class GlitchingInput:
    """An input source that sends NaN on every ``every``-th read (a loose connector)."""

    def __init__(self, source: InputSource, every: int = GLITCH_EVERY) -> None:
        self.source, self.every, self.reads = source, every, 0

    def read(self) -> NDArray[np.float64]:
        self.reads += 1
        if self.reads % self.every == 0:
            return np.full(3, np.nan)
        return self.source.read()

    def reset(self) -> None:
        self.source.reset()


def pause_once(control: SessionControl) -> Callable[[Progress], None]:
    """A progress callback that pauses the session after its first second and resumes it."""

    def progress(p: Progress) -> None:
        if p.status == "running" and p.t >= 1.0 and control.pauses == 0:
            control.pause()
        elif p.status == "paused":
            control.resume()

    return progress


def abort_after_a_second(control: SessionControl) -> Callable[[Progress], None]:
    """A progress callback that aborts the session after its first second."""

    def progress(p: Progress) -> None:
        if p.status == "running" and p.t >= 1.0:
            control.abort()

    return progress


def die_while_paused(control: SessionControl) -> Callable[[Progress], None]:
    """A progress callback that pauses after a second and then ends the process at once (a
    runner killed while paused), once the pause has handed its steps to the writer."""
    reports = 0

    def progress(p: Progress) -> None:
        nonlocal reports
        if p.status == "running" and p.t >= 1.0:
            control.pause()
        elif p.status == "paused":
            reports += 1
            if reports == 2:  # a second has passed on the wall: the writer has stored them
                os._exit(0)

    return progress


class Studio:
    """What every study needs once per process: protocol, track, monitor, response model."""

    def __init__(self, protocol: Protocol, track: Track, monitor: SafetyMonitor) -> None:
        self.protocol, self.track, self.monitor = protocol, track, monitor
        self.model = load_model(None, [m.id for m in protocol.questionnaire.metrics])

    def make_study(self, plan: Plan, folder: Path) -> Made:
        """Register, assign and drive ``plan``'s study into ``folder/study.sqlite``."""
        url = f"sqlite:///{folder / 'study.sqlite'}"
        cfg = SimulationConfig(url, None, seed=plan.seed, minutes_scale=SCALE)
        prepared = prepare(cfg, plan.participants)
        engine = make_engine(url)
        made = Made(url, {}, {})
        try:
            for person in prepared.people:
                metrics = [m.id for m in self.protocol.questionnaire.metrics]
                traits = draw_traits(self.model, metrics, rng_for(plan.seed, person.number, 0, 2))
                for number in self.protocol.session_numbers:
                    pair = (person.number, number)
                    if pair == plan.interrupted:
                        self._die_in_a_child(engine, plan, person, number)
                        continue
                    result = self._drive(engine, plan, person, number)
                    made.results[pair] = result
                    if result.status == "completed":
                        made.answers[pair] = self._answer(engine, plan, person, number, traits,
                                                          result.run_id)  # fmt: skip
            if plan.swept:
                sweep_orphans(engine, self.protocol.study.id, ACTOR, self.hz)
        finally:
            engine.dispose()
        return made

    @property
    def hz(self) -> float:
        return float(self.protocol.study.control_rate_hz)

    def _rig(self, plan: Plan, person: Person, number: int) -> EmbeddedRig:
        gap = CONTACT_GAP_M if person.number == plan.contact else CoreConfig().opponent_start_gap
        config = CoreConfig(max_episode_steps=None, opponent_start_gap=gap)
        return EmbeddedRig(self.track, seed=seed_for(plan.seed, person.number, number, 3),
                           config=config)  # fmt: skip

    def _drive(
        self,
        engine: Engine,
        plan: Plan,
        person: Person,
        number: int,
        script=None,
    ) -> RunResult:
        """One session through the runner, scripted as the plan says."""
        pair = (person.number, number)
        control = SessionControl()
        if script is None:
            script = {plan.paused: pause_once, plan.aborted: abort_after_a_second}.get(pair)
        rig = self._rig(plan, person, number)
        try:
            source = SyntheticInput.of_skill(rig, person.skill, session=number - 1,
                                             seed=seed_for(plan.seed, person.number, number, 4))  # fmt: skip
            if pair == plan.faulty:
                source = GlitchingInput(source)
            return run_session(
                engine, self.protocol, person.code, number, rig=rig, source=source,
                clock=VirtualClock(self.hz), monitor=self.monitor, actor=ACTOR,
                minutes_scale=SCALE, control=control,
                progress=script(control) if script else None,
            )  # fmt: skip
        finally:
            rig.close()

    def _die_in_a_child(self, engine: Engine, plan: Plan, person: Person, number: int) -> None:
        """Run the session in a forked process whose runner dies while the session is paused."""
        engine.dispose()  # the child opens connections of its own
        pid = os.fork()
        if pid == 0:  # the child: never returns
            try:
                child = make_engine(engine.url)
                self._drive(child, plan, person, number, script=die_while_paused)
            finally:
                os._exit(3)  # the session ended without the runner dying: the test fails
        _, status = os.waitpid(pid, 0)
        if not (os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0):
            raise AssertionError(f"the runner of {person.code} session {number} did not die paused")

    def _answer(
        self, engine: Engine, plan: Plan, person: Person, number: int, traits, run_id: int
    ) -> tuple[int, int]:
        """The questionnaire after a completed session: the whole page, or (unfinished) some
        of its items tapped one by one and never finished. Returns (answered, asked)."""
        with read_only(engine) as s:
            experience = experience_of(s, run_id, self.model)
        items = self.protocol.questionnaire.items_for(self.protocol.session(number).questionnaire)
        ratings = answer(self.model, items, experience, traits,
                         rng_for(plan.seed, person.number, number, 5))  # fmt: skip
        with transaction(engine) as s:
            study = ensure_study(s, self.protocol, ACTOR)
            if (person.number, number) != plan.unfinished:
                record_answers(s, self.protocol, study, person.code, number, ratings)
                return len(ratings), len(items)
            tapped = list(ratings.items())[: max(1, len(ratings) // 2)]
            for item, rating in tapped:
                save_answer(s, self.protocol, study.id, person.code, number, item, rating,
                            None, ACTOR)  # fmt: skip
            return len(tapped), len(items)
