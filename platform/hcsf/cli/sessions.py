"""`hcsf session`: drive session N of a participant on the wall clock (`run`), and list the runs.

A person drives through the browser's drive view (`hcsf serve`), or from the command line with
the wheel and pedals of this PC (`--input wheel[:NAME]`, read through SDL2, calibrated by the
drive view's calibration); or a synthetic driver drives the live loop (`--driver
synthetic:SKILL`); at the protocol's rate, on the embedded rig or Assetto Corsa.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import typer

from hcsf.cli.options import app_context, command_group, levels_text, skill_levels, synthetic_level
from hcsf.cli.session_setup import (
    check_source,
    open_rig,
    open_wheel,
    session_monitor,
    synthetic_source,
    wheel_name,
)
from hcsf.errors import HcsfError

group = command_group("Drive and list study sessions.")

RIG_KINDS = ("embedded", "assetto-corsa")


def _synthetic_skill(driver: str, levels: list[int]) -> int:
    """``synthetic:3`` → 3."""
    level = synthetic_level(driver, levels)
    if level is None:
        raise HcsfError(
            f"--driver must be synthetic:SKILL with SKILL {levels_text(levels)}, got {driver!r}"
        )
    return level


@group.command("run")
def session_run(
    ctx: typer.Context,
    code: str = typer.Argument(..., help="The participant's code."),
    number: int = typer.Argument(..., help="The protocol's session number (1, 2, 3)."),
    rig_kind: str = typer.Option("embedded", "--rig", help="embedded or assetto-corsa."),
    driver: str = typer.Option(
        None, "--driver", help="synthetic:SKILL (1-5): a synthetic driver instead of a person."
    ),
    input_spec: str = typer.Option(
        None,
        "--input",
        help="wheel or wheel:NAME: this PC's wheel and pedals (SDL2), calibrated; NAME picks "
        "a device by name, else the first wheel.",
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
    from hcsf.services.sessions import check_start, run_checked
    from hcsf.study.clock import clock_for
    from hcsf.study.control import SessionControl

    if rig_kind not in RIG_KINDS:
        raise HcsfError(f"--rig must be one of {', '.join(RIG_KINDS)}, got {rig_kind!r}")
    c = app_context(ctx)
    check_source(driver, input_spec)
    skill = None if driver is None else _synthetic_skill(driver, skill_levels(c.protocol))
    if input_spec is not None:
        wheel_name(input_spec)
    if not (minutes_scale > 0 and countdown >= 0):
        raise HcsfError("--minutes-scale must be > 0 and --countdown >= 0")
    engine = c.ready_engine()
    operator = c.settings.operator
    start = check_start(engine, c.protocol, code, number, operator, swept=_report_interrupted)
    condition = start.condition
    wheel = None if input_spec is None else open_wheel(c.settings.data_dir, input_spec)
    try:
        rig = open_rig(rig_kind, seed, ac_host, ac_track)
    except BaseException:
        if wheel is not None:
            wheel.close()
        raise
    try:
        safety = session_monitor(monitor, rig.track, c.protocol.condition(condition).filter)
        source = wheel or synthetic_source(rig, skill, number, seed)
        control = SessionControl()
        line = _ProgressLine(f"session {number} {code} [{condition}]", sys.stderr)
        _resume_on_enter(control)
        try:
            with _stopped_by_signals(control):
                result = run_checked(
                    engine, c.protocol, start, rig=rig, source=source,
                    clock=clock_for(rig, c.protocol.study.control_rate_hz), monitor=safety,
                    actor=c.settings.operator, minutes_scale=minutes_scale, control=control,
                    progress=line, countdown_s=countdown,
                )  # fmt: skip
        finally:
            line.end()
    finally:
        rig.close()
        if wheel is not None:
            wheel.close()
    typer.echo(
        f"session {number} of {code} ({result.condition}) {result.status}: "
        f"{result.duration_s:.1f} s, {result.steps} steps, {result.laps} laps, "
        f"{result.failures} failures, {result.interventions} interventions, "
        f"{result.late_ticks} late ticks (run {result.run_id})"
        + (f"; {result.message}" if result.message else "")
        + (f"; {result.steps} steps kept" if result.status != "completed" else "")
        + (f"; the wheel was unplugged for {wheel.detached_reads} ticks" if wheel and
           wheel.detached_reads else "")
    )  # fmt: skip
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


@group.command("list")
def session_list(ctx: typer.Context) -> None:
    """List the study's session runs: status, condition, steps recorded, driven time."""
    from hcsf.services.sessions import listed_runs

    c = app_context(ctx)
    runs = listed_runs(c.ready_engine(), c.protocol)
    typer.echo(
        f"{'run':>5}  {'code':<12}{'session':>7}  {'condition':<12}{'status':<13}{'rig':<15}"
        f"{'steps':>8}{'driven':>10}  started"
    )
    for listed in runs:
        r = listed.run
        status = "running*" if listed.orphan else r.status
        driven = "-" if r.duration_s is None else f"{r.duration_s:.1f} s"
        typer.echo(
            f"{r.id:>5}  {r.code:<12}{r.session:>7}  {r.condition:<12}{status:<13}{r.rig:<15}"
            f"{r.steps:>8}{driven:>10}  {r.started_at.isoformat(timespec='seconds')}"
        )
    typer.echo(f"{len(runs)} session runs")
    if any(listed.orphan for listed in runs):
        typer.echo(
            "* no runner holds this run any more (its process died): `hcsf serve` (within "
            "seconds) or the next session start marks it interrupted, keeping its steps"
        )


@group.command("replay")
def session_replay(
    ctx: typer.Context,
    run_id: int = typer.Argument(..., help="The run's id (hcsf session list)."),
    html: Path = typer.Option(..., "--html", help="The self-contained HTML file to write."),
    overlay: int = typer.Option(None, "--with", help="A second run's id, overlaid."),
) -> None:
    """Write the replay of a recorded run as one HTML file that opens offline (no server)."""
    from hcsf.files import write_atomic
    from hcsf.web.replay import standalone_html

    c = app_context(ctx)
    runs = [run_id] if overlay is None else [run_id, overlay]
    page = standalone_html(c.ready_engine(), c.protocol, runs)
    write_atomic(html, page.encode("utf-8"))
    typer.echo(f"replay of run {', '.join(map(str, runs))} written to {html} "
               f"({len(page) / 1e6:.1f} MB; open it in a browser)")  # fmt: skip


def _report_interrupted(run_ids: list[int]) -> None:
    """Say which runs a start found without a runner (and marked interrupted)."""
    for run_id in run_ids:
        typer.echo(f"session run {run_id} had no runner any more: marked interrupted", err=True)
