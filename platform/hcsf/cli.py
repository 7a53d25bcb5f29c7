"""The `hcsf` command line: the composition root; nothing else imports it.

Each command parses its arguments, takes settings, protocol and engine from the
`AppContext` the global options built, calls one function of the packages and prints.
Every error is one line on stderr with exit code 2, and a command that fails changes
nothing in the database (one transaction per command).

Each command imports what it uses inside its own body: `hcsf --help` loads typer alone,
and `hcsf assign` does not pay for the analysis, the simulator or torch
(docs/benchmarks.md, "CLI start").
"""

from __future__ import annotations

import gc
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from typer.core import TyperGroup, TyperOption

from hcsf import __version__
from hcsf.errors import HcsfError

if TYPE_CHECKING:
    from hcsf.context import AppContext
    from hcsf.safety.monitor import SafetyMonitor
    from hcsf.sim.track import Track

try:  # typer ≥ 0.20 carries its own copy of click
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - older typer on plain click
    from click import exceptions as click_exceptions


class _GroupOption(TyperOption):
    """An option of a group (`hcsf`'s global options, all text, and each group's --help).

    click processes a group's options before its command's own, so `hcsf COMMAND --help`
    processes them too, and typer (0.2x) builds a pydantic TypeAdapter for each before it
    coerces the value: every command's help page would import pydantic (0.3–0.4 s) only to
    get back what was given. None (not given) and a text are what that coercion returns for
    them, so they are passed on as they are; any other value goes through typer.
    """

    def process_value(self, ctx: typer.Context, value: object) -> object:
        if value is not None and not isinstance(value, str):
            return super().process_value(ctx, value)
        if self.required and value is None:
            raise click_exceptions.MissingParameter(ctx=ctx, param=self)
        return value if self.callback is None else self.callback(ctx, self, value)


class _Group(TyperGroup):
    """`hcsf` and its command groups (`hcsf db`, …), whose own options are `_GroupOption`s."""

    def __init__(self, **attrs: object) -> None:
        super().__init__(**attrs)
        for param in self.params:
            _as_group_option(param)

    def get_help_option(self, ctx: typer.Context) -> TyperOption | None:
        return _as_group_option(super().get_help_option(ctx))


def _as_group_option(param: object) -> TyperOption | None:
    """``param`` made a `_GroupOption` when it is a plain TyperOption (the class is all that
    changes: typer builds a group's options itself, with no hook for their class)."""
    if type(param) is TyperOption:
        param.__class__ = _GroupOption
    return param


app = typer.Typer(
    cls=_Group,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="HCSF Study: run the human-centered safety filter user study end to end.",
)
db_app = typer.Typer(
    cls=_Group, no_args_is_help=True, help="Create, upgrade and inspect the study database."
)
participant_app = typer.Typer(
    cls=_Group, no_args_is_help=True, help="Register and list participants."
)
protocol_app = typer.Typer(
    cls=_Group, no_args_is_help=True, help="Validate and show the study protocol."
)
audit_app = typer.Typer(cls=_Group, no_args_is_help=True, help="Read and verify the audit trail.")
track_app = typer.Typer(
    cls=_Group, no_args_is_help=True, help="Race tracks: load, validate, summarise."
)
user_app = typer.Typer(
    cls=_Group, no_args_is_help=True, help="Experimenter accounts for the dashboard."
)
session_app = typer.Typer(cls=_Group, no_args_is_help=True, help="Drive and list study sessions.")
app.add_typer(db_app, name="db")
app.add_typer(participant_app, name="participant")
app.add_typer(protocol_app, name="protocol")
app.add_typer(audit_app, name="audit")
app.add_typer(track_app, name="track")
app.add_typer(user_app, name="user")
app.add_typer(session_app, name="session")


class _Invocation:
    """One run of the app: its global options, and the AppContext built from them on first
    use (main() reads it back to name the database in an error).

    Built on first use because click runs the group's callback before a command's own
    options are parsed: `hcsf analyze --help` would otherwise pay for pydantic and the
    settings (about half a second) to print a page of text.
    """

    options: tuple[str | None, Path | None, str | None] = (None, None, None)
    app: AppContext | None = None

    def context(self) -> AppContext:
        """The AppContext of the global options, built the first time it is asked for."""
        if self.app is None:
            from hcsf.context import AppContext, settings_from

            self.app = AppContext(settings_from(*self.options))
        return self.app

    def close(self) -> None:
        """Release the AppContext's engine, if one was built."""
        if self.app is not None:
            self.app.close()


def _app(ctx: typer.Context) -> AppContext:
    """The AppContext of this invocation's global options (settings read on first use)."""
    return ctx.ensure_object(_Invocation).context()


@app.callback()
def main_options(
    ctx: typer.Context,
    database_url: str = typer.Option(
        None,
        "--db",
        envvar="HCSF_DATABASE_URL",
        help="Database URL (default: SQLite in the data dir).",
    ),
    protocol_dir: str = typer.Option(
        None,
        "--protocol",
        envvar="HCSF_PROTOCOL_DIR",
        metavar="<path>",
        help="Folder holding protocol.toml.",
    ),
    operator: str = typer.Option(None, "--operator", envvar="HCSF_OPERATOR", help="Who is acting."),
) -> None:
    """HCSF Study platform."""
    invocation = ctx.ensure_object(_Invocation)
    protocol = Path(protocol_dir) if protocol_dir is not None else None
    invocation.options = (database_url, protocol, operator)
    ctx.call_on_close(invocation.close)


@app.command()
def version() -> None:
    """Print the installed version."""
    typer.echo(__version__)


# --- database ---------------------------------------------------------------------------------


@db_app.command("upgrade")
def db_upgrade(
    ctx: typer.Context, revision: str = typer.Argument("head", help="Target revision.")
) -> None:
    """Create the database or upgrade it to REVISION, keeping every row."""
    from hcsf.store import migrate

    c = _app(ctx)
    before = migrate.current_revision(c.engine)
    migrate.upgrade(c.engine, revision)
    after = migrate.current_revision(c.engine)
    typer.echo(f"database {c.engine.url.render_as_string(hide_password=True)}: {before} -> {after}")


@db_app.command("downgrade")
def db_downgrade(
    ctx: typer.Context,
    revision: str = typer.Argument("-1", help="Target revision ('base' empties it)."),
    yes: bool = typer.Option(False, "--yes", help="Go ahead even if the step deletes rows."),
) -> None:
    """Step the schema down to REVISION (a SQLite file is backed up first).

    A step that would delete rows is refused without --yes, naming the tables and rows.
    """
    from hcsf.store import migrate

    c = _app(ctx)
    migrate.require_exists(c.engine)
    before = migrate.current_revision(c.engine)
    backup = migrate.downgrade(c.engine, revision, confirm=yes)
    after = migrate.current_revision(c.engine)
    typer.echo(f"database: {before} -> {after}" + (f" (backup: {backup})" if backup else ""))


