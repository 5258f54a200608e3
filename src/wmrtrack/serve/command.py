"""The ``wmrtrack serve`` command."""

from __future__ import annotations

import threading
from pathlib import Path

import click

from wmrtrack.commandline import guarded, located_in


@click.command()
@click.argument("scenario", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--port",
    type=click.IntRange(min=0, max=65535),
    default=0,
    show_default=True,
    help="Port on 127.0.0.1 (0: any free port).",
)
@click.option("--no-browser", is_flag=True, help="Print the URL without opening it.")
@click.option(
    "--laws",
    default=None,
    metavar="S+V,...",
    help="Law pairs offered, e.g. ailon+ismc,ailon+ctc (default: every pair; the "
    "scenario's own is always offered; each kernel not yet cached compiles at "
    "start, 4-8 s).",
)
@guarded
def serve(scenario, port, no_browser, laws):
    """A local page whose sliders re-simulate SCENARIO.toml as they move.

    Without SCENARIO, the paper's nominal case.  The server listens on
    127.0.0.1 only and answers requests carrying the printed URL's token.
    Ctrl-C stops it: exit code 0, the one exception to the 130 of an
    interrupted command (nothing is written).
    """
    from wmrtrack.serve.api import start

    try:
        with located_in(scenario):
            server, sock, url, session = start(scenario, port, laws)
        click.echo(f"wmrtrack serve: {url}  (Ctrl-C stops it)")

        def report(done, total, pair):
            click.echo(f"kernels: {done}/{total} ready ({'+'.join(pair)})", err=True)

        threading.Thread(target=session.warm, args=(report,), name="wmrtrack-serve-warm", daemon=True).start()
        if not no_browser:
            import webbrowser

            webbrowser.open(url)
        server.run(sockets=[sock])
    except KeyboardInterrupt:
        pass
    click.echo("wmrtrack serve: stopped", err=True)
