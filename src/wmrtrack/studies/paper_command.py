"""``wmrtrack reproduce``: the paper's Table 1 and Figures 5-7 (:func:`wmrtrack.studies.paper.reproduce`)."""

from __future__ import annotations

from pathlib import Path

import click

from wmrtrack.commandline import guarded, out_option


@click.command()
@out_option(default=Path("results/paper"))
@click.option(
    "--force/--no-force", default=True, show_default=True, help="Replace an earlier reproduction in --out."
)
@guarded
def reproduce(out, force):
    """Reproduce the paper: Table 1 and Figures 5-7, beside the paper's numbers."""
    from wmrtrack.report.outputs import output_dir
    from wmrtrack.studies.paper import reproduce as run_paper

    with output_dir(out, force) as tmp:
        report = run_paper(tmp)
    click.echo(report.table_markdown)
    click.echo(f"wrote {out}")