@db_app.command("current")
def db_current(ctx: typer.Context) -> None:
    """Print the database's revision and the newest one this version knows."""
    from hcsf.store import migrate

    c = _app(ctx)
    migrate.require_exists(c.engine)
    typer.echo(f"current: {migrate.current_revision(c.engine)}  head: {migrate.head_revision()}")


# --- protocol ---------------------------------------------------------------------------------


@protocol_app.command("check")
def protocol_check(ctx: typer.Context) -> None:
    """Load and validate the protocol in use; print a one-line summary with its fingerprint."""
    from hcsf.protocol import fingerprint

    p = _app(ctx).protocol
    sessions = ", ".join(f"{s.number}: {s.duration_min:g} min {s.condition}" for s in p.sessions)
    typer.echo(
        f"protocol {p.study.id} ok: conditions {', '.join(p.condition_codes)}; sessions {sessions}; "
        f"{len(p.questionnaire.items)} items; fingerprint {fingerprint(p.sha256())} "
        f"(from {p.source})"
    )


@protocol_app.command("show")
def protocol_show(
    ctx: typer.Context,
    as_json: bool = typer.Option(False, "--json", help="Print only the protocol's JSON."),
) -> None:
    """Say which protocol is in use (where from, its fingerprint, the study's pin), then print
    it as JSON."""
    import json

    in_use = _app(ctx).protocol_in_use
    if not as_json:
        typer.echo(in_use.describe())
    typer.echo(json.dumps(in_use.protocol.to_json(), indent=2))


@protocol_app.command("adopt")
def protocol_adopt(
    ctx: typer.Context,
    directory: Path = typer.Argument(..., help="The protocol folder to pin the study to."),
    yes: bool = typer.Option(False, "--yes", help="Go ahead: the study's protocol changes."),
) -> None:
    """Pin the study to the protocol in DIRECTORY, participants or not (an audit row names the
    old and new fingerprints, the folder and who). Without --yes it says what would change and
    changes nothing; a folder that fails validation never replaces the pinned protocol."""
    from hcsf.protocol import fingerprint, load_protocol
    from hcsf.store.db import transaction
    from hcsf.store.studies import adopt_protocol

    c = _app(ctx)
    protocol = load_protocol(directory)  # validated before the database is touched
    with transaction(c.ready_engine()) as s:
        done = adopt_protocol(s, protocol, c.settings.operator)
        was = (
            "a new study"
            if done.old_sha256 is None
            else f"protocol {fingerprint(done.old_sha256)} (from {done.old_source})"
        )
        now = f"protocol {fingerprint(done.new_sha256)} (from {done.new_source})"
        if done.changed and not yes:
            raise HcsfError(
                f"adopting {directory} would pin study {done.study_id!r} ({done.participants} "
                f"participants) to {now} in place of {was}; nothing was changed; rerun with "
                "--yes to go ahead"
            )
    if not done.changed:
        typer.echo(f"study {done.study_id} is pinned to {was} already; nothing changed")
    else:
        typer.echo(f"study {done.study_id} ({done.participants} participants) now pinned to "
                   f"{now}, in place of {was}")  # fmt: skip


# --- participants and assignment --------------------------------------------------------------


@participant_app.command("add")
def participant_add(
    ctx: typer.Context,
    code: str = typer.Argument(..., help="Pseudonymous code, e.g. P001."),
    skill: int = typer.Option(..., "--skill", help="Driving experience, 1–5 (paper's scale)."),
) -> None:
    """Register a participant with a pseudonymous CODE and a skill level."""
    from hcsf.store.db import transaction
    from hcsf.store.participants import add_participant
    from hcsf.store.studies import ensure_study

    c = _app(ctx)
    engine = c.ready_engine()
    with transaction(engine) as s:
        study = ensure_study(s, c.protocol, c.settings.operator)
        add_participant(s, study.id, code, skill, c.settings.operator)
    typer.echo(f"registered {code} (skill {skill}) in study {c.protocol.study.id}")


@participant_app.command("list")
def participant_list(ctx: typer.Context) -> None:
    """List participants with their skill and group."""
    from hcsf.store.db import read_only
    from hcsf.store.participants import list_participants

    c = _app(ctx)
    with read_only(c.ready_engine()) as s:
        rows = list_participants(s, c.protocol.study.id)
    typer.echo(f"{'code':<12}{'skill':>6}  {'group':<12}registered")
    for r in rows:
        typer.echo(f"{r.code:<12}{r.skill:>6}  {r.group or '-':<12}{r.registered_at}")
    typer.echo(f"{len(rows)} participants")


@app.command("assign")
def assign_command(
    ctx: typer.Context,
    code: str = typer.Argument(..., help="The participant's code."),
    override_arm: str = typer.Option(None, "--override", help="Put the participant in this group."),
    reason: str = typer.Option(None, "--reason", help="Why (required with --override)."),
) -> None:
    """Allocate participant CODE to a group (concealed minimization), or override by hand."""
    from hcsf.store.db import transaction
    from hcsf.store.studies import ensure_study
    from hcsf.study.assignment import assign, override

    c = _app(ctx)
    engine = c.ready_engine()
    with transaction(engine) as s:
        study = ensure_study(s, c.protocol, c.settings.operator)
        if override_arm is None:
            if reason is not None:
                raise HcsfError("--reason applies only with --override")
            row = assign(s, c.protocol, study, code, c.settings.operator)
        else:
            row = override(
                s, c.protocol, study, code, override_arm, reason or "", c.settings.operator
            )
    label = c.protocol.condition(row.arm).label
    typer.echo(f"{code} -> {row.arm} ({label})" + (" [override]" if row.kind == "override" else ""))


@app.command("balance")
def balance_command(ctx: typer.Context) -> None:
    """Print the paper's Table I: n and skill per group, one-way ANOVA and Tukey HSD."""
    from hcsf.store.db import read_only
    from hcsf.study.balance import balance_labels, format_balance, study_balance

    c = _app(ctx)
    with read_only(c.ready_engine()) as s:
        table = study_balance(s, c.protocol)
    typer.echo(format_balance(table, balance_labels(c.protocol)))


# --- sessions ---------------------------------------------------------------------------------

RIG_KINDS = ("embedded", "assetto-corsa")


