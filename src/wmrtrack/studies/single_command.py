"""``wmrtrack run SCENARIO.toml --out DIR``: one simulation (:func:`wmrtrack.studies.single.simulate`)."""

from __future__ import annotations

import click

from wmrtrack.commandline import (
    force_option,
    guarded,
    out_option,
    quiet_option,
    run_to_folder,
    scenario_argument,
)
from wmrtrack.errors import SimulationError
from wmrtrack.studies.check import check_study_tables


@click.command()
@scenario_argument
@out_option("Folder to write timeseries.parquet (or .csv), metrics.json, scenario.toml and figures into.")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["parquet", "csv"]),
    default="parquet",
    show_default=True,
    help="File format of the time series.",
)
@force_option()
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--animate", is_flag=True, help="Also write animation.gif (a few seconds more).")
@quiet_option()
@guarded
def run(scenario, out, fmt, force, no_figures, animate, quiet):
    """Simulate one SCENARIO.toml and write its results to --out.

    The folder is written whole or not at all: an error or an interruption
    (Ctrl-C, SIGTERM) leaves no folder behind and an earlier result intact.
    """
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.single import simulate

    sc = load_scenario(scenario)
    check_study_tables(sc, scenario)  # a broken [montecarlo] is refused here too

    def work(bar, ex):
        result = simulate(sc)
        if not result.ok:
            raise SimulationError(f"{scenario}: {result.message}")
        return result

    def write(result, tmp, bar):
        bar.stage(f"writing results ({fmt})")
        result.save(tmp, figures=False, format=fmt)
        if not no_figures:
            bar.stage("drawing figures")
            result.plot(tmp)
        if animate:
            bar.stage("animation frames")
            result.animate(tmp / "animation.gif", progress=bar)

    def summary(result):
        f = result.final
        return (
            f"{scenario}: {result.status}; at t = {sc.simulation.t_final:g} s: "
            f"e = ({f['e1']:.3g}, {f['e2']:.3g}, {f['e3']:.3g}), "
            f"v_e = {f['v_e']:.3g}, omega_e = {f['omega_e']:.3g}; wrote {out}"
        )

    run_to_folder(
        out,
        force,
        work,
        write,
        stage=f"simulating {sc.simulation.t_final:g} s",
        protect=[scenario],
        source=scenario,
        quiet=quiet,
        summary=summary,
    )
