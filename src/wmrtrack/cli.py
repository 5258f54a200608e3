"""The ``wmrtrack`` command line.

Exit codes: 0 success, 1 a simulation that failed (divergence,
singularity), 2 bad input (file, key, value, argument).  Errors are one
line each on stderr; ``--debug`` shows tracebacks.
"""

from __future__ import annotations

import sys

try:  # light imports only: each command imports what it needs when it runs
    import click

    from .commandline import (  # noqa: F401  (re-exported: the exit codes are part of the CLI)
        EXIT_BAD_INPUT,
        EXIT_FAILED,
        EXIT_OK,
        EXIT_SIGINT,
        EXIT_SIGTERM,
        _fail,
    )
    from .provenance import __version__
except KeyboardInterrupt:  # Ctrl-C while the command line starts
    sys.stderr.write("error: interrupted (Ctrl-C)\n")
    raise SystemExit(130) from None


COMMANDS = {
    "check": "wmrtrack.commands",
    "init": "wmrtrack.commands",
    "plot": "wmrtrack.commands",
    "cache": "wmrtrack.commands",
    "run": "wmrtrack.studies.single_command",
    "reproduce": "wmrtrack.studies.paper_command",
    "compare": "wmrtrack.studies.compare.command",
    "montecarlo": "wmrtrack.studies.montecarlo.command",
    "sweep": "wmrtrack.studies.sweep.command",
    "tune": "wmrtrack.studies.tune.command",
    "identify": "wmrtrack.studies.identify.command",
    "export": "wmrtrack.export.command",
    "serve": "wmrtrack.serve.command",
    "ros2": "wmrtrack.ros2.command",
}
"""The commands (name -> module holding a click command of that name), each
imported only when that command is used or listed."""


class _Commands(click.Group):
    """The command group: the commands of :data:`COMMANDS`."""

    def list_commands(self, ctx):
        return sorted(set(super().list_commands(ctx)) | set(COMMANDS))

    def get_command(self, ctx, cmd_name):
        name = cmd_name
        if name in COMMANDS and name not in self.commands:
            import importlib

            try:
                module = importlib.import_module(COMMANDS[name])
            except ModuleNotFoundError as err:
                if err.name != COMMANDS[name]:
                    raise
                return None
            self.add_command(getattr(module, name), name)
        return super().get_command(ctx, name)


@click.group(cls=_Commands, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="wmrtrack")
@click.option("--debug", is_flag=True, help="Show tracebacks.")
def cli(debug):
    """Wheeled-mobile-robot trajectory tracking: simulate, compare, reproduce."""


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``wmrtrack`` script."""
    try:
        cli.main(args=argv, prog_name="wmrtrack", standalone_mode=False)
    except KeyboardInterrupt:  # outside a command's own handling
        _fail(["interrupted (Ctrl-C)"], EXIT_SIGINT)
    except click.exceptions.Abort as err:
        _fail(
            ["interrupted (Ctrl-C)" if isinstance(err.__cause__, KeyboardInterrupt) else "aborted"],
            EXIT_SIGINT,
        )
    except click.exceptions.NoArgsIsHelpError as err:
        click.echo(err.ctx.get_help() if err.ctx else cli.get_help(click.Context(cli)))
        return EXIT_OK
    except click.ClickException as err:
        # usage errors: bad option, missing argument, unreadable path; one line
        ctx = getattr(err, "ctx", None)
        hint = f" Try '{ctx.command_path} --help'." if ctx is not None else ""
        _fail([" ".join(err.format_message().split()) + hint], EXIT_BAD_INPUT)
    except SystemExit as err:
        raise err
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
