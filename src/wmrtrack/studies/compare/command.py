"""``wmrtrack compare [SPEC.toml]``: the command line of :func:`wmrtrack.studies.compare.run_compare`."""

from __future__ import annotations

from pathlib import Path

import click

from wmrtrack.commandline import (
    executor_options,
    force_option,
    guarded,
    out_option,
    quiet_option,
    run_to_folder,
)


@click.command()
@click.argument("spec", required=False, type=click.Path(dir_okay=False, path_type=Path))
@out_option(
    "Folder to write compare.csv, summary.json, compare.md, compare.png and spec.toml into.",
    default=Path("results/compare"),
)
@force_option("Replace a non-empty output folder that is not an earlier compare result.")
@executor_options
@quiet_option()
@guarded
def compare(spec, out, force, threads, workers, dask_local, scheduler, quiet):
    """Run every steering x velocity law of SPEC.toml on every reference and condition.

    Without SPEC, the default spec: the paper's path, a circle and a
    figure-eight; ailon and kanayama steering; ismc, super_twisting, ctc and
    pi velocity laws; nominal, M and I +10 %, a random disturbance and torque
    limits.  A failed run (singular, diverged) is a row of the results.
    Conditions on a MuJoCo plant run one robot at a time on the executor
    (--workers, --dask-local, --scheduler); the others in this process.
    """
    from wmrtrack.execute import make_executor
    from wmrtrack.studies.compare import OUTPUT_FILES, load_spec, run_compare, write_outputs

    sp = load_spec(spec)
    if out.is_dir() and {p.name for p in out.iterdir()} <= set(OUTPUT_FILES):
        force = True  # an earlier compare result

    def write(result, tmp, bar):
        bar.stage("compare: writing tables and figure")
        write_outputs(result, tmp)

    def summary(result):
        failed = f", {result.n_failed} failed (see compare.md)" if result.n_failed else ""
        return f"compare: {len(result.rows)} runs in {result.seconds:.1f} s{failed}; wrote {out}"

    run_to_folder(
        out,
        force,
        lambda bar, ex: run_compare(sp, threads=threads, progress=bar, executor=ex),
        write,
        stage="compare: compiling and running",
        protect=[spec] if spec else [],
        source=spec,
        quiet=quiet,
        executor=lambda: make_executor(threads, workers, dask_local, scheduler),
        summary=summary,
    )
