"""sweep: plan the shards of every point, run them on an executor, write them as they finish."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from wmrtrack.errors import ScenarioError
from wmrtrack.scenario.scenario import Scenario, register_study_table
from wmrtrack.studies.sweep.design import design_values
from wmrtrack.studies.sweep.points import digest, point_scenarios, value_problems
from wmrtrack.studies.sweep.spec import MAX_POINTS, SweepSpec

if TYPE_CHECKING:
    from collections.abc import Generator

    import pandas
    import pyarrow
    from distributed import Client

    from wmrtrack.execute import Executor
    from wmrtrack.studies.montecarlo.run import SampleBlock

OUTPUT_FILES = ("points.csv", "summary.json", "sweep.png", "scenario.toml", "sweep.json")
"""What a finished sweep folder holds besides ``shards/``."""


@dataclass(frozen=True)
class Shard:
    """Samples ``lo`` to ``hi`` of point ``point``; ``name`` its file's name:
    point id, sample range and the digest of the point's resolved scenario."""

    point: int
    lo: int
    hi: int
    name: str


@dataclass
class Plan:
    """What a sweep runs: the points' values and scenarios, their Monte Carlo
    samples and seeds, and the shards."""

    scenario: Scenario
    spec: SweepSpec
    keys: tuple[str, ...]
    values: np.ndarray
    points: list[Scenario]
    samples: list[int]
    seeds: list[int]
    varied: tuple[str, ...]
    shards: list[Shard] = field(default_factory=list)

    def record(self) -> dict[str, Any]:
        """sweep.json: enough to recognise the same sweep when it is resumed."""
        from wmrtrack.provenance import environment

        return {
            "scenario_digest": digest(self.scenario),
            "design": self.spec.design,
            "keys": list(self.keys),
            "points": len(self.points),
            "shards": [s.name for s in self.shards],
            "environment": environment(),
        }


def plan(scenario: Scenario, yes: bool = False) -> Plan:
    """The plan of ``scenario``'s ``[sweep]``; every point is checked as a
    scenario and against its ``[montecarlo]`` table before anything runs.
    Raises :class:`ScenarioError` (one line per problem)."""
    from wmrtrack.studies.montecarlo.samples import checked_settings
    from wmrtrack.studies.montecarlo.spec import MonteCarloSpec

    spec = SweepSpec.of(scenario)
    scenario = scenario.replace(extras={**scenario.extras, "sweep": spec.resolved()})
    if spec.n_points > MAX_POINTS and not yes:
        raise ScenarioError(
            [f"[sweep] {spec.n_points} points: more than {MAX_POINTS}; give --yes (yes=True) to run them all"]
        )
    keys = spec.keys
    bad = value_problems(scenario, spec)
    if bad:
        raise ScenarioError(bad)
    values = design_values(spec)
    points = point_scenarios(scenario, keys, values)
    with_mc = "montecarlo" in scenario.extras
    samples, seeds = [], []
    for p, sc in enumerate(points):
        if with_mc:
            try:
                _, n, seed = checked_settings(sc)
            except ScenarioError as err:
                raise ScenarioError([f"[sweep] point {p}: {line}" for line in err.problems]) from None
        else:
            n, seed = 1, 0  # one run: the point's scenario itself
        samples.append(n)
        seeds.append(seed)
    varied = tuple(MonteCarloSpec.of(scenario).vary) if with_mc else ()
    width = len(str(max(samples)))
    shards = []
    for p, sc in enumerate(points):
        d = digest(sc)
        for lo in range(0, samples[p], spec.shard_samples):
            hi = min(lo + spec.shard_samples, samples[p])
            shards.append(Shard(p, lo, hi, f"p{p:05d}_s{lo:0{width}d}-{hi:0{width}d}_{d}.parquet"))
    return Plan(scenario, spec, keys, values, points, samples, seeds, varied, shards)


register_study_table("sweep", SweepSpec, lambda scenario: plan(scenario, yes=True))  # check: every point


def warm_kernels(scenarios: Iterable[Scenario]) -> int:
    """Compile (or load) the kernels ``scenarios`` need, each once, so that workers
    load them from the disk cache; returns how many distinct kernels.  numba
    compiles a kernel on its first call: each kernel runs one control period
    of the first scenario that needs it (:func:`~wmrtrack.studies.single.simulate_many`,
    two kernels compiling side by side)."""
    from wmrtrack.engine.batch import kernel_of
    from wmrtrack.plants.registry import backend_of
    from wmrtrack.studies.single import simulate_many

    first: dict[int, Scenario] = {}
    for sc in scenarios:
        if not backend_of(sc).compiled:  # its own loop, compiled with its controller
            continue
        first.setdefault(id(kernel_of(sc)), sc)
    short = {}
    for k, sc in first.items():
        sim = sc.simulation
        step = sim.control_period or sim.dt
        short[str(k)] = sc.replace(simulation=sim.model_copy(update={"t_final": step}))
    simulate_many(short)
    return len(first)


