"""``wmrtrack tune SCENARIO.toml --out DIR``."""

from __future__ import annotations

import sys

import click

from wmrtrack.commandline import (
    EXIT_SIGINT,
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
@out_option(
    "Folder to write tuned.toml, history.csv, summary.json, convergence.png, "
    "comparison.md and comparison.png into."
)
@force_option()
@click.option(
    "--budget",
    type=click.IntRange(min=1),
    default=None,
    help="Candidates to evaluate (default: [tune] budget).",
)
@click.option(
    "--samples",
    type=click.IntRange(min=1),
    default=None,
    help="Uncertainty samples per candidate (default: [tune] samples).",
)
@click.option("--seed", type=click.IntRange(min=0), default=None, help="Seed (default: [tune] seed).")
@click.option(
    "--threads",
    type=click.IntRange(min=1),
    default=None,
    help="Engine threads (default: every core); the numbers do not depend on it.",
)
@click.option("--no-figures", is_flag=True, help="Skip convergence.png and comparison.png.")
@quiet_option()
@guarded
def tune(scenario, out, force, budget, samples, seed, threads, no_figures, quiet):
    """Tune the gains of SCENARIO.toml's [tune.params] over its [montecarlo.vary] uncertainty.

    Each generation of candidates x samples is one batch.  Writes the tuned
    scenario (tuned.toml), every candidate (history.csv) and the scenario's
    own values against the tuned ones on fresh samples (comparison.md).
    Ctrl-C stops after the current generation and writes the folder with
    the best candidate so far (interrupted = true), exit code 130.
    """
    import threading

    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.montecarlo import MonteCarloSpec
    from wmrtrack.studies.tune import outputs
    from wmrtrack.studies.tune.run import tune as run_tune
    from wmrtrack.studies.tune.spec import TuneSpec

    sc = load_scenario(scenario)
    with located_in(scenario):
        MonteCarloSpec.of(sc)
        spec = TuneSpec.of(sc)
    if spec is None:
        raise ScenarioError([f"{scenario}: no [tune] table (docs/tuning.md)"])
    stop = threading.Event()

    def on_interrupt(bar):
        """The first Ctrl-C: the search ends after its current generation and the
        folder is written; a second one: quit, write nothing."""
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()
        bar.stage(
            "tune: interrupted, finishing this generation and the held-out comparison "
            "(Ctrl-C again: quit, write nothing)"
        )

    def work(bar, ex):
        def on_generation(g, row):
            bar.stage(
                f"tune: generation {g + 1}, best {spec.statistic} {row['objective']:.3g}"
                + ("" if row["feasible"] else " (infeasible)")
            )

        return run_tune(
            sc,
            spec,
            budget=budget,
            samples=samples,
            seed=seed,
            threads=threads,
            progress=bar,
            stop=stop,
            on_generation=on_generation,
            stage=bar.stage,
        )

    def write(result, tmp, bar):
        bar.stage("tune: writing tuned.toml, history.csv, comparison.md and figures")
        outputs.save(result, tmp, figures_too=not no_figures)

    result = run_to_folder(
        out,
        force,
        work,
        write,
        stage="tune: compiling and running the first generation",
        protect=[scenario],
        source=scenario,
        quiet=quiet,
        on_interrupt=on_interrupt,
        name="wmrtrack-tune",
    )
    s, t = result.comparison["start"], result.comparison["tuned"]
    if result.interrupted:
        click.echo(
            f"error: interrupted (Ctrl-C) after {result.evaluated} candidates; wrote the best so "
            f"far to {out} (interrupted = true)",
            err=True,
        )
        sys.exit(EXIT_SIGINT)
    if not quiet:
        c = result.bound.get("confirm")
        bound = (
            f"; confirmation {c['failures']} failures of {c['samples']}, 95 % upper bound {c['upper_95']:.3g}"
            if c
            else ""
        )
        if c and c.get("target") is not None:
            bound += (
                f" (failure_bound {c['target']:g}"
                + (", the default for failures = 0" if c.get("source") == "default" else "")
                + ("" if c["reached"] else ", not reached")
                + ")"
            )
        m = result.cos_margin
        if m:
            bound += f"; search margin {m['key']} >= {m['min']:.3g} (default, cos_margin = false: none)"
        click.echo(
            f"tune: {result.evaluated} candidates in {result.seconds:.1f} s ({result.engine_seconds:.1f} s "
            f"in the engine){bound}; held-out {spec.statistic} objective {s['objective']:.3g} -> "
            f"{t['objective']:.3g}, failures {s['failures']} -> {t['failures']} of {t['samples']}; "
            f"wrote {out}"
        )
