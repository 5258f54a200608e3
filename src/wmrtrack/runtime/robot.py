"""One scenario's robot, compiled: the object every consumer of the engine's
compiled evaluation outside the batch takes.

:meth:`CompiledRobot.from_scenario` is the one place where a scenario
becomes its compiled parts: the batch of one robot
(:meth:`wmrtrack.engine.batch.Batch.from_scenario`: components, rule gains
resolved, the true robot's parameter rows), the generated module of those
components (:func:`wmrtrack.runtime.compiled.module_for`: ``update``,
``rates``, ``plant_rates``, ``record`` and the plant's period step, on the
kernel module of the same combination), one row of each parameter table,
and the reference's compiled at-function with its arguments
(:func:`wmrtrack.runtime.reference.compiled_reference`).

Two parts exist per scenario:

* ``"robot"``: every component as the engine runs it, the scenario's plant
  (Eq 3 with its effects) and sensor included, for the simulated robot
  (:class:`wmrtrack.plants.model_stepper.SimPlant`) and the closed loop of
  :func:`wmrtrack.interop.control.to_nlsys`;
* ``"controller"``: steering law, velocity law and actuator on the ideal
  plant with the exact sensor (the measurements are taken as given), for
  :class:`wmrtrack.runtime.Controller`, the MuJoCo plant, the controller of
  ``to_nlsys`` and ``wmrtrack export c``.

A CompiledRobot pickles by what it is made of (the components by name, the
tables, the scenario whose ``[reference]`` is built again, or the caller's
reference object, dt, the period): unpickled in a Dask worker
or a ``--workers`` process, it loads the same generated module from the
disk cache, or generates it there from the same source.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from wmrtrack.errors import ScenarioError

if TYPE_CHECKING:
    from wmrtrack.engine.batch import SteerData
    from wmrtrack.reference.compiled import Evaluable
    from wmrtrack.scenario.scenario import Scenario

__all__ = ["PARTS", "CompiledRobot"]

PARTS = ("robot", "controller")


def _rows(tables: Sequence[np.ndarray]) -> tuple[np.ndarray, ...]:
    return tuple(np.ascontiguousarray(np.atleast_2d(t)[:1], dtype=np.float64) for t in tables)


@dataclass(eq=False)
class CompiledRobot:
    """A scenario's compiled robot (see the module's docstring).

    ``components`` are the five kernel components in ``rows.KINDS`` order
    (steering, velocity, plant, actuator, sensor; plant and sensor None in
    the ``"controller"`` part: the ideal plant, the exact sensor);
    ``tables`` one row of each parameter table in the same order;
    ``ref_fn(t, *ref_args, out)`` writes the reference at t [s] (nine
    columns, :data:`~wmrtrack.runtime.reference.REF_WIDTH`); ``dt`` [s] is
    the engine's step and ``period`` [s] the control period
    (``[simulation] control_period``, else dt); ``steer`` the robot's path
    data as the engine takes it (:class:`~wmrtrack.engine.batch.SteerData`
    of one robot: a sampled law's state row, period and working memory, or
    a continuous law's goal checker, and the path), None off a path.
    """

    components: tuple[Any, ...]
    tables: tuple[np.ndarray, ...]
    reference: Any  # a built reference (Evaluable), or None: the scenario's [reference]
    dt: float
    period: float
    scenario: Scenario | None = None
    part: str = "robot"
    steer: SteerData | None = None
    module: ModuleType = field(init=False, repr=False)
    ref_fn: Callable[..., None] = field(init=False, repr=False)
    ref_args: tuple[Any, ...] = field(init=False, repr=False)
    ref_compiled: bool = field(init=False, repr=False)
    _own_reference: bool = field(init=False, repr=False, default=False)

    def __post_init__(self) -> None:
        from wmrtrack.runtime.compiled import module_for
        from wmrtrack.runtime.reference import compiled_reference

        if self.part not in PARTS:
            raise ValueError(f"part = {self.part!r}: one of {', '.join(PARTS)}")
        self.components = tuple(self.components)
        self.tables = _rows(self.tables)
        self.dt = float(self.dt)
        self.period = float(self.period)
        self.module = module_for(*self.components, paths=self.steer is not None)
        self._own_reference = self.reference is None
        if self.reference is None:
            if self.scenario is None:
                raise ValueError("a CompiledRobot needs a reference, or a scenario to build it from")
            self.reference = self.scenario.reference.build()
        self.ref_fn, ref_args, self.ref_compiled = compiled_reference(self.reference)
        self.ref_args = tuple(ref_args)

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, reference: Evaluable | None = None, part: str = "robot"
    ) -> CompiledRobot:
        """The compiled robot of ``scenario`` (its nominal robot with rule gains
        resolved; the true robot's plant row for an uncertain ``[robot]``);
        ``reference`` (an object with ``evaluate(t)``) replaces ``[reference]``."""
        from wmrtrack.engine.batch import Batch
        from wmrtrack.engine.rows import KINDS, moves_at_commands

        if part not in PARTS:
            raise ValueError(f"part = {part!r}: one of {', '.join(PARTS)}")
        if moves_at_commands(scenario) and part != "controller":
            raise ScenarioError(
                [
                    '[plant] type = "kinematic": runs in the batch engine (run, compare, montecarlo, '
                    "sweep, tune) and as a Controller of commands, not yet as a stepped robot "
                    "(ROS 2, python-control)"
                ]
            )
        batch = Batch.from_scenario(scenario, reference=reference)
        comps = [batch.components[k][0] for k in KINDS]
        if part == "controller":
            comps[KINDS.index("plant")] = comps[KINDS.index("sensor")] = None
        tables = batch.engine_tables()
        sim = scenario.simulation
        return cls(
            tuple(comps),
            tuple(tables[k] for k in KINDS),
            reference,
            sim.dt,
            sim.control_period or sim.dt,
            batch.scenarios[0],
            part,
            batch.steer,
        )

    def with_reference(self, reference: Any) -> CompiledRobot:
        """The same robot following another built ``reference`` (e.g. a path
        received at run time): the same module and tables.  A robot on a path
        follows the new reference's ``vertices`` (a path reference's) from a
        fresh state row; a sampled law needs them."""
        return CompiledRobot(*self._fields(reference, self._steer_on(reference)))

    def _fields(self, reference: Any, steer: SteerData | None) -> tuple[Any, ...]:
        """The constructor's arguments of this robot with ``reference`` and ``steer``."""
        return (
            self.components,
            self.tables,
            reference,
            self.dt,
            self.period,
            self.scenario,
            self.part,
            steer,
        )

    def _steer_on(self, reference: Any) -> SteerData | None:
        """:attr:`steer` with the path of ``reference`` (None where it has none
        and the steering law is continuous)."""
        from wmrtrack.engine.batch import SteerData, path_rows

        if self.steer is None or self.steer.spans[0, 1] == 0:
            return self.steer
        vertices = getattr(reference, "vertices", None)
        every, look = (int(q) for q in self.steer.spans[0, 2:])
        if vertices is None:
            if every > 0:
                name = getattr(getattr(self.scenario, "steering", None), "type", "")
                raise ScenarioError([f"[steering] {name} follows a path: its reference must be a path"])
            return None
        path = path_rows(vertices, bool(getattr(reference, "closed", False)))
        law = getattr(self.scenario, "steering", None)
        scratch = law.scratch_size(path.shape[0]) if law is not None else self.steer.scratch
        return SteerData.of([(self.steer.state[0], path, every, look)], scratch)

    @property
    def path(self) -> np.ndarray | None:
        """The (n, 3) path (x, y, yaw [m, rad]) the robot follows; None off a path."""
        if self.steer is None or self.steer.spans[0, 1] == 0:
            return None
        return self.steer.paths.reshape(-1, 3)

    def table(self, kind: str) -> np.ndarray:
        """The one-row parameter table of ``kind`` (one of ``rows.KINDS``)."""
        from wmrtrack.engine.rows import KINDS

        return self.tables[KINDS.index(kind)]

    def __reduce__(self) -> tuple[Any, ...]:
        # a reference built from the scenario is built again there (its sympy
        # functions do not pickle); a caller's reference object pickles as it is
        reference = None if self._own_reference else self.reference
        return (CompiledRobot, self._fields(reference, self.steer))
