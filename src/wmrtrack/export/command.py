"""``wmrtrack export c SCENARIO.toml --out DIR``: the command line of :func:`wmrtrack.export.c.export_c`."""

from __future__ import annotations

import click

from wmrtrack.commandline import force_option, guarded, located_in, out_option, scenario_argument
from wmrtrack.errors import ScenarioError


@click.group()
def export():
    """A scenario's controller for other targets (C99 for microcontrollers)."""


@export.command("c")
@scenario_argument
@out_option("Folder to write the C files, vectors, Makefile and README into.")
@force_option("Replace a non-empty output folder (only once the new one is complete).")
@guarded
def export_c(scenario, out, force):
    """Write SCENARIO.toml's controller as C99 generated from the laws' own source.

    The folder (wmrtrack_controller.h/.c, example_loop.c, check_vectors.c,
    vectors.h/.csv, Makefile, README.md) is written whole or not at all.
    """
    from wmrtrack.compile.translate import ExportError
    from wmrtrack.export.c import export_c as write
    from wmrtrack.report.outputs import check_target
    from wmrtrack.scenario.scenario import load_scenario

    sc = load_scenario(scenario)
    check_target(out, force, protect=[scenario])
    try:
        with located_in(scenario):
            write(sc, out, force=force, protect=(scenario,))
    except ExportError as err:
        raise ScenarioError([f"{scenario}: {err}"]) from None
    click.echo(f"{scenario}: wrote {out} (make -C {out} builds it, make -C {out} check checks it)")
