"""The `hcsf` command line: the composition root; nothing else imports it.

One module per command group (`db`, `participants`, `protocol`, `sessions`, `serve`, `users`,
`audit`, `data`, `simulation`, `tracks`, `monitor`; `session_setup` opens what `session run`
drives with), put together in `app`. Each command parses
its arguments, takes settings, protocol and engine from the `AppContext` the global options
built (`options.app_context`), calls one function (a use case of `hcsf.services`, or of the
room that does the work) and prints.

Each command imports what it uses inside its own body: `hcsf --help` loads typer alone,
and `hcsf assign` does not pay for the analysis, the simulator or torch
(docs/benchmarks.md, "CLI start").
"""

from hcsf.cli.app import app, entry, main

__all__ = ["app", "entry", "main"]
