"""Single runs: :func:`simulate` one scenario, :func:`simulate_many` several."""

from __future__ import annotations

from wmrtrack.engine.batch import Batch
from wmrtrack.engine.codegen import kernel_is_cached
from wmrtrack.engine.result import Result
from wmrtrack.engine.run import run_batch

__all__ = ["simulate", "simulate_many"]


def simulate(scenario, reference=None) -> Result:
    """Run one scenario; returns a :class:`~wmrtrack.engine.result.Result`.
    ``reference`` overrides ``[reference]`` (any object with
    ``evaluate(t) -> (len(t), 7)``).

    A run that diverges or meets the steering singularity still returns a
    result, with ``status`` and ``message`` saying what happened and when.
    A MuJoCo plant (``[plant] type = "mujoco"``) runs in MuJoCo with the
    scenario's :class:`~wmrtrack.runtime.Controller`
    (:func:`wmrtrack.plants.mujoco.simulate_mujoco`).
    """
    if _on_mujoco(scenario):
        from wmrtrack.plants.mujoco import simulate_mujoco

        return simulate_mujoco(scenario, reference)
    batch = Batch.from_scenario(scenario, reference=reference)
    return Result.from_batch(batch, run_batch(batch, traced=(0,)), 0)


def _on_mujoco(scenario) -> bool:
    return getattr(scenario.plant, "type", None) == "mujoco"


_COMPILE_ONLY = """\
import json, sys
from wmrtrack.studies.single import simulate
from wmrtrack.scenario.scenario import parse_scenario
for data in json.loads(sys.stdin.read()):
    data["simulation"]["t_final"] = data["simulation"]["dt"]
    simulate(parse_scenario(data))
"""


def simulate_many(scenarios: dict) -> dict:
    """:func:`simulate` each of ``scenarios`` (name -> Scenario), by name.

    Scenarios are grouped by the kernel they need.  While this process
    compiles (or loads) the first group's kernel and runs that group,
    another process compiles the other groups' kernels that are not yet in
    the disk cache, from which this process then loads them: on a cold
    cache two kernels compile side by side on two cores.  If that process
    cannot run, the kernels compile here as usual.  Scenarios on a MuJoCo
    plant run first, one after another.
    """
    import json
    import subprocess
    import sys

    batches = {name: Batch.from_scenario(sc) for name, sc in scenarios.items() if not _on_mujoco(sc)}
    groups: dict = {}
    for name, b in batches.items():
        groups.setdefault(tuple(b.components.values()), []).append(name)
    cold = [names for names in list(groups.values())[1:]
            if not kernel_is_cached(batches[names[0]].kernel())]
    other = None
    if cold:
        payload = json.dumps([scenarios[names[0]].to_dict() for names in cold])
        try:
            other = subprocess.Popen([sys.executable, "-c", _COMPILE_ONLY], stdin=subprocess.PIPE,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True)
            other.stdin.write(payload)
            other.stdin.close()
        except OSError:
            other = None
    results = {name: simulate(sc) for name, sc in scenarios.items() if _on_mujoco(sc)}
    try:
        for k, names in enumerate(groups.values()):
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
