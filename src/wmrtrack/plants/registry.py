"""Plant backends by ``[plant] type``: the one place that decides how a plant is simulated.

Each ``[plant]`` type (:data:`wmrtrack.scenario.tables.PLANTS` holds their
tables) has a :class:`PlantBackend` here, registered under the same name:

* ``model``, the Eq 3 plant with its effects (:class:`ModelBackend`): the
  batch engine runs it compiled, the kernel's ``plant`` component inlined;
  stepped period by period it is :class:`~wmrtrack.plants.model_stepper.SimPlant`;
* ``kinematic``, Eq 2 alone (:class:`KinematicBackend`): the batch engine's
  kernel that moves the robot at the commands;
* ``mujoco``, a MuJoCo robot (:class:`MujocoBackend`): stepped outside the
  engine, by :func:`~wmrtrack.plants.mujoco.simulate_mujoco` for a whole run
  and :class:`~wmrtrack.plants.mujoco_stepper.MujocoSimPlant` period by period.

A study asks :func:`backend_of` (a scenario) or :func:`backend_for` (a
``[plant]`` table): :attr:`PlantBackend.compiled` says whether the batch
engine runs it, :meth:`PlantBackend.simulate` runs one scenario,
:meth:`PlantBackend.stepper` gives the stepper
(:class:`~wmrtrack.plants.stepper.Stepper`) the ROS 2 simulated robot runs.
A plugin's plant type registers its backend with :func:`register_backend`.
This module imports nothing heavy: each backend loads its code when used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from wmrtrack.errors import Problem, ScenarioError
from wmrtrack.model.config import knows

if TYPE_CHECKING:
    from wmrtrack.plants.stepper import Stepper
    from wmrtrack.reference.compiled import Evaluable
    from wmrtrack.report.result import Result
    from wmrtrack.scenario.scenario import Scenario

__all__ = [
    "PLANT_BACKENDS",
    "KinematicBackend",
    "ModelBackend",
    "MujocoBackend",
    "PlantBackend",
    "backend_for",
    "backend_of",
    "register_backend",
    "simulate",
]

DEFAULT_TYPE = "model"
"""The ``[plant]`` type of a scenario or condition that names none."""


class PlantBackend:
    """How one ``[plant]`` type is simulated (a subclass per type, one instance registered)."""

    name: str = ""
    """The ``[plant] type`` it serves."""
    label: str = ""
    """What simulates it, in messages (e.g. "MuJoCo")."""
    compiled: bool = False
    """True: the batch engine runs it (the kernel's compiled plant component);
    False: it is stepped outside the engine, one run at a time."""
    effects: tuple[str, ...] | None = None
    """The effect tables it simulates (None: all of them)."""
    samples_per_task: int | None = None
    """Monte Carlo samples per executor task (None: the study's default)."""
    not_stepped: str = ""
    """Why it cannot be stepped period by period (the ROS 2 simulated robot): one
    line, or "" where :meth:`stepper` gives a stepper."""

    def simulate(self, scenario: Scenario, reference: Evaluable | None = None) -> Result:
        """One run of ``scenario`` (``reference`` overrides ``[reference]``)."""
        raise NotImplementedError

    def stepper(self, scenario: Scenario, wheel_bandwidth: float = 50.0) -> Stepper:
        """``scenario``'s robot stepped period by period; ``wheel_bandwidth``
        [rad/s] sets the velocity mode's wheel loop."""
        raise NotImplementedError

    def result_kind(self) -> type[Result]:
        """The class of its runs' results (what a saved run is read back as)."""
        from wmrtrack.report.result import Result

        return Result


class ModelBackend(PlantBackend):
    """The Eq 3 plant with its effects: the batch engine's compiled plant."""

    name = "model"
    label = "the engine"
    compiled = True

    def simulate(self, scenario: Scenario, reference: Evaluable | None = None) -> Result:
        """One robot's batch through the kernel (traced)."""
        from wmrtrack.engine.batch import Batch
        from wmrtrack.engine.run import run_batch
        from wmrtrack.report.result import Result

        batch = Batch.from_scenario(scenario, reference=reference)
        return Result.from_batch(batch, run_batch(batch, traced=(0,)), 0)

    def stepper(self, scenario: Scenario, wheel_bandwidth: float = 50.0) -> Stepper:
        from wmrtrack.plants.model_stepper import SimPlant

        return SimPlant(scenario, wheel_bandwidth=wheel_bandwidth)


class KinematicBackend(ModelBackend):
    """Eq 2 alone (``[plant] type = "kinematic"``): the batch engine's kinematic kernel."""

    name = "kinematic"
    effects = ("sensor",)  # friction, disturbance and the actuator act on torques
    not_stepped = (
        '[plant] type = "kinematic": runs in the batch engine (run, compare, montecarlo, '
        "sweep, tune), not yet as the ROS 2 simulated robot"
    )

    def stepper(self, scenario: Scenario, wheel_bandwidth: float = 50.0) -> Stepper:
        raise ScenarioError([Problem(("plant", "type"), self.not_stepped)])


class MujocoBackend(PlantBackend):
    """A MuJoCo robot (extra ``mujoco``): stepped outside the engine."""

    name = "mujoco"
    label = "MuJoCo"
    compiled = False
    effects = ("actuator",)  # the controller's torque limits; no disturbance, friction or sensor
    samples_per_task = 8  # about a second of CPU each

    def simulate(self, scenario: Scenario, reference: Evaluable | None = None) -> Result:
        from wmrtrack.plants.mujoco import simulate_mujoco

        return simulate_mujoco(scenario, reference)

    def stepper(self, scenario: Scenario, wheel_bandwidth: float = 50.0) -> Stepper:
        from wmrtrack.plants.mujoco_stepper import MujocoSimPlant

        return MujocoSimPlant(scenario, wheel_bandwidth=wheel_bandwidth)

    def result_kind(self) -> type[Result]:
        from wmrtrack.plants.mujoco import MujocoResult

        return MujocoResult


PLANT_BACKENDS: dict[str, PlantBackend] = {}
"""The plant backends by ``[plant] type``."""


def register_backend(backend: PlantBackend) -> PlantBackend:
    """Make ``backend`` the simulation of ``[plant] type = backend.name``; a name
    taken by a backend of another class is refused (ValueError naming it).
    Returns ``backend``."""
    taken = PLANT_BACKENDS.get(backend.name)
    if taken is not None and type(taken) is not type(backend):
        kind = type(taken)
        raise ValueError(f"plant backend {backend.name!r} is taken by {kind.__module__}.{kind.__qualname__}")
    PLANT_BACKENDS[backend.name] = backend
    return backend


register_backend(ModelBackend())
register_backend(KinematicBackend())
register_backend(MujocoBackend())


def backend_for(plant: object) -> PlantBackend:
    """The backend of a ``[plant]`` table (its ``type``; None or no type: ``model``).
    A type with no backend is a :class:`~wmrtrack.errors.ScenarioError` (one line),
    after the plugins' entry points are loaded."""
    name = getattr(plant, "type", None) or DEFAULT_TYPE
    if not knows(PLANT_BACKENDS, name):
        raise ScenarioError(
            [Problem(("plant", "type"), f"[plant] type = {name!r}: no plant backend is registered for it")]
        )
    return PLANT_BACKENDS[name]


def backend_of(scenario: Scenario) -> PlantBackend:
    """The backend of ``scenario``'s ``[plant]``."""
    return backend_for(scenario.plant)


def simulate(scenario: Scenario, reference: Evaluable | None = None) -> Result:
    """One run of ``scenario`` by its backend (:meth:`PlantBackend.simulate`)."""
    return backend_of(scenario).simulate(scenario, reference)
