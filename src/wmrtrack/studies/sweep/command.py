"""``wmrtrack sweep``: the command line of :func:`wmrtrack.studies.sweep.sweep`."""

from __future__ import annotations

import sys

import click

from wmrtrack.commandline import (
    EXIT_SIGINT,
    EXIT_SIGTERM,
    _Terminated,
    executor_options,
    force_option,
    guarded,
    located_in,
    out_option,
    quiet_option,
    scenario_argument,
)


@click.command()
@scenario_argument
@out_option("Folder for shards/, points.csv, summary.json, sweep.png, scenario.toml.")
@executor_options
@click.option(
    "--resume",
    is_flag=True,
    help="Go on with the shards an interrupted run of the same scenario left in --out.",
)
@force_option("Replace the sweep that --out holds and start over.")
@click.option("--yes", is_flag=True, help="Run a sweep of more than the maximum number of points.")
@quiet_option()
@guarded
def sweep(scenario, out, threads, workers, dask_local, scheduler, resume, force, yes, quiet):
    """Sweep SCENARIO.toml over the keys of its [sweep] table.

    Each point is a whole scenario; with a [montecarlo] table each point runs
    its Monte Carlo (the same samples as `wmrtrack montecarlo` of that
    point's scenario).  The work is cut into shards, each written to
    --out/shards/ as it finishes; an interrupted sweep goes on with --resume.
    """
    from wmrtrack.execute import make_executor
    from wmrtrack.progress import progress_bar
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.sweep.run import plan
    from wmrtrack.studies.sweep.run import sweep as run_sweep

    sc = load_scenario(scenario)
    with located_in(scenario):
        planned = plan(sc, yes=yes)
    ex = make_executor(threads, workers, dask_local, scheduler)  # nothing is written before this
    bar = progress_bar(quiet=quiet)
    state = {"reused": 0}

    def started(pl, reused):
        state["reused"] = reused
        bar.stage(f"sweep: {len(pl.points)} points, {len(pl.shards)} shards on {ex.describe()}")

    shards = len(planned.shards)
    try:
        with ex:
            result = run_sweep(
                sc,
                ex,
                out=out,
                resume=resume,
                force=force,
                yes=yes,
                progress=bar,
                on_start=started,
                planned=planned,
            )
    except (KeyboardInterrupt, _Terminated) as err:
        bar.close()
        from wmrtrack.studies.sweep.store import PARTIAL, SHARDS

        have = sum(not p.name.startswith(PARTIAL) for p in (out / SHARDS).glob("*.parquet"))
        what = "Ctrl-C" if isinstance(err, KeyboardInterrupt) else "SIGTERM"
        click.echo(
            f"error: interrupted ({what}); {have} of {shards} shards are in {out}; run the same "
            "command with --resume to finish",
            err=True,
        )
        sys.exit(EXIT_SIGINT if isinstance(err, KeyboardInterrupt) else EXIT_SIGTERM)
    finally:
        bar.close()
    if not quiet:
        if result.ran == 0:
            click.echo(f"sweep: {out} already holds this finished sweep; nothing was rewritten")
            return
        s = result.summary()
        failed = f", {s['failed']} failed" if s["failed"] else ""
        reused = f" ({result.reused} found done)" if result.reused else ""
        best = s["best_point"]
        shown = (
            (
                f"; best {result.metric_column} = {best[result.metric_column]:.3g} at "
                + ", ".join(f"{k} = {best[k]:.4g}" for k in planned.keys)
            )
            if best
            else ""
        )
        click.echo(
            f"sweep: {s['points']} points, {s['samples']} runs{failed}, {result.ran} shards "
            f"in {result.seconds:.1f} s{reused}{shown}; wrote {out}"
        )
