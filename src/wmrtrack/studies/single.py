"""From a scenario to engine inputs, and :func:`simulate` for one run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wmrtrack.engine.codegen import kernel_for, kernel_is_cached
from wmrtrack.engine.run import run_batch
from wmrtrack.errors import ScenarioError
from wmrtrack.model.robot import Robot
from wmrtrack.reference.table import reference_table, spec_table
from wmrtrack.scenario import effects
from wmrtrack.scenario.scenario import Scenario


@dataclass(frozen=True)
class Prepared:
    """Everything the engine needs for a scenario (one robot)."""

    scenario: Scenario
    kernel: object
    ref_table: np.ndarray
    X0: np.ndarray
    SP: np.ndarray
    VP: np.ndarray
    PP: np.ndarray
    velocity: object
    plant: Robot
    AP: np.ndarray | None = None
    NP: np.ndarray | None = None


def resolve_velocity(scenario: Scenario, ref_row0, state0):
    """The velocity law with any rule-chosen gains fixed (Eq 21-22).

    ``state0`` is (x, y, theta, v, omega) at t = 0.
    """
    if not scenario.velocity.uses_rule:
        return scenario.velocity
    x, y, th, v, w = state0
    code, vc, wc, _, _ = scenario.steering.commands(ref_row0, x, y, th, v, w)
    if code != 0:
        raise ScenarioError(["[velocity] the gain rule needs the initial velocity errors, but the "
                             "steering law is singular at the initial pose; give k1 and k2"])
    return scenario.velocity.resolve(v - vc, w - wc)


def prepare(scenario: Scenario, reference=None, *, components=None, stream: int = 0,
            build_kernel: bool = True) -> Prepared:
    """Resolve a scenario; ``reference`` overrides ``[reference]`` (any object
    with ``evaluate(t) -> (len(t), 7)``).

    The kernel's plant, actuator and sensor are those the scenario's effects
    need (:func:`effects.components`) unless ``components`` gives others
    able to run it (:func:`effects.union`, to share one kernel in a batch);
    ``stream`` numbers the robot's random draws (:mod:`wmrtrack.plants`).
    With ``build_kernel=False`` the kernel is left to compile elsewhere
    (``Prepared.kernel`` is None).
    """
    sim = scenario.simulation
    if reference is not None:
        table = reference_table(reference, sim.n_steps, sim.dt)
    else:
        table = spec_table(scenario.reference, sim.n_steps, sim.dt)
    state0 = scenario.initial.state()
    velocity = resolve_velocity(scenario, table[0], state0)
    plant = scenario.plant.resolve(scenario.robot)
    X0 = np.array([[*state0, 0.0, 0.0]])
    chosen = effects.components(scenario)
    if components is not None and effects.union([components, chosen]) != tuple(components):
        raise ValueError("components cannot run this scenario's effects")
    parts = kernel_components(scenario, velocity, components or chosen)
    kernel = kernel_for(*parts) if build_kernel else None
    PP = np.concatenate([plant.plant_row(), effects.plant_effects_row(scenario, stream)])
    return Prepared(
        scenario=scenario, kernel=kernel, ref_table=table, X0=X0,
        SP=scenario.steering.params_row()[None, :],
        VP=velocity.params_row(scenario.robot)[None, :],
        PP=PP[None, :], velocity=velocity, plant=plant,
        AP=effects.actuator_row(scenario)[None, :],
        NP=effects.sensor_row(scenario, stream)[None, :],
    )


def kernel_components(scenario: Scenario, velocity=None, effect_components=None) -> tuple:
    """(steer, vel, plant, actuator, sensor) for :func:`wmrtrack.sim.kernel_for`."""
    velocity = scenario.velocity if velocity is None else velocity
    return (type(scenario.steering).kernel, type(velocity).kernel,
            *(effect_components or effects.components(scenario)))


def simulate(scenario: Scenario, reference=None):
    """Run one scenario; returns a :class:`~wmrtrack.results.Result`.

    A run that diverges or meets the steering singularity still returns a
    result, with ``status`` and ``message`` saying what happened and when.
    """
    from wmrtrack.engine.result import Result

    p = prepare(scenario, reference)
    sim = scenario.simulation
    out = run_batch(p.kernel, p.ref_table, sim.dt, sim.n_steps, p.X0, p.SP, p.VP, p.PP,
                    p.AP, p.NP, hold=sim.hold, traced=(0,), trace_every=sim.record_every,
                    t_settle=sim.t_settle, settle_tol=sim.settle_tolerance)
    return Result.from_batch(p, out, 0)


_COMPILE_ONLY = """\
import json, sys
from wmrtrack.studies.single import simulate
from wmrtrack.scenario.scenario import parse_scenario
from wmrtrack.reference.table import reference_table, spec_table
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
    cannot run, the kernels compile here as usual.
    """
    import json
    import subprocess
    import sys

    groups: dict = {}
    for name, sc in scenarios.items():
        groups.setdefault(kernel_components(sc), []).append(name)
    batches = list(groups.values())
    cold = [names for parts, names in list(groups.items())[1:]
            if not kernel_is_cached(kernel_for(*parts))]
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
    results = {}
    try:
        for k, names in enumerate(batches):
            if k == 1 and other is not None:
                other.wait()
            for name in names:
                results[name] = simulate(scenarios[name])
    finally:
        if other is not None and other.poll() is None:
            other.kill()
            other.wait()
    return {name: results[name] for name in scenarios}