def _task(plan: Plan, shard: Shard) -> tuple:
    p = shard.point
    return (plan.points[p], plan.samples[p], plan.seeds[p], shard.lo, shard.hi, False, 0)


@dataclass
class SweepResult:
    """A sweep's results: ``samples`` (a pyarrow Table: one row per sample of
    every point, sorted by point and sample), ``points`` (one dict per point,
    points.csv's rows), the plan, and how many shards ran now or were found done."""

    plan: Plan
    samples: pyarrow.Table
    points: list[dict[str, Any]]
    ran: int = 0
    reused: int = 0
    seconds: float = 0.0
    shard_seconds: dict[str, float] = field(default_factory=dict)
    """Compute time of each shard run now, by name [s], as its task measured it."""

    def to_pandas(self) -> pandas.DataFrame:
        """The samples as a pandas DataFrame."""
        return self.samples.to_pandas()

    def summary(self) -> dict[str, Any]:
        """What summary.json holds (no timings, so that a resumed sweep writes the same file)."""
        from wmrtrack.provenance import environment

        pl = self.plan
        ok = sum(r["ok"] for r in self.points)
        total = sum(r["samples"] for r in self.points)
        best = min(
            (r for r in self.points if r[self.metric_column] is not None),
            key=lambda r: r[self.metric_column],
            default=None,
        )
        return {
            "design": pl.spec.design,
            "keys": list(pl.keys),
            "points": len(pl.points),
            "samples": total,
            "ok": ok,
            "failed": total - ok,
            "shards": len(pl.shards),
            "varied": list(pl.varied),
            "metric": self.metric_column,
            "best_point": None
            if best is None
            else {k: best[k] for k in ("point", *pl.keys, self.metric_column)},
            "environment": environment(),
        }

    @property
    def metric_column(self) -> str:
        return f"{self.plan.spec.metric}_{self.plan.spec.statistic}"

    def save(self, folder: str | Path) -> list[Path]:
        """points.csv, summary.json and sweep.png into ``folder`` (each written whole)."""
        import json

        from wmrtrack.studies.sweep.figure import sweep_figure
        from wmrtrack.studies.sweep.store import write_atomic
        from wmrtrack.studies.sweep.tables import points_csv

        folder = Path(folder)
        out = [
            write_atomic(folder / "points.csv", points_csv(self.points, self.plan.keys)),
            write_atomic(folder / "summary.json", json.dumps(self.summary(), indent=2) + "\n"),
        ]
        out.append(sweep_figure(self, folder / "sweep.png"))
        return out


def _merge(tables):
    """The shards' samples in one table; a shard written before a metric column
    existed (the path metrics of 0.2.x) gets it as nulls, as a sample not ok has."""
    import pyarrow as pa

    from wmrtrack.studies.montecarlo.columns import METRIC_COLUMNS

    if not tables:
        return None
    full = []
    for shard in tables:
        table = shard
        for m in METRIC_COLUMNS:
            if m not in table.column_names:
                table = table.append_column(m, pa.nulls(table.num_rows, pa.float64()))
        full.append(table)
    return pa.concat_tables(full)


