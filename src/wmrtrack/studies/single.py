"""Single runs: :func:`simulate` one scenario, :func:`simulate_many` several."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, TypeVar

from wmrtrack.engine.batch import Batch, concat
from wmrtrack.engine.codegen import kernel_is_cached
from wmrtrack.engine.run import run_batch
from wmrtrack.plants.registry import backend_of
from wmrtrack.report.result import Result

if TYPE_CHECKING:
    import subprocess

    from wmrtrack.reference.compiled import Evaluable
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["simulate", "simulate_many", "simulate_together"]


def simulate(scenario: Scenario, reference: Evaluable | None = None) -> Result:
    """Run one scenario; returns a :class:`~wmrtrack.report.result.Result`.
    ``reference`` overrides ``[reference]`` (any object with
    ``evaluate(t) -> (len(t), 7)``).

    A run that diverges or meets the steering singularity still returns a
    result, with ``status`` and ``message`` saying what happened and when.
    The scenario's plant backend runs it
    (:func:`wmrtrack.plants.registry.backend_of`): the batch engine for the
    Eq 3 plant, MuJoCo with the scenario's :class:`~wmrtrack.runtime.Controller`
    for a MuJoCo plant (:func:`wmrtrack.plants.mujoco.simulate_mujoco`).
    """
    return backend_of(scenario).simulate(scenario, reference)


def _compiled(scenario: Scenario) -> bool:
    """Whether the batch engine runs ``scenario``'s plant."""
    return backend_of(scenario).compiled


_COMPILE_OTHERS = """\
import json, sys
from wmrtrack.studies.single import compile_other_groups
compile_other_groups(json.loads(sys.stdin.read()))
"""


_K = TypeVar("_K")


def _groups(batches: Mapping[_K, Batch]) -> list[list[_K]]:
    """Names of the batches grouped by the kernel they need, in order of first appearance."""
    groups: dict[tuple[object, ...], list[_K]] = {}
    for name, b in batches.items():
        groups.setdefault(tuple(b.components.values()), []).append(name)
    return list(groups.values())


def compile_other_groups(payload: list[dict[str, Any]]) -> None:
    """Compile into the disk cache the kernel of every group but the first
    (:func:`_groups`) of the scenarios ``payload`` (their dicts) that is not
    cached yet, each by a one-step run; the other process of :func:`simulate_many`."""
    from wmrtrack.scenario.scenario import parse_scenario

    batches = {}
    for k, data in enumerate(payload):
        data["simulation"]["t_final"] = data["simulation"]["dt"]
        batches[k] = Batch.from_scenario(parse_scenario(data))
    for names in _groups(batches)[1:]:
        b = batches[names[0]]
        if not kernel_is_cached(b.kernel()):
            run_batch(b, traced=(0,))


def _fresh_cache() -> bool:
    """Whether the kernel cache holds no kernel at all (a fresh machine, or after
    ``wmrtrack cache clear``): then every kernel is known to be cold before
    any batch is built."""
    from wmrtrack.compile.cache import kernel_cache_dir

    folder = kernel_cache_dir()
    return not (folder.is_dir() and any(folder.glob("kernel_*.py")))


def _numba_compiles() -> bool:
    """Whether kernels are numba's (a compile of seconds, worth another process)
    rather than the C engine's (:mod:`wmrtrack.engine.native`)."""
    from wmrtrack.compile.native import engine_choice, find_compiler

    return engine_choice() == "numba" or find_compiler() is None


def _start_other(scenarios: list[Scenario]) -> subprocess.Popen[str] | None:
    """The process of :func:`compile_other_groups`, started (None if it cannot start)."""
    import json
    import subprocess
    import sys

    payload = json.dumps([sc.to_dict() for sc in scenarios])
    try:
        other = subprocess.Popen(
            [sys.executable, "-c", _COMPILE_OTHERS],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        assert other.stdin is not None  # stdin=PIPE
        other.stdin.write(payload)
        other.stdin.close()
    except OSError:
        return None
    return other


def simulate_together(scenarios: Mapping[str, Scenario]) -> dict[str, Result]:
    """:func:`simulate` each of ``scenarios`` (name -> Scenario, on the engine's
    plant, sharing the reference and the time base), by name, as one batch:
    one kernel, whose laws are dispatched robot by robot
    (:func:`~wmrtrack.engine.batch.concat`), so one compilation on a cold
    cache and one load on a warm one.  Each robot's numbers equal its own
    :func:`simulate` bit for bit (the kernel runs the same arithmetic for it)."""
    batch = concat([Batch.from_scenario(sc) for sc in scenarios.values()])
    out = run_batch(batch, traced=tuple(range(len(batch))))
    return {name: Result.from_batch(batch, out, k, slot=k) for k, name in enumerate(scenarios)}


def simulate_many(scenarios: Mapping[str, Scenario]) -> dict[str, Result]:
    """:func:`simulate` each of ``scenarios`` (name -> Scenario), by name.

    Scenarios are grouped by the kernel they need.  While this process
    compiles (or loads) the first group's kernel and runs that group,
    another process compiles the other groups' kernels that are not yet in
    the disk cache, from which this process then loads them: on a cold
    cache two kernels compile side by side on two cores.  On a kernel cache
    with no kernel at all, for scenarios of more than one pair of laws, that
    process starts at once, before this one builds its batches; otherwise
    once the batches show a kernel missing.  If
    that process cannot run, the kernels compile here as usual.  Scenarios
    on a plant stepped outside the engine (MuJoCo) run first, one after another.
    """
    engine = [sc for sc in scenarios.values() if _compiled(sc)]
    laws = {(type(sc.steering), type(sc.velocity)) for sc in engine}
    other = _start_other(engine) if len(laws) > 1 and _numba_compiles() and _fresh_cache() else None
    try:
        batches = {name: Batch.from_scenario(sc) for name, sc in scenarios.items() if _compiled(sc)}
        groups = _groups(batches)
        if other is None and any(not kernel_is_cached(batches[names[0]].kernel()) for names in groups[1:]):
            other = _start_other(engine)
        results = {name: simulate(sc) for name, sc in scenarios.items() if not _compiled(sc)}
        for k, names in enumerate(groups):
            if k == 1 and other is not None:
                other.wait()
            for name in names:
                b = batches[name]
                results[name] = Result.from_batch(b, run_batch(b, traced=(0,)), 0)
    finally:
        if other is not None and other.poll() is None:
            other.kill()
            other.wait()
    return {name: results[name] for name in scenarios}
