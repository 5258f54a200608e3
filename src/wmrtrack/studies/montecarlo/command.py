"""``wmrtrack montecarlo SCENARIO.toml --out DIR``: the command line of
:func:`wmrtrack.studies.montecarlo.monte_carlo`."""

from __future__ import annotations

import click

from wmrtrack.commandline import (
    executor_options,
    force_option,
    guarded,
    located_in,
    out_option,
    quiet_option,
    run_to_folder,
    scenario_argument,
)
from wmrtrack.errors import ScenarioError


@click.command()
@scenario_argument
@click.option(
    "--samples",
    type=click.IntRange(min=1),
    default=None,
    help="Number of samples (default: [montecarlo] samples).",
)
@click.option(
    "--seed", type=click.IntRange(min=0), default=None, help="Root seed (default: [montecarlo] seed)."
)
@out_option(
    "Folder to write samples.csv, summary.json, scenario.toml, bands.png, hist.png and sensitivity.png into."
)
@force_option()
@executor_options
@quiet_option()
@guarded
def montecarlo(scenario, samples, seed, out, force, threads, workers, dask_local, scheduler, quiet):
    """Monte Carlo of SCENARIO.toml over the keys its [montecarlo.vary] table draws.

    One row per sample in samples.csv (its seed, drawn values, status and
    metrics), percentiles in summary.json, percentile bands, histograms and
    sensitivity scatter plots.  A sample that fails is a row of the results.
    The numbers do not depend on where the samples run (--threads, --workers,
    --dask-local, --scheduler).
    """
    from wmrtrack.execute import make_executor
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.montecarlo import MonteCarloSpec, monte_carlo

    sc = load_scenario(scenario)
    if "montecarlo" not in sc.extras:
        raise ScenarioError(
            [
                f"{scenario}: no [montecarlo] table; add one with samples, seed and "
                "[montecarlo.vary] keys (docs/montecarlo.md)"
            ],
            str(scenario),
        )
    with located_in(scenario):
        spec = MonteCarloSpec.of(sc)

    def write(result, tmp, bar):
        bar.stage("montecarlo: writing samples.csv, summary.json and figures")
        result.save(tmp)

    def summary(result):
        failed = result.failures()
        failed = f" ({', '.join(f'{n} {s}' for s, n in failed.items())})" if failed else ""
        pct = result.percentiles()
        on_path = pct["cross_track_rms"]["p50"] is not None
        p = pct["cross_track_rms" if on_path else "rms_pos_after"]
        rms = (
            f"; {'cross-track RMS' if on_path else 'RMS position error after settling'} "
            f"p50 = {p['p50']:.3g} m, p95 = {p['p95']:.3g} m"
            if p["p50"] is not None
            else ""
        )
        if on_path:
            import numpy as np

            reached = int(np.isfinite(result.results["t_goal"]).sum())
            rms += f"; {reached} of {result.samples} at the goal"
        return f"montecarlo: {result.samples} samples in {result.seconds:.1f} s{failed}{rms}; wrote {out}"

    run_to_folder(
        out,
        force,
        lambda bar, ex: monte_carlo(sc, samples, seed, threads=threads, progress=bar, executor=ex),
        write,
        stage=lambda ex: f"montecarlo: {samples or spec.samples} samples on {ex.describe()}",
        protect=[scenario],
        source=scenario,
        quiet=quiet,
        executor=lambda: make_executor(threads, workers, dask_local, scheduler),
        summary=summary,
    )
