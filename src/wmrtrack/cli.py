"""The ``wmrtrack`` command line.

Exit codes: 0 success, 1 a simulation that failed (divergence,
singularity), 2 bad input (file, key, value, argument).  Errors are one
line each on stderr; ``--debug`` shows tracebacks.
"""

from __future__ import annotations

import sys

try:  # light imports only: each command imports what it needs when it runs
    from pathlib import Path

    import click

    from .commandline import (  # noqa: F401  (re-exported: the exit codes are part of the CLI)
        EXIT_BAD_INPUT,
        EXIT_FAILED,
        EXIT_OK,
        EXIT_SIGINT,
        EXIT_SIGTERM,
        _fail,
        _Terminated,
        executor_options,
        guarded,
        run_in_background,
    )
    from .errors import ScenarioError, SimulationError
    from .provenance import __version__
except KeyboardInterrupt:  # Ctrl-C while the command line starts
    sys.stderr.write("error: interrupted (Ctrl-C)\n")
    raise SystemExit(130) from None


COMMANDS = {
    "sweep": "wmrtrack.studies.sweep.command",
    "tune": "wmrtrack.studies.tune.command",
    "identify": "wmrtrack.studies.identify.command",
    "serve": "wmrtrack.serve.command",
    "ros2": "wmrtrack.ros2.command",
}
"""Commands defined in their own modules (name -> module holding a click
command of that name), imported only when that command is used or listed."""


class _Commands(click.Group):
    """The command group: commands of this module plus :data:`COMMANDS`."""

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


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder to write timeseries.parquet (or .csv), metrics.json, scenario.toml and figures into.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["parquet", "csv"]),
    default="parquet",
    show_default=True,
    help="File format of the time series.",
)
@click.option(
    "--force", is_flag=True, help="Replace a non-empty output folder (only once the new result is complete)."
)
@click.option("--no-figures", is_flag=True, help="Skip the PNG figures.")
@click.option("--animate", is_flag=True, help="Also write animation.gif (a few seconds more).")
@click.option("-q", "--quiet", is_flag=True, help="No progress line and no summary; errors only.")
@guarded
def run(scenario, out, fmt, force, no_figures, animate, quiet):
    """Simulate one SCENARIO.toml and write its results to --out.

    The folder is written whole or not at all: an error or an interruption
    (Ctrl-C, SIGTERM) leaves no folder behind and an earlier result intact.
    """
    from wmrtrack.report.outputs import check_target, output_dir
    from wmrtrack.scenario.check import located
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.single import simulate

    from .progress import progress_bar

    sc = load_scenario(scenario)
    _check_study_tables(sc, scenario)  # a broken [montecarlo] is refused here too
    check_target(out, force, protect=[scenario])
    bar = progress_bar(quiet=quiet)
    try:
        bar.stage(f"simulating {sc.simulation.t_final:g} s")
        try:
            result = run_in_background(lambda: simulate(sc), bar)
        except ScenarioError as err:
            raise located(err, scenario) from None
        if not result.ok:
            raise SimulationError(f"{scenario}: {result.message}")
        with output_dir(out, force, protect=[scenario]) as tmp:
            bar.stage(f"writing results ({fmt})")
            result.save(tmp, figures=False, format=fmt)
            if not no_figures:
                bar.stage("drawing figures")
                result.plot(tmp)
            if animate:
                bar.stage("animation frames")
                result.animate(tmp / "animation.gif", progress=bar)
    finally:
        bar.close()
    if not quiet:
        f = result.final
        click.echo(
            f"{scenario}: {result.status}; at t = {sc.simulation.t_final:g} s: "
            f"e = ({f['e1']:.3g}, {f['e2']:.3g}, {f['e3']:.3g}), "
            f"v_e = {f['v_e']:.3g}, omega_e = {f['omega_e']:.3g}; wrote {out}"
        )


@cli.command()
@click.argument("folder", type=click.Path(file_okay=False, path_type=Path))
@click.option("--animate", is_flag=True, help="Also write animation.gif.")
@guarded
def plot(folder, animate):
    """Redraw the figures of a run saved in FOLDER (by `wmrtrack run --out FOLDER`).

    Reads its time series, metrics.json and scenario.toml and writes
    path.png, states.png, errors.png and controls.png there again (each
    file replaced whole).
    """
    from wmrtrack.report.saved import load_result

    result = load_result(folder)
    written = result.plot(folder)  # each PNG written to a temporary name, then renamed
    if animate:
        written.append(result.animate(folder / "animation.gif"))
    click.echo(f"{folder}: redrew {', '.join(p.name for p in written)}")


def _check_study_tables(sc, path) -> None:
    """Parse the study tables of a scenario (each study parses its own)."""
    from wmrtrack.scenario.check import located

    try:
        if "montecarlo" in sc.extras:
            from wmrtrack.studies.montecarlo import MonteCarloSpec

            MonteCarloSpec.of(sc)
        if "sweep" in sc.extras:
            from wmrtrack.studies.sweep import plan

            plan(sc, yes=True)  # every point is a valid scenario
        if "tune" in sc.extras:
            from wmrtrack.studies.tune.spec import TuneSpec

            TuneSpec.of(sc)
    except ScenarioError as err:
        raise located(err, path) from None


