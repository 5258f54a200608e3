"""The commands of no study: ``wmrtrack check`` and ``init`` (scenario files),
``plot`` (a saved run's figures) and ``cache`` (the compiled kernels)."""

from __future__ import annotations

from pathlib import Path

import click

from wmrtrack.commandline import guarded, located_in
from wmrtrack.errors import ScenarioError
from wmrtrack.studies.check import check_study_tables


@click.command()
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
            check_study_tables(sc, path)
        except ScenarioError as err:
            bad.extend(err.problems)
            continue
        click.echo(f"{path}: ok")
    if bad:
        raise ScenarioError(bad)


@click.command()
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


@click.command()
@click.argument("folder", type=click.Path(file_okay=False, path_type=Path))
@click.option("--animate", is_flag=True, help="Also write animation.gif.")
@guarded
def plot(folder, animate):
    """Redraw the figures of a run saved in FOLDER (by `wmrtrack run --out FOLDER`).

    Reads its time series, metrics.json and scenario.toml and writes
    path.png, states.png, errors.png and controls.png there again (each
    file replaced whole).
    """
    from wmrtrack.plants.saved import load_result

    result = load_result(folder)
    written = result.plot(folder)  # each PNG written to a temporary name, then renamed
    if animate:
        written.append(result.animate(folder / "animation.gif"))
    click.echo(f"{folder}: redrew {', '.join(p.name for p in written)}")


@click.group()
def cache():
    """The on-disk cache of compiled kernels ($WMRTRACK_CACHE_DIR, else
    $XDG_CACHE_HOME/wmrtrack, else ~/.cache/wmrtrack)."""


@cache.command("info")
@guarded
def cache_info():
    """Where compiled kernels are cached, how many and how large."""
    from wmrtrack.compile import cache as kcache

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
    from wmrtrack.compile import cache as kcache
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.sweep.run import plan, warm_kernels

    for path in scenarios:
        sc = load_scenario(path)
        with located_in(path):
            points = plan(sc, yes=True).points if "sweep" in sc.extras else [sc]
        n = warm_kernels(points)
        click.echo(f"{path}: {n} kernel{'s' if n != 1 else ''} ready in {kcache.kernel_cache_dir()}")


@cache.command("clear")
@guarded
def cache_clear():
    """Remove the compiled kernels (they compile again when next needed)."""
    from wmrtrack.compile import cache as kcache

    files, size = kcache.clear()
    click.echo(f"cache: removed {files} files ({size} bytes) from {kcache.kernel_cache_dir()}")