def _synthetic_skill(driver: str | None) -> int:
    """``synthetic:3`` → 3; no driver is refused: the command line has no live input source."""
    if driver is None:
        raise HcsfError(
            "no live input source is available from the command line (a person drives through "
            "the browser drive view); pass --driver synthetic:SKILL to drive the live loop with "
            "a synthetic driver"
        )
    level = _synthetic_level(driver)
    if level is None:
        raise HcsfError(f"--driver must be synthetic:SKILL with SKILL 1-5, got {driver!r}")
    return level


def _synthetic_level(driver: str) -> int | None:
    """``synthetic:3`` → 3; anything else → None (the caller names the option)."""
    kind, _, level = driver.partition(":")
    return int(level) if kind == "synthetic" and level in {"1", "2", "3", "4", "5"} else None


@session_app.command("run")
def session_run(
    ctx: typer.Context,
    code: str = typer.Argument(..., help="The participant's code."),
    number: int = typer.Argument(..., help="The protocol's session number (1, 2, 3)."),
    rig_kind: str = typer.Option("embedded", "--rig", help="embedded or assetto-corsa."),
    driver: str = typer.Option(
        None, "--driver", help="synthetic:SKILL (1-5): a synthetic driver instead of a person."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of the embedded rig and synthetic driver."),
    minutes_scale: float = typer.Option(
        1.0, "--minutes-scale", help="Scale the protocol's duration (a shortened trial run)."
    ),
    countdown: float = typer.Option(5.0, "--countdown", help="Seconds counted down first."),
    ac_host: str = typer.Option("127.0.0.1", "--ac-host", help="Assetto Corsa plugin's host."),
    ac_track: Path = typer.Option(
        None, "--ac-track", help="Assetto Corsa: the track file (default: the plugin's track)."
    ),
    monitor: Path = typer.Option(
        None, "--monitor", help="Monitor file; default: the monitor shipped with the package."
    ),
) -> None:
    """Drive session N of participant CODE on the wall clock at the protocol's rate.

    Ctrl-C or SIGTERM stops the session (status aborted, its data kept, exit 1). A rig that
    stops answering pauses it and it resumes by itself once the rig answers again.
    """
    from hcsf.rig import SyntheticInput
    from hcsf.store.run_lock import sweep_orphans
    from hcsf.study.clock import WallClock
    from hcsf.study.control import SessionControl
    from hcsf.study.runner import check_can_start, run_session

    if rig_kind not in RIG_KINDS:
        raise HcsfError(f"--rig must be one of {', '.join(RIG_KINDS)}, got {rig_kind!r}")
    skill = _synthetic_skill(driver)
    if not (minutes_scale > 0 and countdown >= 0):
        raise HcsfError("--minutes-scale must be > 0 and --countdown >= 0")
    c = _app(ctx)
    engine = c.ready_engine()
    rate = c.protocol.study.control_rate_hz
    for run_id in sweep_orphans(engine, c.protocol.study.id, c.settings.operator, rate):
        typer.echo(f"session run {run_id} had no runner any more: marked interrupted", err=True)
    condition = check_can_start(engine, c.protocol, code, number)  # before touching a rig
    rig = _open_rig(rig_kind, seed, ac_host, ac_track)
    try:
        safety = _session_monitor(monitor, rig.track, c.protocol.condition(condition).filter)
        source = SyntheticInput.of_skill(rig, skill, session=number - 1, seed=seed)
        control = SessionControl()
        line = _ProgressLine(f"session {number} {code} [{condition}]", sys.stderr)
        _resume_on_enter(control)
        try:
            with _stopped_by_signals(control):
                result = run_session(
                    engine, c.protocol, code, number, rig=rig, source=source,
                    clock=WallClock(c.protocol.study.control_rate_hz), monitor=safety,
                    actor=c.settings.operator, minutes_scale=minutes_scale, control=control,
                    progress=line, countdown_s=countdown,
                )  # fmt: skip
        finally:
            line.end()
    finally:
        rig.close()
    typer.echo(
        f"session {number} of {code} ({result.condition}) {result.status}: "
        f"{result.duration_s:.1f} s, {result.steps} steps, {result.laps} laps, "
        f"{result.failures} failures, {result.interventions} interventions, "
        f"{result.late_ticks} late ticks (run {result.run_id})"
        + (f"; {result.message}" if result.message else "")
        + (f"; {result.steps} steps kept" if result.status != "completed" else "")
    )
    if result.status != "completed":
        raise typer.Exit(1)


STOP_SIGNALS = {"SIGINT": "Ctrl-C", "SIGTERM": "SIGTERM"}
"""The signals that stop a running session (SIGTERM: what `kill` and `systemctl stop` send)."""


@contextmanager
def _stopped_by_signals(control) -> Iterator[None]:
    """While the block runs, SIGINT and SIGTERM abort ``control``'s session after the current
    tick ("stopped by the operator"), so that it is closed with its data; the previous handlers
    come back after."""
    import signal

    def stop(signum: int, _frame: object) -> None:
        name = STOP_SIGNALS.get(signal.Signals(signum).name, signal.Signals(signum).name)
        control.abort(f"stopped by the operator ({name})")

    previous = {name: signal.signal(getattr(signal, name), stop) for name in STOP_SIGNALS}
    try:
        yield
    finally:
        for name, handler in previous.items():
            signal.signal(getattr(signal, name), handler)


def _open_rig(kind: str, seed: int, ac_host: str, ac_track: Path | None = None):
    """The rig of ``--rig``; a rig that cannot be reached is one clear error."""
    from hcsf.rig import AcConfig, AssettoCorsaRig, EmbeddedRig, RigError
    from hcsf.sim.track_io import TrackFileError, load_track

    if kind == "embedded":
        return EmbeddedRig(seed=seed)
    try:
        track = None if ac_track is None else load_track(ac_track)
        return AssettoCorsaRig(AcConfig(host=ac_host), track=track)
    except (RigError, TrackFileError) as exc:
        raise HcsfError(f"Assetto Corsa rig: {exc}") from None


class _ProgressLine:
    """The running session's progress: one line rewritten in place on a terminal, else a plain
    line every ten seconds of driving (and at every change of state)."""

    def __init__(self, prefix: str, stream) -> None:
        self.prefix, self.stream = prefix, stream
        self.tty = stream.isatty()
        self._last_t: float | None = None
        self._last_status = ""
        self._width = 0

    def __call__(self, p) -> None:
        left = round(p.time_left)
        if p.status == "countdown":
            text = f"{self.prefix} starts in {p.message} s"
        else:
            text = (
                f"{self.prefix} {p.status} {left // 60:02d}:{left % 60:02d} left, {p.laps} laps, "
                f"{p.failures} failures, {p.interventions} interventions"
                + (f", {p.late_ticks} late ticks" if p.late_ticks else "")
                + (f" - {p.message}" if p.message and p.status == "paused" else "")
            )
        if self.tty:
            self.stream.write("\r" + text.ljust(self._width))
            self._width = len(text)
            self.stream.flush()
            return
        changed = p.status != self._last_status
        if changed or (p.status == "running" and p.t - (self._last_t or 0.0) >= 10.0):
            if not (p.status == "paused" and not changed):
                self.stream.write(text + "\n")
                self.stream.flush()
            self._last_t, self._last_status = p.t, p.status

    def end(self) -> None:
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()


def _resume_on_enter(control) -> None:
    """On a terminal, Enter resumes a paused session (a daemon thread reading stdin)."""
    import threading

    if not sys.stdin.isatty():
        return

    def read() -> None:
        for _ in sys.stdin:
            if control.paused:
                control.resume()

    threading.Thread(target=read, name="hcsf-session-keys", daemon=True).start()


@session_app.command("list")
def session_list(ctx: typer.Context) -> None:
    """List the study's session runs: status, condition, steps recorded, driven time."""
    from hcsf.store.db import read_only
    from hcsf.store.run_lock import is_orphan
    from hcsf.store.runs import list_runs

    c = _app(ctx)
    engine = c.ready_engine()
    with read_only(engine) as s:
        rows = list_runs(s, c.protocol.study.id)
    typer.echo(
        f"{'run':>5}  {'code':<12}{'session':>7}  {'condition':<12}{'status':<13}{'rig':<15}"
        f"{'steps':>8}{'driven':>10}  started"
    )
    orphans = 0
    for r in rows:
        status = r.status
        if status == "running" and is_orphan(engine, r.id):
            status, orphans = "running*", orphans + 1
        driven = "-" if r.duration_s is None else f"{r.duration_s:.1f} s"
        typer.echo(
            f"{r.id:>5}  {r.code:<12}{r.session:>7}  {r.condition:<12}{status:<13}{r.rig:<15}"
            f"{r.steps:>8}{driven:>10}  {r.started_at.isoformat(timespec='seconds')}"
        )
    typer.echo(f"{len(rows)} session runs")
    if orphans:
        typer.echo(
            "* no runner holds this run any more (its process died): `hcsf serve` (within "
            "seconds) or the next session start marks it interrupted, keeping its steps"
        )


# --- tracks -----------------------------------------------------------------------------------


@track_app.command("info")
def track_info(
    file: Path = typer.Argument(
        None, help="TUMFTM or assetto_corsa_gym CSV; default: the built-in circuit."
    ),
    reference: Path = typer.Option(
        None, "--reference", help="Racing-line file (x_m,y_m or pos_x,pos_y)."
    ),
) -> None:
    """Validate a track and print its length, widths, corners and an expert lap."""
    from hcsf.sim.info import describe_track
    from hcsf.sim.track_io import TrackFileError, default_circuit, load_track

    try:
        track = default_circuit() if file is None else load_track(file, reference)
    except TrackFileError as e:
        raise HcsfError(str(e)) from None
    for line in describe_track(track).lines():
        typer.echo(line)


# --- audit and export -------------------------------------------------------------------------


@audit_app.command("log")
def audit_log(
    ctx: typer.Context, limit: int = typer.Option(50, help="How many of the newest rows.")
) -> None:
    """Print the newest audit rows."""
    from sqlalchemy import select

    from hcsf.store.db import read_only
    from hcsf.store.models import AuditLog

    c = _app(ctx)
    with read_only(c.ready_engine()) as s:
        rows = s.scalars(select(AuditLog).order_by(AuditLog.id.desc()).limit(limit)).all()
    for r in reversed(rows):
        typer.echo(
            f"{r.id:>6} {r.at.isoformat(timespec='seconds')} {r.actor:<14} {r.action:<20} {r.detail}"
        )


@audit_app.command("verify")
def audit_verify(ctx: typer.Context) -> None:
    """Replay every allocation from the stored seed, match assignments with their audit rows,
    and report every disagreement."""
    from hcsf.store.db import read_only
    from hcsf.store.models import Study
    from hcsf.study.assignment import verify_allocations

    c = _app(ctx)
    with read_only(c.ready_engine()) as s:
        study = s.get(Study, c.protocol.study.id)
        problems = verify_allocations(s, c.protocol, study) if study else []
    for problem in problems:
        typer.echo(problem, err=True)
    if problems:
        raise HcsfError(f"audit verify found {len(problems)} problems (listed above)")
    typer.echo("every allocation replays from the stored seed and matches its audit row")


@app.command("export")
def export_command(
    ctx: typer.Context, directory: Path = typer.Argument(..., help="A new folder to write.")
) -> None:
    """Write the study to DIRECTORY in the export format (docs/data-format.md)."""
    from hcsf.store.export import export_study

    c = _app(ctx)
    summary = export_study(c.ready_engine(), c.protocol.study.id, directory, c.settings.operator)
    for leftover in summary.removed:
        typer.echo(
            f"removed {leftover}: an unfinished export, left by an export that was stopped before it finished"
        )
    typer.echo(
        f"exported {summary.participants} participants, {summary.sessions} sessions, "
        f"{summary.steps} steps, {summary.events} events, {summary.responses} responses to {summary.path}"
    )


@app.command("analyze")
def analyze_command(
    ctx: typer.Context,
    export_dir: Path = typer.Argument(None, help="Export folder (docs/data-format.md)."),
    out: Path = typer.Option(..., "--out", help="Report folder to write."),
    from_db: bool = typer.Option(False, "--from-db", help="Analyse the study database instead."),
    no_static: bool = typer.Option(False, "--no-static", help="Skip PNG/SVG export."),
    ss_type: int = typer.Option(3, "--ss-type", help="Mixed ANOVA sums of squares: 3 or 2."),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Analyse a study: statistics, tables, figures and index.html (docs/analysis.md)."""
    import tempfile

    from hcsf_analysis.export_folder import ExportError, check_export_folder
    from hcsf_analysis.folder import ReportFolderError, check_target

    if ss_type not in (2, 3):
        raise HcsfError(f"--ss-type must be 2 or 3, got {ss_type}")
    if (export_dir is None) == (not from_db):
        raise HcsfError("give either EXPORT_DIR or --from-db")
    try:  # before the analysis's imports (seconds): a wrong path is refused at once
        check_target(out, export_dir)
        if export_dir is not None:
            check_export_folder(export_dir)
    except (ExportError, ReportFolderError) as e:
        raise HcsfError(str(e)) from None

    from hcsf_analysis.procedure import ProcedureConfig
    from hcsf_analysis.report import ReportConfig
    from hcsf_analysis.report import analyze as run_analysis

    cfg = ReportConfig(
        static=not no_static,
        progress=not quiet,
        procedure=ProcedureConfig(ss_type=ss_type),
        source="study database" if from_db else None,
        software={"hcsf": __version__},
    )
    with tempfile.TemporaryDirectory(prefix="hcsf-analyze-") as tmp:
        try:
            if from_db:
                from hcsf.store.export import export_study

                c = _app(ctx)
                export_dir = export_study(c.ready_engine(), c.protocol.study.id,
                                          Path(tmp) / "export", c.settings.operator).path  # fmt: skip
            result = run_analysis(export_dir, out, cfg)
        except (ExportError, ReportFolderError) as e:
            raise HcsfError(str(e)) from None
    for hypothesis, verdict in result.hypotheses.items():
        typer.echo(f"{hypothesis}: {verdict}")
    typer.echo(
        f"{len(result.records)} tests, {len(result.figures)} figures, "
        f"{len(result.notes)} notes -> {result.folder / 'index.html'}"
    )


@app.command("demo")
def demo_command(
    ctx: typer.Context,
    participants: int = typer.Option(83, help="How many participants to register."),
    seed: int = typer.Option(0, help="Seed of the simulated skill levels."),
) -> None:
    """Run a demo study on a fresh database of its own: register, assign, balance, export."""
    from datetime import UTC, datetime

    from hcsf.store.db import make_engine
    from hcsf.study.balance import balance_labels, format_balance
    from hcsf.study.demo import run_demo

    c = _app(ctx)
    folder = c.settings.data_dir / "demo" / datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    engine = make_engine(f"sqlite:///{folder / 'study.sqlite'}")
    result = run_demo(engine, c.protocol, folder / "export", n=participants, seed=seed)
    typer.echo(f"demo study database: {folder / 'study.sqlite'}")
    typer.echo(format_balance(result.balance, balance_labels(c.protocol)))
    typer.echo(f"export: {result.export.path} ({result.export.participants} participants)")
    typer.echo(
        f"inspect it with: HCSF_DATABASE_URL=sqlite:///{folder / 'study.sqlite'} hcsf participant list"
    )


@app.command("simulate-study")
def simulate_study_command(
    ctx: typer.Context,
    participants: int = typer.Option(
        ..., "--participants", help="How many synthetic participants."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of everything drawn (same seed, same study)."),
    minutes_scale: float = typer.Option(
        1.0, "--minutes-scale", help="Session lengths × this (0.1: 30 s, 60 s, 30 s)."
    ),
    workers: int = typer.Option(
        None, "--workers", help="Worker processes (default: one per core)."
    ),
    model: Path = typer.Option(
        None, "--model", help="Response model (TOML); default: the shipped one (docs/simulate.md)."
    ),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bar."),
) -> None:
    """Run the whole protocol for N synthetic participants into a new study database.

    Registration and assignment, every session through the session runner on the virtual
    clock, and the questionnaire answers of the response model after each (docs/simulate.md).
    The database must be named (--db or HCSF_DATABASE_URL) and hold no participants yet.
    """
    from tqdm.auto import tqdm

    from hcsf.study.simulate import SimulationConfig, SimulationError, prepare, run_participants

    c = _app(ctx)
    if not c.settings.database_url:
        raise SimulationError(
            "simulate-study writes a whole synthetic study: name a new database with --db or "
            "HCSF_DATABASE_URL (never the lab's default database)"
        )
    if workers is not None and workers < 1:
        raise SimulationError(f"--workers must be at least 1, got {workers}")
    protocol_dir = c.settings.protocol_dir
    cfg = SimulationConfig(
        url=c.settings.url,
        protocol_dir=str(protocol_dir) if protocol_dir is not None else None,
        seed=seed,
        minutes_scale=minutes_scale,
        model_path=str(model) if model is not None else None,
    )
    prepared = prepare(cfg, participants)
    with tqdm(total=participants, desc="participants", unit="p", disable=quiet) as bar:
        outcomes = run_participants(prepared, workers=workers, on_done=lambda _: bar.update())
    failed = [o for o in outcomes if o.error]
    for o in failed:
        typer.echo(f"{o.code}: {o.error}", err=True)
    sizes: dict[str, int] = {}
    for o in outcomes:
        sizes[o.group] = sizes.get(o.group, 0) + 1
    runs = sum(len(o.sessions) for o in outcomes)
    typer.echo(
        f"simulated {len(outcomes) - len(failed)} of {len(outcomes)} participants "
        f"({', '.join(f'{g} {n}' for g, n in sizes.items())}): {runs} sessions, "
        f"{sum(o.answers for o in outcomes)} answers in {c.engine.url.render_as_string(hide_password=True)}"
    )
    if failed:
        raise HcsfError(
            f"{len(failed)} participants failed ({', '.join(o.code for o in failed)}); "
            "the others are stored"
        )


# --- safety monitor training ------------------------------------------------------------------


@app.command("train")
def train_command(
    config: Path = typer.Option(
        None, "--config", help="Training config (TOML); default: the shipped default config."
    ),
    out: Path = typer.Option(Path("hcsf-train"), "--out", help="Folder for the run's files."),
    resume: bool = typer.Option(
        False, "--resume", help="Continue from the newest good checkpoint in --out."
    ),
    track: Path = typer.Option(
        None, "--track", help="Train on this track file (TUMFTM or assetto_corsa_gym CSV)."
    ),
) -> None:
    """Train the safety monitor (SAC on the discounted safety Bellman equation)."""
    from dataclasses import replace

    from hcsf.safety.training.config import load_config, packaged_config
    from hcsf.safety.training.sac import train

    cfg = load_config(config if config is not None else packaged_config("default"))
    if track is not None:
        cfg = replace(cfg, track=str(track))
    train(cfg, out, resume=resume, echo=typer.echo)


@app.command("export-monitor")
def export_monitor_command(
    checkpoints: list[Path] = typer.Argument(
        ...,
        help="A checkpoint's ckpt-*.json, or a run folder (its newest good checkpoint); "
        "several of one run: their weights averaged.",
    ),
    out: Path = typer.Option(..., "--out", help="The monitor file to write (must not exist)."),
) -> None:
    """Write the monitor of a training checkpoint (or the weight average of several)."""
    from hcsf.safety.training.sac import export_monitor

    path = export_monitor(checkpoints, out)
    typer.echo(f"wrote {path}")


@app.command("evaluate-monitor")
def evaluate_monitor_command(
    monitor: Path = typer.Option(
        None, "--monitor", help="Monitor file; default: the monitor shipped with the package."
    ),
    out: Path = typer.Option(None, "--out", help="Folder for monitor.json and monitor.html."),
    states: int = typer.Option(1000, "--states", help="Dangerous start states to draw."),
    horizon: float = typer.Option(5.0, "--horizon", help="Seconds the fallback must survive."),
    cars: int = typer.Option(100, "--cars", help="Cars simulated at once."),
    seed: int = typer.Option(12345, "--seed", help="Seed of the start-state draw."),
    draw_with: Path = typer.Option(
        None,
        "--draw-with",
        help="Monitor whose Q draws the start states (default: the evaluated one); "
        "monitors evaluated with the same one and seed share their start states.",
    ),
) -> None:
    """Fallback failure rate and V's sign calibration from dangerous start states.

    With --out: monitor.json, monitor.html and model-card.md (the monitor's card).
    """
    from hcsf.safety.loading import packaged_monitor
    from hcsf.safety.training.evaluate import evaluate, format_table, write_outputs
    from hcsf.safety.training.model_card import render_model_card
    from hcsf.sim.track_io import default_circuit

    path = monitor if monitor is not None else packaged_monitor()
    loaded = _monitor_for(path)
    result = evaluate(
        loaded, default_circuit(), states=states, horizon_s=horizon, cars=cars, seed=seed,
        draw_with=draw_with,
    )  # fmt: skip
    typer.echo(format_table(result))
    if out is not None:
        written = [*write_outputs(result, out), out / "model-card.md"]
        written[-1].write_text(render_model_card(loaded, path, result), encoding="utf-8")
        for file in written:
            typer.echo(f"wrote {file}")


def _monitor_for(path: Path | None, track: Track | None = None) -> SafetyMonitor:
    """A monitor file checked against this simulator and ``track`` (default: the default
    circuit; file default: the shipped monitor); an unreadable or mismatched file is one
    clear error."""
    from hcsf.safety.loading import load_monitor, packaged_monitor
    from hcsf.sim.track_io import default_circuit

    return load_monitor(
        path if path is not None else packaged_monitor(), track or default_circuit()
    )


def _session_monitor(path: Path | None, track: Track, kind: str) -> SafetyMonitor | None:
    """The monitor of a session on ``track``: an unassisted one (kind ``none``) needs none of
    its track (Q and V are then not logged); an assisted one without one is refused, naming
    the command that trains one."""
    from hcsf.safety.loading import MonitorLoadError

    try:
        return _monitor_for(path, track)
    except MonitorLoadError as exc:
        if kind == "none":
            return None
        raise HcsfError(
            f"no monitor for track {track.name!r} ({exc}): train one in the embedded simulator "
            "with `hcsf train --track FILE` (FILE: the track as a CSV, e.g. the one the "
            "plugin describes), export it with `hcsf export-monitor` and pass it with --monitor"
        ) from None


def _skills(text: str) -> list[int]:
    """``"1,3"`` → [1, 3]; each a level of the paper's skill scale."""
    try:
        skills = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise HcsfError(f"--skills must be comma-separated integers, got {text!r}") from None
    bad = [k for k in skills if not 1 <= k <= 5]
    if not skills or bad:
        raise HcsfError(f"--skills must name levels 1-5, got {text!r}")
    return skills


def _sweep_skill(driver: str) -> int | None:
    """``overtaking`` → None (the paper's sweep driver); ``synthetic:2`` → 2."""
    if driver == "overtaking":
        return None
    level = _synthetic_level(driver)
    if level is None:
        raise HcsfError(
            f"--sweep-driver must be overtaking or synthetic:SKILL with SKILL 1-5, got {driver!r}"
        )
    return level


@app.command("evaluate-filters")
def evaluate_filters_command(
    ctx: typer.Context,
    out: Path = typer.Option(None, "--out", help="Folder for filters.csv, gamma_sweep.csv, pages."),
    minutes: float = typer.Option(
        None, "--minutes", help="Minutes per driver; default: the protocol's session 2."
    ),
    skills: str = typer.Option("1,2,3,4,5", "--skills", help="Skill levels, e.g. 1,3."),
    drivers: int = typer.Option(2, "--drivers", help="Synthetic drivers per condition and skill."),
    seed: int = typer.Option(0, "--seed", help="Seed of drivers and opponents."),
    gamma_sweep: bool = typer.Option(
        False, "--gamma-sweep", help="Run the paper's γ ablation instead (overtaking policy)."
    ),
    sweep_driver: str = typer.Option(
        "overtaking",
        "--sweep-driver",
        help="Who drives the γ sweep: overtaking (the paper's) or synthetic:SKILL "
        "(--drivers people of that skill, each at every γ).",
    ),
    monitor: Path = typer.Option(
        None, "--monitor", help="Monitor file; default: the monitor shipped with the package."
    ),
) -> None:
    """Every condition against synthetic drivers of each skill (the paper's trajectory metrics)."""
    from hcsf.safety.shaping import monitor_shaping
    from hcsf.sim.track_io import default_circuit
    from hcsf.study import filter_eval
    from hcsf_analysis import filter_report
    from hcsf_analysis.metrics import step_measures

    protocol = _app(ctx).protocol
    kinds = {c.code: c.filter for c in protocol.conditions}
    minutes = filter_eval.assisted_minutes(protocol) if minutes is None else minutes
    if not minutes > 0:
        raise HcsfError(f"--minutes must be > 0, got {minutes}")
    if drivers < 1:
        raise HcsfError(f"--drivers must be >= 1, got {drivers}")
    levels = _skills(skills)
    sweep_skill = _sweep_skill(sweep_driver)
    if sweep_driver != "overtaking" and not gamma_sweep:
        raise HcsfError("--sweep-driver applies only with --gamma-sweep")
    safety = _monitor_for(monitor)
    track = default_circuit()
    meta = {"track": track.name, "minutes per driver": f"{minutes:g}", "seed": str(seed)}
    table = sweep = warnings = None
    if gamma_sweep:
        hcsf_at = filter_eval.protocol_hcsf_at(protocol, safety)
        sweep = filter_eval.gamma_sweep(
            track, hcsf_at, measures=step_measures, minutes=minutes, seed=seed,
            skill=sweep_skill, drivers=drivers,
        )  # fmt: skip
        meta["sweep driver"] = sweep_driver + (
            f", {drivers} drivers per γ" if sweep_skill is not None else ""
        )
        typer.echo(f"sweep driver: {meta['sweep driver']}")
        typer.echo(filter_report.format_table(sweep))
        typer.echo(filter_report.format_checks(filter_report.sweep_against_paper(sweep)))
    else:
        run = filter_eval.simulate_filters(
            track,
            filter_eval.protocol_filters(protocol, safety),
            measures=step_measures,
            skills=levels,
            minutes=minutes,
            drivers=drivers,
            seed=seed,
            progress=lambda line: typer.echo(line, err=True),
        )
        table, warnings = run.table, run.warnings
        meta.update({"skills": ",".join(map(str, levels)), "drivers per cell": str(drivers)})
        meta["monitor's V"] = monitor_shaping(safety.info.training).unit
        typer.echo(filter_report.format_table(table))
        checks = filter_report.hcsf_against_paper(table, kinds)
        typer.echo(filter_report.format_checks(checks))
        typer.echo("\nwarning windows (the monitor watching the unassisted drives):")
        typer.echo(filter_report.format_warnings(warnings))
    if out is not None:
        from hcsf.files import write_atomic

        out.mkdir(parents=True, exist_ok=True)
        files = filter_report.outputs(table, sweep, meta, kinds=kinds, warnings=warnings)
        for name, text in files.items():
            typer.echo(f"wrote {write_atomic(out / name, text)}")


# --- web app and accounts ---------------------------------------------------------------------


@app.command("serve")
def serve_command(
    ctx: typer.Context,
    host: str = typer.Option(
        "127.0.0.1", "--host", help="Address to bind (0.0.0.0: the lab network)."
    ),
    port: int = typer.Option(8000, "--port", help="TCP port."),
    demo: bool = typer.Option(
        False, "--demo", help="Simulate a small study into a demo database of its own and serve it."
    ),
    participants: int = typer.Option(12, "--participants", help="--demo: participants simulated."),
    minutes_scale: float = typer.Option(
        0.05, "--minutes-scale", help="--demo: session lengths × this, simulated and live."
    ),
    seed: int = typer.Option(0, "--seed", help="--demo: seed of the simulated study."),
    workers: int = typer.Option(None, "--workers", help="--demo: simulation worker processes."),
) -> None:
    """Serve the dashboard and the questionnaire tablet (docs/web.md).

    Beyond loopback (a tablet on the lab network) it refuses to start until an
    experimenter account exists; without one it prints a one-time set-up link.
    With --demo it first simulates a small study into a new database (migrated, analysed,
    with a demo login) and serves that one, on this computer only.
    """
    from hcsf.store.accounts import has_active_account
    from hcsf.store.db import read_only
    from hcsf.web.live import LiveOptions
    from hcsf.web.security import SetupLink, is_loopback

    c = _app(ctx)
    c.protocol  # noqa: B018 - a bad protocol is refused before the port is opened
    live, login_hint = LiveOptions(), ""
    if demo:
        if not is_loopback(host):
            raise HcsfError("--demo serves on this computer only: leave --host at 127.0.0.1")
        _check_port(host, port)  # before minutes of simulation
        c, login_hint = _demo_context(c, participants, minutes_scale, seed, workers)
        live = LiveOptions(minutes_scale=minutes_scale, countdown_s=3.0, warm_up=True)
    with read_only(c.ready_engine()) as s:
        accounts = has_active_account(s)
    _sweep_before_serving(c)
    if not is_loopback(host):
        typer.echo(
            f"warning: --host {host} serves the dashboard and the tablet to the whole network, "
            "over plain HTTP; use it only on the lab's own network",
            err=True,
        )
        if not accounts:
            raise HcsfError(
                f"refusing to serve on {host} before an experimenter account exists: "
                "run `hcsf user add NAME` (or `hcsf serve` on 127.0.0.1 and open its set-up link)"
            )
    _check_port(host, port)
    setup = None if accounts else SetupLink()
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    base = f"http://{shown}:{port}"
    if setup is not None:
        typer.echo(
            f"no experimenter account yet: create the first one at {base}/setup/{setup.token}"
        )
        typer.echo("(the link works once, from this computer only)")
    typer.echo(f"serving the dashboard at {base}/ (Ctrl+C stops)")
    if login_hint:
        typer.echo(f"demo: open {base}/login and {login_hint}")
    sys.stdout.flush()
    _run_server(c, host, port, setup, live)


def _sweep_before_serving(c: AppContext) -> None:
    """Mark the runs a dead runner left running (a killed server) interrupted before the web
    app even loads; the server goes on doing it every few seconds (docs/web.md)."""
    from hcsf.store.run_lock import sweep_orphans
    from hcsf.web.live import SWEEPER

    study = c.protocol.study
    try:
        marked = sweep_orphans(c.ready_engine(), study.id, SWEEPER, study.control_rate_hz)
    except HcsfError as e:  # a full disk: the pages can still be read; the server tries again
        typer.echo(f"warning: looking for interrupted runs failed: {e}", err=True)
        return
    for run_id in marked:
        typer.echo(f"session run {run_id} had no runner any more: marked interrupted", err=True)


def _demo_context(
    c: AppContext, participants: int, minutes_scale: float, seed: int, workers: int | None
) -> tuple[AppContext, str]:
    """Simulate the demo study into a new database, analyse it, and print where it all is;
    returns the context on the demo database and how to log in."""
    from datetime import UTC, datetime

    from hcsf import __version__
    from hcsf.context import AppContext
    from hcsf.store.export import export_study
    from hcsf.study.demo import build_demo_study
    from hcsf_analysis.report import ReportConfig, analyze

    if not 1 <= participants <= 200:
        raise HcsfError(f"--participants must be 1-200, got {participants}")
    if workers is not None and workers < 1:
        raise HcsfError(f"--workers must be at least 1, got {workers}")
    folder = c.settings.data_dir / "demo" / datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ")
    url = f"sqlite:///{folder / 'study.sqlite'}"
    typer.echo(
        f"demo: simulating {participants} participants (sessions × {minutes_scale:g}) into "
        f"{folder / 'study.sqlite'}"
    )
    sys.stdout.flush()
    built = build_demo_study(url, c.settings.protocol_dir, participants=participants,
                             minutes_scale=minutes_scale, seed=seed, workers=workers)  # fmt: skip
    for line in built.failed:
        typer.echo(f"demo: {line}", err=True)
    settings = c.settings.model_copy(update={"database_url": url})
    demo = AppContext(settings)
    export = export_study(demo.ready_engine(), demo.protocol.study.id, folder / "export", "demo")
    report = analyze(export.path, folder / "report",
                     ReportConfig(static=False, progress=False, software={"hcsf": __version__}))  # fmt: skip
    typer.echo(
        f"demo: {len(built.simulated)} participants simulated, {', '.join(built.waiting)} "
        "registered and waiting for a live session"
    )
    typer.echo(f"demo: analysis report {report.folder / 'index.html'}")
    return demo, f"log in as {built.username} with the password {built.password}"


def _check_port(host: str, port: int) -> None:
    """Refuse early, in one line, a port that is taken or an address this machine lacks."""
    import os
    import socket

    try:
        with socket.create_server((host, port)):
            pass
    except OSError as e:
        cause = os.strerror(e.errno) if e.errno else str(e)
        raise HcsfError(f"cannot listen on {host}:{port}: {cause}") from None


SHUTDOWN_GRACE_S = 5
"""How long a stopping server waits for open connections (a live page's WebSocket) before it
closes them and aborts the running session."""


def _run_server(c: AppContext, host: str, port: int, setup, live) -> None:
    """Serve until SIGINT or SIGTERM; a session they stop is closed as aborted ("stopped by
    the operator"), reported, and the command exits 1 (0 when no session was running)."""
    import signal

    import uvicorn

    from hcsf.web.app import create_app

    app = create_app(c.settings, setup, live)
    host_ = app.state.live

    class Server(uvicorn.Server):
        def handle_exit(self, sig: int, frame: object) -> None:
            name = signal.Signals(sig).name
            host_.stop_reason = f"stopped by the operator ({STOP_SIGNALS.get(name, name)}): the server was shut down"
            super().handle_exit(sig, frame)  # type: ignore[arg-type]

    server = Server(uvicorn.Config(app, host=host, port=port, log_level="warning",
                                   proxy_headers=False,
                                   timeout_graceful_shutdown=SHUTDOWN_GRACE_S))  # fmt: skip
    # uvicorn raises the stop signal again once it has shut down, with the handlers it found:
    # these, which let the command report the stopped session and choose its exit code
    previous = {
        name: signal.signal(getattr(signal, name), lambda *_: None) for name in STOP_SIGNALS
    }
    try:
        server.run()
    finally:
        for name, handler in previous.items():
            signal.signal(getattr(signal, name), handler)
        host_.close()  # where a second Ctrl-C skipped the app's shutdown: the session closes all the same
    if not server.started:
        raise HcsfError(f"the server on {host}:{port} did not start")
    _report_stopped(host_.stopped)


def _report_stopped(live) -> None:
    """Say what became of the session a stopped server aborted; exit 1 if there was one."""
    if live is None:
        return
    what = f"session {live.number} of {live.code}"
    r = live.result
    if r is not None:
        line = (f"{what} ({r.condition}) {r.status}: {r.duration_s:.1f} s, {r.steps} steps kept "
                f"(run {r.run_id}); {r.message}")  # fmt: skip
    elif live.active:
        line = (f"{what} was stopped but did not close in time; its run stays running until the "
                "next `hcsf serve` or session start marks it interrupted, keeping its steps")  # fmt: skip
    else:
        line = f"{what} {live.status}: {live.message}"
    typer.echo(line, err=True)
    raise typer.Exit(1)


def _read_password(from_stdin: bool) -> str:
    if from_stdin:
        return sys.stdin.readline().rstrip("\n")
    return typer.prompt("Password", hide_input=True, confirmation_prompt=True)


@user_app.command("add")
def user_add(
    ctx: typer.Context,
    username: str = typer.Argument(..., help="Login name, e.g. alice."),
    name: str = typer.Option("", "--name", help="Name shown on the dashboard."),
    password_stdin: bool = typer.Option(
        False, "--password-stdin", help="Read the password from the first line of stdin."
    ),
) -> None:
    """Create an experimenter account (asks for the password twice)."""
    from hcsf.store.accounts import add_experimenter, check_password, check_username
    from hcsf.store.db import transaction

    c = _app(ctx)
    engine = c.ready_engine()
    check_username(username)
    password = check_password(_read_password(password_stdin))
    with transaction(engine) as s:
        add_experimenter(s, username, password, c.settings.operator, name)
    typer.echo(f"added experimenter {username}")


@user_app.command("list")
def user_list(ctx: typer.Context) -> None:
    """List experimenter accounts."""
    from hcsf.store.accounts import list_experimenters
    from hcsf.store.db import read_only

    with read_only(_app(ctx).ready_engine()) as s:
        people = list_experimenters(s)
    typer.echo(f"{'username':<20}{'status':<10}{'created':<22}name")
    for p in people:
        status = "active" if p.active else "disabled"
        typer.echo(
            f"{p.username:<20}{status:<10}{p.created_at.isoformat(timespec='seconds'):<22}{p.display_name}"
        )
    typer.echo(f"{len(people)} experimenters")


@user_app.command("disable")
def user_disable(
    ctx: typer.Context, username: str = typer.Argument(..., help="The account to disable.")
) -> None:
    """Disable an account and end its logins (the row stays, for the audit trail)."""
    from hcsf.store.accounts import disable_experimenter
    from hcsf.store.db import transaction

    c = _app(ctx)
    with transaction(c.ready_engine()) as s:
        disable_experimenter(s, username, c.settings.operator)
    typer.echo(f"disabled experimenter {username}")


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app; report any error as one line with exit code 2."""
    command = typer.main.get_command(app)
    invocation = _Invocation()
    try:
        result = command.main(args=argv, prog_name="hcsf", standalone_mode=False, obj=invocation)
    except typer.Exit as e:
        return e.exit_code
    except click_exceptions.NoArgsIsHelpError as e:
        typer.echo(e.ctx.get_help() if e.ctx else e.format_message())
        return 0
    except click_exceptions.ClickException as e:
        typer.echo(f"error: {e.format_message()}", err=True)
        return 2
    except typer.Abort:
        typer.echo("error: aborted", err=True)
        return 2
    except HcsfError as e:
        typer.echo(f"error: {e}", err=True)
        return 2
    except OSError as e:
        typer.echo(f"error: {e.strerror or e}: {e.filename or ''}".rstrip(": "), err=True)
        return 2
    except Exception as e:
        message = _database_error(e, invocation.app)
        if message is None:
            raise
        typer.echo(f"error: {message}", err=True)
        return 2
    return result if isinstance(result, int) else 0


def _database_error(e: Exception, app_context: AppContext | None) -> str | None:
    """The one-line message of a database error, naming the database and the cause; None
    when `e` is none. Checked without importing SQLAlchemy: a command that never loaded it
    raised none of its errors."""
    exc = sys.modules.get("sqlalchemy.exc")
    if exc is None:
        return None
    if isinstance(e, exc.IntegrityError):
        return f"the database refused the change: {str(e.orig).splitlines()[0]}"
    if isinstance(e, exc.DBAPIError):
        from hcsf.settings import Settings
        from hcsf.store.db import explain

        settings = app_context.settings if app_context is not None else Settings()
        return explain(e, settings.url)
    return None


def entry() -> None:
    """The `hcsf` console script: run `main` and exit with its code, skipping the
    interpreter's final garbage collection (a full pass over every object the imports made,
    about 0.3 s of a short command on a lab PC; the OS frees the memory anyway).

    Every command has closed its files and committed or rolled back its transaction before
    `main` returns, so the collection has nothing left to finalise."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    entry()