@cli.command()
@click.argument("scenarios", nargs=-1, required=True, type=click.Path(dir_okay=True, path_type=Path))
@guarded
def check(scenarios):
    """Validate SCENARIO files without simulating.

    Every problem of every file is listed, one line each on stderr, with the
    file and line; the reference is evaluated on the whole run (finite, speed
    never zero) and the initial pose checked.  Exit code 2 if any file is bad.
    """
    from wmrtrack.scenario.check import check_scenario
    from wmrtrack.scenario.scenario import load_scenario

    bad = []
    for path in scenarios:
        try:
            sc = load_scenario(path)
            check_scenario(sc, str(path))
            _check_study_tables(sc, path)
        except ScenarioError as err:
            bad.extend(err.problems)
            continue
        click.echo(f"{path}: ok")
    if bad:
        raise ScenarioError(bad)


@cli.command()
@click.argument(
    "path", required=False, default=Path("scenario.toml"), type=click.Path(dir_okay=False, path_type=Path)
)
@click.option("--force", is_flag=True, help="Overwrite an existing file.")
@guarded
def init(path, force):
    """Write an annotated example scenario to PATH (default scenario.toml).

    It is the paper's nominal case, with every key, its unit and its rule
    as comments; `wmrtrack check` and `wmrtrack run` accept it as is.
    """
    import os

    from wmrtrack.scenario.schema import example_toml

    if path.exists() and not force:
        raise ScenarioError([f"{path}: exists (use --force to overwrite it)"])
    if path.parent != Path("") and not path.parent.is_dir():
        raise ScenarioError([f"{path}: folder {path.parent} does not exist"])
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    try:
        tmp.write_text(example_toml(), encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    click.echo(f"wrote {path}; next: wmrtrack check {path} && wmrtrack run {path} --out results/demo")


@cli.command()
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("results/paper"),
    show_default=True,
)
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


@cli.command()
@click.argument("spec", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("results/compare"),
    show_default=True,
    help="Folder to write compare.csv, summary.json, compare.md, compare.png and spec.toml into.",
)
@click.option(
    "--force", is_flag=True, help="Replace a non-empty output folder that is not an earlier compare result."
)
@executor_options
@click.option("-q", "--quiet", is_flag=True, help="No progress line and no summary; errors only.")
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
    from wmrtrack.execute import InProcess, make_executor
    from wmrtrack.report.outputs import check_target, output_dir
    from wmrtrack.scenario.check import located
    from wmrtrack.studies.compare import (
        OUTPUT_FILES,
        load_spec,
        run_compare,
        write_outputs,
    )

    from .progress import progress_bar

    sp = load_spec(spec)
    protect = [spec] if spec else []
    if out.is_dir() and {p.name for p in out.iterdir()} <= set(OUTPUT_FILES):
        force = True  # an earlier compare result
    check_target(out, force, protect=protect)
    ex = make_executor(threads, workers, dask_local, scheduler)
    bar = progress_bar(quiet=quiet)
    try:
        bar.stage("compare: compiling and running")
        try:
            with ex:
                result = run_compare(
                    sp, threads=threads, progress=bar, executor=None if isinstance(ex, InProcess) else ex
                )
        except ScenarioError as err:
            raise (located(err, spec) if spec else err) from None
        with output_dir(out, force, protect=protect) as tmp:
            bar.stage("compare: writing tables and figure")
            write_outputs(result, tmp)
    finally:
        bar.close()
    if not quiet:
        failed = f", {result.n_failed} failed (see compare.md)" if result.n_failed else ""
        click.echo(f"compare: {len(result.rows)} runs in {result.seconds:.1f} s{failed}; wrote {out}")


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--samples",
    type=click.IntRange(min=1),
    default=None,
    help="Number of samples (default: [montecarlo] samples).",
)
@click.option(
    "--seed", type=click.IntRange(min=0), default=None, help="Root seed (default: [montecarlo] seed)."
)
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder to write samples.csv, summary.json, scenario.toml, bands.png, hist.png "
    "and sensitivity.png into.",
)
@click.option(
    "--force", is_flag=True, help="Replace a non-empty output folder (only once the new result is complete)."
)
@executor_options
@click.option("-q", "--quiet", is_flag=True, help="No progress line and no summary; errors only.")
@guarded
def montecarlo(scenario, samples, seed, out, force, threads, workers, dask_local, scheduler, quiet):
    """Monte Carlo of SCENARIO.toml over the keys its [montecarlo.vary] table draws.

    One row per sample in samples.csv (its seed, drawn values, status and
    metrics), percentiles in summary.json, percentile bands, histograms and
    sensitivity scatter plots.  A sample that fails is a row of the results.
    The numbers do not depend on where the samples run (--threads, --workers,
    --dask-local, --scheduler).
    """
    import numpy as np

    from wmrtrack.report.outputs import check_target, output_dir
    from wmrtrack.scenario.check import located
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.montecarlo import MonteCarloSpec, monte_carlo

    from .progress import progress_bar

    sc = load_scenario(scenario)
    if "montecarlo" not in sc.extras:
        raise ScenarioError(
            [
                f"{scenario}: no [montecarlo] table; add one with samples, seed and "
                "[montecarlo.vary] keys (docs/montecarlo.md)"
            ],
            str(scenario),
        )
    try:
        spec = MonteCarloSpec.of(sc)
    except ScenarioError as err:
        raise located(err, scenario) from None
    check_target(out, force, protect=[scenario])
    from wmrtrack.execute import InProcess, make_executor

    ex = make_executor(threads, workers, dask_local, scheduler)
    bar = progress_bar(quiet=quiet)
    try:
        bar.stage(f"montecarlo: {samples or spec.samples} samples on {ex.describe()}")
        try:
            with ex, np.errstate(all="ignore"):
                result = monte_carlo(
                    sc,
                    samples,
                    seed,
                    threads=threads,
                    progress=bar,
                    executor=None if isinstance(ex, InProcess) else ex,
                )
        except ScenarioError as err:
            raise located(err, scenario) from None
        with output_dir(out, force, protect=[scenario]) as tmp:
            bar.stage("montecarlo: writing samples.csv, summary.json and figures")
            result.save(tmp)
    finally:
        bar.close()
    if not quiet:
        failed = result.failures()
        failed = f" ({', '.join(f'{n} {s}' for s, n in failed.items())})" if failed else ""
        p = result.percentiles()["rms_pos_after"]
        rms = (
            f"; RMS position error after settling p50 = {p['p50']:.3g} m, p95 = {p['p95']:.3g} m"
            if p["p50"] is not None
            else ""
        )
        click.echo(
            f"montecarlo: {result.samples} samples in {result.seconds:.1f} s{failed}{rms}; wrote {out}"
        )