def sweep(
    scenario: Scenario,
    executor: Executor | Client | None = None,
    *,
    out: str | Path | None = None,
    resume: bool = False,
    force: bool = False,
    yes: bool = False,
    progress: Callable[[int, int], None] | None = None,
    on_start: Callable[[Plan, int], None] | None = None,
    planned: Plan | None = None,
) -> SweepResult:
    """Run the sweep of ``scenario``'s ``[sweep]`` table.

    ``executor``: an :class:`wmrtrack.execute.Executor`, a ``distributed.Client``
    or None (this process's threads).  With ``out`` (a folder) every finished
    shard is written there as it arrives, then points.csv, summary.json and
    sweep.png; ``resume`` goes on with the shards a previous run of the same
    scenario left there.  ``progress(done, total)`` counts shards; ``on_start(plan,
    reused)`` is called once the work is known; ``planned`` is :func:`plan`'s
    result for ``scenario`` when the caller has it already.  The numbers do not depend on the
    executor, its worker count or the shard size.
    """
    from wmrtrack.execute import as_executor
    from wmrtrack.provenance import environment
    from wmrtrack.studies.montecarlo.run import run_slice
    from wmrtrack.studies.sweep.tables import point_rows, shard_table

    start = time.perf_counter()
    pl = planned or plan(scenario, yes=yes)
    env = environment()
    folder = None
    if out is not None:
        from wmrtrack.studies.sweep.store import Folder

        folder = Folder(out)
    tables: dict[str, object] = {}
    timing: dict[str, float] = {}
    ex, owned = as_executor(executor)
    try:
        with folder if folder is not None else contextlib.nullcontext():
            done = _prepare(folder, pl, resume, force) if folder is not None else set()
            if folder is not None and not folder.incomplete and done == {s.name for s in pl.shards}:
                return _load(folder, pl, start)  # finished before: nothing is rewritten
            todo = [s for s in pl.shards if s.name not in done]
            if folder is not None and todo and not folder.incomplete:
                folder.begin(pl.record(), pl.scenario.to_toml())  # unfinished again until the end
            if on_start:
                on_start(pl, len(done))
            if todo:
                warm_kernels([pl.points[p] for p in sorted({s.point for s in todo})])
            n_done = len(done)
            if progress:
                progress(n_done, len(pl.shards))
            runs = cast(  # run_slice's blocks, from the generator each executor's run is
                "Generator[tuple[int, SampleBlock], None, None]",
                ex.run(run_slice, [_task(pl, s) for s in todo]),
            )
            try:
                for i, block in runs:
                    s = todo[i]
                    timing[s.name] = block.seconds
                    table = shard_table(
                        block, s.point, pl.seeds[s.point], pl.keys, pl.values[s.point], pl.varied, env
                    )
                    if folder is not None:
                        _write_shard(folder.shard_path(s.name), table)
                    else:
                        tables[s.name] = table
                    n_done += 1
                    if progress:
                        progress(n_done, len(pl.shards))
            finally:
                runs.close()
            if folder is not None:
                result = _load(folder, pl, start, ran=len(todo))
                result.shard_seconds = timing
                result.save(folder.path)
                folder.finish()
                return result
            samples = _merge([tables[s.name] for s in pl.shards])
            return SweepResult(
                pl,
                samples,
                point_rows(samples, pl.keys, pl.values),
                ran=len(todo),
                seconds=time.perf_counter() - start,
                shard_seconds=timing,
            )
    finally:
        if owned:
            ex.close()


def _write_shard(path: Path, table) -> None:
    import io

    import pyarrow.parquet as pq

    from wmrtrack.studies.sweep.store import write_atomic

    buf = io.BytesIO()
    pq.write_table(table, buf)
    write_atomic(path, buf.getvalue())


def _prepare(folder, pl: Plan, resume: bool, force: bool) -> set[str]:
    """Make ``folder`` ready for ``pl``; returns the shards already finished there."""
    record = pl.record()
    held = folder.plan()
    foreign = folder.foreign()
    if held is None:
        if foreign:
            raise ScenarioError(
                [f"{folder.path}: not empty and not a sweep folder ({foreign[0]}, ...); choose another --out"]
            )
    elif held.get("scenario_digest") != record["scenario_digest"] or held.get("shards") != record["shards"]:
        if not force:
            raise ScenarioError(
                [
                    f"{folder.path}: holds a sweep of another scenario; choose another --out, "
                    "or give --force to replace it"
                ]
            )
        held = None
        folder.clear()
    elif force:
        held = None
        folder.clear()
    elif not resume:
        state = "an unfinished run" if folder.incomplete else "a finished run"
        raise ScenarioError(
            [
                f"{folder.path}: holds {state} of this sweep; give --resume to "
                f"{'finish' if folder.incomplete else 'keep'} it, or --force to start over"
            ]
        )
    folder.drop_partials()
    names = [s.name for s in pl.shards]
    if held is None:
        folder.begin(record, pl.scenario.to_toml())
        return set()
    return folder.finished_shards(names)


def load(folder: str | Path) -> SweepResult:
    """The result of the finished sweep in ``folder`` (``wmrtrack sweep --out``),
    read back from its scenario and shard files."""
    from wmrtrack.scenario.scenario import load_scenario
    from wmrtrack.studies.sweep.store import Folder

    store = Folder(folder)
    if store.plan() is None:
        raise ScenarioError([f"{store.path}: not a sweep folder (no sweep.json)"])
    if store.incomplete:
        raise ScenarioError(
            [f"{store.path}: the sweep there is unfinished; finish it with wmrtrack sweep ... --resume"]
        )
    return _load(store, plan(load_scenario(store.path / "scenario.toml"), yes=True), time.perf_counter())


def _load(folder, pl: Plan, start: float, ran: int = 0) -> SweepResult:
    """The result from the shard files in ``folder``."""
    import pyarrow.parquet as pq

    from wmrtrack.studies.sweep.tables import point_rows

    samples = _merge([pq.read_table(folder.shard_path(s.name)) for s in pl.shards])
    assert samples is not None  # a plan has at least one shard
    samples = samples.replace_schema_metadata(None)
    return SweepResult(
        pl,
        samples,
        point_rows(samples, pl.keys, pl.values),
        ran=ran,
        reused=len(pl.shards) - ran,
        seconds=time.perf_counter() - start,
    )
