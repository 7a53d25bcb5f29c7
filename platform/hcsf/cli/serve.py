"""`hcsf serve`: the dashboard, the questionnaire tablet and the drive view on one port
(docs/web.md), optionally over a simulated demo study of its own (`--demo`)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from hcsf import __version__
from hcsf.cli.options import app_context
from hcsf.cli.sessions import STOP_SIGNALS
from hcsf.errors import HcsfError

if TYPE_CHECKING:
    from hcsf.context import AppContext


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
    rig: str = typer.Option(
        "embedded", "--rig", help="The rig sessions drive: embedded or assetto-corsa."
    ),
    input_spec: str = typer.Option(
        None,
        "--input",
        help="wheel or wheel:NAME: a person's session reads this PC's wheel and pedals "
        "(calibrated, SDL2) instead of the browser drive view.",
    ),
    ac_host: str = typer.Option("127.0.0.1", "--ac-host", help="Assetto Corsa plugin's host."),
    ac_track: Path = typer.Option(
        None, "--ac-track", help="Assetto Corsa: the track file (default: the plugin's track)."
    ),
) -> None:
    """Serve the dashboard and the questionnaire tablet (docs/web.md).

    Beyond loopback (a tablet on the lab network) it refuses to start until an
    experimenter account exists; without one it prints a one-time set-up link.
    With --demo it first simulates a small study into a new database (migrated, analysed,
    with a demo login) and serves that one, on this computer only. With --rig assetto-corsa
    the dashboard's sessions drive Assetto Corsa through its plugin (docs/rig.md), a person's
    with this PC's wheel (--input wheel).
    """
    from hcsf.store.accounts import has_active_account
    from hcsf.store.db import read_only
    from hcsf.web.live import LiveOptions
    from hcsf.web.security import SetupLink, is_loopback

    c = app_context(ctx)
    c.protocol  # noqa: B018 - a bad protocol is refused before the port is opened
    live, login_hint, reports = _rig_options(rig, input_spec, ac_host, ac_track), "", None
    if demo and (rig != "embedded" or input_spec is not None):
        raise HcsfError("--demo serves the embedded rig: leave out --rig and --input")
    if demo:
        if not is_loopback(host):
            raise HcsfError("--demo serves on this computer only: leave --host at 127.0.0.1")
        _check_port(host, port)  # before minutes of simulation
        c, login_hint, reports = _demo_context(c, participants, minutes_scale, seed, workers)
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
    _run_server(c, host, port, setup, live, reports)


def _rig_options(rig: str, input_spec: str | None, ac_host: str, ac_track: Path | None):
    """The live host's options for the served rig; a bad --rig or --input is one line."""
    from hcsf.web.live import LiveOptions

    if rig != "assetto-corsa":
        return LiveOptions(rig=rig, wheel=input_spec)
    from hcsf.rig import AcConfig

    return LiveOptions(rig=rig, wheel=input_spec, ac=AcConfig(host=ac_host), ac_track=ac_track)


def _sweep_before_serving(c: AppContext) -> None:
    """Mark the runs a dead runner left running (a killed server) interrupted before the web
    app even loads; the server goes on doing it every few seconds (docs/web.md)."""
    from hcsf.services.sessions import sweep_interrupted
    from hcsf.web.live import SWEEPER

    try:
        marked = sweep_interrupted(c.ready_engine(), c.protocol, SWEEPER)
    except HcsfError as e:  # a full disk: the pages can still be read; the server tries again
        typer.echo(f"warning: looking for interrupted runs failed: {e}", err=True)
        return
    for run_id in marked:
        typer.echo(f"session run {run_id} had no runner any more: marked interrupted", err=True)


def _demo_context(
    c: AppContext, participants: int, minutes_scale: float, seed: int, workers: int | None
) -> tuple[AppContext, str, Path]:
    """Simulate the demo study into a new database, analyse it, and print where it all is;
    returns the context on the demo database, how to log in and its reports folder (the
    report just made is the one /report opens: it is kept under the state of the data)."""
    from datetime import UTC, datetime

    from hcsf.context import AppContext
    from hcsf.store.export import export_study
    from hcsf.study.demo import build_demo_study
    from hcsf.web.report import data_state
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
    state = data_state(demo.ready_engine(), demo.protocol.study.id)
    report = analyze(export.path, folder / "reports" / state,
                     ReportConfig(static=False, progress=False, software={"hcsf": __version__}))  # fmt: skip
    typer.echo(
        f"demo: {len(built.simulated)} participants simulated, {', '.join(built.waiting)} "
        "registered and waiting for a live session"
    )
    typer.echo(f"demo: analysis report {report.folder / 'index.html'}")
    login = f"log in as {built.username} with the password {built.password}"
    return demo, login, folder / "reports"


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


def _run_server(c: AppContext, host: str, port: int, setup, live, reports=None) -> None:
    """Serve until SIGINT or SIGTERM; a session they stop is closed as aborted ("stopped by
    the operator"), reported, and the command exits 1 (0 when no session was running)."""
    import signal

    import uvicorn

    from hcsf.web.app import create_app

    app = create_app(c.settings, setup, live, reports)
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


COMMANDS = (("serve", serve_command),)