@cli.group()
def export():
    """A scenario's controller for other targets (C99 for microcontrollers)."""


@export.command("c")
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder to write the C files, vectors, Makefile and README into.",
)
@click.option(
    "--force", is_flag=True, help="Replace a non-empty output folder (only once the new one is complete)."
)
@guarded
def export_c(scenario, out, force):
    """Write SCENARIO.toml's controller as C99 generated from the laws' own source.

    The folder (wmrtrack_controller.h/.c, example_loop.c, check_vectors.c,
    vectors.h/.csv, Makefile, README.md) is written whole or not at all.
    """
    from wmrtrack.export.c import export_c as write
    from wmrtrack.export.translate import ExportError
    from wmrtrack.report.outputs import check_target
    from wmrtrack.scenario.check import located
    from wmrtrack.scenario.scenario import load_scenario

    sc = load_scenario(scenario)
    check_target(out, force, protect=[scenario])
    try:
        write(sc, out, force=force, protect=(scenario,))
    except ExportError as err:
        raise ScenarioError([f"{scenario}: {err}"]) from None
    except ScenarioError as err:
        raise located(err, scenario) from None
    click.echo(f"{scenario}: wrote {out} (make -C {out} builds it, make -C {out} check checks it)")


@cli.group()
def cache():
    """The on-disk cache of compiled kernels ($WMRTRACK_CACHE_DIR, else
    $XDG_CACHE_HOME/wmrtrack, else ~/.cache/wmrtrack)."""


@cache.command("info")
@guarded
def cache_info():
    """Where compiled kernels are cached, how many and how large."""
    from wmrtrack.engine import cache as kcache

    i = kcache.info()
    click.echo(f"folder: {i['folder']}{'' if i['writable'] else ' (not writable)'}")
    click.echo(f"kernels: {i['kernels']} ({i['generated']} generated modules)")
    click.echo(f"size: {i['bytes']} bytes ({i['bytes'] / 2**20:.1f} MiB)")
    click.echo(f"numba cache: {i['numba_cache']}")
    for module, engines in i["engines"].items():
        click.echo(f"  {module}: {'; '.join(engines) or 'not compiled'}")


@cache.command("warm")
@click.argument("scenarios", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@guarded
def cache_warm(scenarios):
    """Compile (or load) the kernels SCENARIOS need, the points of a [sweep] too.

    Run it once with the cache folder the workers of a cluster share
    ($WMRTRACK_CACHE_DIR), so that no worker compiles.
    """
    from wmrtrack.engine import cache as kcache
    from wmrtrack.scenario.check import located
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.sweep.run import plan, warm_kernels

    for path in scenarios:
        sc = load_scenario(path)
        try:
            points = plan(sc, yes=True).points if "sweep" in sc.extras else [sc]
        except ScenarioError as err:
            raise located(err, path) from None
        n = warm_kernels(points)
        click.echo(f"{path}: {n} kernel{'s' if n != 1 else ''} ready in {kcache.kernel_cache_dir()}")


@cache.command("clear")
@guarded
def cache_clear():
    """Remove the compiled kernels (they compile again when next needed)."""
    from wmrtrack.engine import cache as kcache

    files, size = kcache.clear()
    click.echo(f"cache: removed {files} files ({size} bytes) from {kcache.kernel_cache_dir()}")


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
