"""The ``wmrtrack`` command line.

Exit codes: 0 success, 1 a simulation that failed (divergence,
singularity), 2 bad input (file, key, value, argument).  Errors are one
line each on stderr; ``--debug`` shows tracebacks.
"""

from __future__ import annotations

import functools
import signal
import sys
import traceback
from pathlib import Path

import click

from . import __version__
from .errors import ScenarioError, SimulationError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class _Terminated(BaseException):
    """SIGTERM, raised so that partial outputs are cleaned up."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def _fail(lines, code):
    for line in lines:
        click.echo(f"error: {line}", err=True)
    sys.exit(code)


def guarded(fn):
    """Run a command, turning known errors into one line and an exit code."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        ctx = click.get_current_context()
        debug = ctx.find_root().params.get("debug", False)
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
        try:
            return fn(*args, **kwargs)
        except ScenarioError as err:
            if debug:
                traceback.print_exc()
            _fail(err.problems, EXIT_BAD_INPUT)
        except SimulationError as err:
            if debug:
                traceback.print_exc()
            _fail([str(err)], EXIT_FAILED)
        except (KeyboardInterrupt, _Terminated):
            _fail(["interrupted; no output was written"], 130)
        finally:
            signal.signal(signal.SIGTERM, previous)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="wmrtrack")
@click.option("--debug", is_flag=True, help="Show tracebacks.")
def cli(debug):
    """Wheeled-mobile-robot trajectory tracking: simulate, compare, reproduce."""


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder to write timeseries.csv, metrics.json, scenario.toml and figures into.")
@click.option("--force", is_flag=True, help="Replace a non-empty output folder.")
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@guarded
def run(scenario, out, force, no_figures):
    """Simulate one SCENARIO.toml and write its results to --out."""
    from .outputs import check_target, output_dir
    from .runner import simulate
    from .scenario import load_scenario

    sc = load_scenario(scenario)
    check_target(out, force)
    result = simulate(sc)
    if not result.ok:
        raise SimulationError(f"{scenario}: {result.message}")
    with output_dir(out, force) as tmp:
        result.save(tmp, figures=not no_figures)
    f = result.final
    click.echo(f"{scenario}: {result.status}; at t = {sc.simulation.t_final:g} s: "
               f"e = ({f['e1']:.3g}, {f['e2']:.3g}, {f['e3']:.3g}), "
               f"v_e = {f['v_e']:.3g}, omega_e = {f['omega_e']:.3g}; wrote {out}")


@cli.command()
@click.option("--out", "out", type=click.Path(file_okay=False, path_type=Path),
              default=Path("results/paper"), show_default=True)
@click.option("--force/--no-force", default=True, show_default=True,
              help="Replace an earlier reproduction in --out.")
@guarded
def reproduce(out, force):
    """Reproduce the paper: Table 1 and Figures 5-7, beside the paper's numbers."""
    from .outputs import output_dir
    from .paper import reproduce as run_paper

    with output_dir(out, force) as tmp:
        report = run_paper(tmp)
    click.echo(report.table_markdown)
    click.echo(f"wrote {out}")


def main(argv=None):
    """Entry point of the ``wmrtrack`` script."""
    try:
        cli.main(args=argv, prog_name="wmrtrack", standalone_mode=False)
    except click.exceptions.Abort:
        _fail(["aborted"], 130)
    except click.ClickException as err:
        # usage errors: bad option, missing argument, unreadable path
        _fail([err.format_message()], EXIT_BAD_INPUT)
    except SystemExit as err:
        raise err
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
