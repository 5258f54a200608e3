"""The batch: the one place where scenarios become engine inputs.

A :class:`Batch` holds, for N robots on one reference and one time base,
the initial states ``X0`` (N, 7), one parameter table per component kind
(:data:`~wmrtrack.engine.rows.KINDS`, each (N, columns) in that kind's
layout), the components that read them and, per robot, the scenario it came
from with its rule-chosen gains resolved.  Build it from one scenario
(:meth:`Batch.from_scenario`) or many (:meth:`Batch.from_scenarios`, which
rebuilds a row only where a table it reads differs), join batches with
:func:`concat`, cut one with ``batch[a:b]``, and run it with
:func:`wmrtrack.engine.run.run_batch`.  Every study goes through it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from wmrtrack.engine.codegen import dispatch_rows, kernel_for
from wmrtrack.engine.rows import (
    BUILDERS,
    KINDS,
    PROMOTE,
    STREAM_COLUMNS,
    initial_state,
    moves_at_commands,
    promoted,
    resolve_velocity,
)
from wmrtrack.errors import ScenarioError
from wmrtrack.reference.table import reference_table, spec_table

if TYPE_CHECKING:
    from wmrtrack.reference.compiled import Evaluable
    from wmrtrack.scenario.scenario import Scenario
    from wmrtrack.scenario.tables import Simulation

__all__ = ["Batch", "SteerData", "TimeBase", "concat", "kernel_of", "path_rows"]


@dataclass(frozen=True)
class SteerData:
    """The run data of sampled steering laws (``rpp``), one row per robot:
    ``state`` (N, m) each law's state row at the start (zero-padded);
    ``paths`` every robot's path vertices, one path after another, each
    (n, 3) path (x, y, yaw [m, rad]) vertex after vertex; ``spans``
    (N, 4) int64: the offset of robot i's path in ``paths``, its vertex
    count n, the steps of dt per sample of a sampled law (0: a continuous
    law) and per look of a continuous law's goal checker (0: none);
    ``scratch`` the float64 elements of working memory the laws need per
    thread (``mppi``'s samples; :meth:`~wmrtrack.laws.steering.SteeringLaw.scratch_size`).
    Paths are data, never compiled in: a new path compiles nothing."""

    state: np.ndarray
    paths: np.ndarray
    spans: np.ndarray
    scratch: int = 0

    @classmethod
    def continuous(cls, n: int) -> SteerData:
        """The data of ``n`` robots on continuous laws."""
        return cls(np.zeros((n, 0)), np.zeros(0), np.zeros((n, 4), dtype=np.int64))

    @classmethod
    def of(
        cls, rows: Sequence[tuple[np.ndarray, np.ndarray | None, int, int]], scratch: int = 0
    ) -> SteerData:
        """From (state row, (n, 3) path or None, steps per sample, steps per
        goal look) per robot; robots with the same path object share its vertices."""
        width = max((len(r[0]) for r in rows), default=0)
        state = np.zeros((len(rows), width))
        spans = np.zeros((len(rows), 4), dtype=np.int64)
        pieces: list[np.ndarray] = []
        at: dict[int, int] = {}
        size = 0
        for i, (s, path, every, goal_every) in enumerate(rows):
            state[i, : len(s)] = s
            if path is not None:
                if id(path) not in at:
                    at[id(path)] = size
                    pieces.append(np.asarray(path, dtype=np.float64).ravel())
                    size += path.size
                spans[i] = (at[id(path)], path.shape[0], every, goal_every)
        paths = np.concatenate(pieces) if pieces else np.zeros(0)
        return cls(state, paths, spans, scratch)

    def __getitem__(self, index: slice) -> SteerData:
        return SteerData(self.state[index], self.paths, self.spans[index], self.scratch)

    @staticmethod
    def concat(parts: Sequence[SteerData]) -> SteerData:
        """The data of the robots of ``parts``, in order."""
        width = max((p.state.shape[1] for p in parts), default=0)
        states, spans, paths, size = [], [], [], 0
        for p in parts:
            st = np.zeros((p.state.shape[0], width))
            st[:, : p.state.shape[1]] = p.state
            states.append(st)
            sp = p.spans.copy()
            sp[sp[:, 1] > 0, 0] += size
            spans.append(sp)
            paths.append(p.paths)
            size += p.paths.size
        return SteerData(
            np.concatenate(states),
            np.concatenate(paths),
            np.concatenate(spans),
            max((p.scratch for p in parts), default=0),
        )


def steer_data_row(sc: Scenario, dt: float) -> tuple[np.ndarray, np.ndarray | None, int, int]:
    """(state row, path, steps per sample) of ``sc``'s steering law: the path
    is its ``path`` reference's vertices (a closed one ends where it began,
    one lap), which a sampled law needs and every law's path metrics read; a
    sampled law's period is a whole number of dt and of the control period."""
    law = sc.steering
    period = law.sample_period()
    vertices = getattr(sc.reference, "vertices", None)
    if period <= 0.0:
        if vertices is None:
            return np.zeros(0), None, 0, 0
        # a continuous law on a path: the goal checker's row, for t_goal and the path metrics
        from wmrtrack.laws.path_follow import PATH_FOLLOW, PATH_FOLLOW_DEFAULTS, PATH_STATE, initial_state
        from wmrtrack.model.layout import row
        from wmrtrack.scenario.tables import Goal

        goal = sc.goal or Goal()
        look = _steps(goal.period, dt, f"[goal] period = {goal.period:g} s", "dt")
        values = {
            **PATH_FOLLOW_DEFAULTS,
            **{k: float(v) for k, v in goal.model_dump().items() if k != "period"},
        }
        state = np.concatenate([row(PATH_FOLLOW, values), row(PATH_STATE, initial_state())])
        return state, _path_of(sc), 0, look
    if vertices is None:
        raise ScenarioError(
            [
                f"[steering] {getattr(law, 'type', '')} follows a path: give [reference] "
                f'type = "path" (not {getattr(sc.reference, "type", "")!r})'
            ]
        )
    name = getattr(law, "type", "")
    for base, what in ((dt, "dt"), (sc.simulation.control_period or dt, "[simulation] control_period")):
        _steps(period, base, f"[steering] {name}: period = {period:g} s", what)
    return law.state_row(), _path_of(sc), _steps(period, dt, "", ""), 0


def _path_of(sc: Scenario) -> np.ndarray:
    """The (n, 3) path of ``sc``'s ``path`` reference (one lap of a closed one)."""
    return path_rows(
        sc.reference.vertices(),  # pyright: ignore[reportAttributeAccessIssue]
        getattr(sc.reference, "closed", False),
    )


def path_rows(vertices: Sequence[Sequence[float]] | np.ndarray, closed: bool) -> np.ndarray:
    """The (n, 3) path (x, y, yaw [m, rad]) of a polyline's vertices [[x, y(, yaw)], ...]
    as the laws follow it: a ``closed`` one ends where it began (one lap)."""
    from wmrtrack.laws.path_follow import path_array

    pts = [list(p) for p in vertices]
    if closed:
        pts.append(pts[0])
    return path_array(pts)


def _steps(period: float, base: float, label: str, what: str) -> int:
    """``period`` in whole steps of ``base``; a ScenarioError naming ``what`` if it is not one."""
    m = round(period / base)
    if m < 1 or abs(m * base - period) > 1e-9 * max(period, base):
        raise ScenarioError([f"{label} is not a whole multiple of {what} = {base:g} s"])
    return m


@dataclass(frozen=True)
class TimeBase:
    """The time base of a run: RK4 step ``dt`` [s], ``n_steps`` steps, the
    controller held for ``hold`` steps (0 = evaluated at every stage), every
    ``record_every``-th step recorded, metrics "after settling" from
    ``t_settle`` [s] with the tolerance ``settle_tolerance`` [m]."""

    dt: float
    n_steps: int
    hold: int = 0
    record_every: int = 1
    t_settle: float = 0.0
    settle_tolerance: float = 0.01

    @property
    def t_final(self) -> float:
        return self.n_steps * self.dt

    @classmethod
    def of(cls, simulation: Simulation) -> TimeBase:
        """The time base of a scenario's ``[simulation]`` table."""
        s = simulation
        return cls(
            float(s.dt),
            int(s.n_steps),
            int(s.hold),
            int(s.record_every),
            float(s.t_settle),
            float(s.settle_tolerance),
        )


@dataclass
class Batch:
    """N robots on one reference (``ref``, on the RK4 stage grid) and one time base.

    ``tables[kind]`` is (N, columns) in the layout of that kind's components;
    ``components[kind]`` the compiled components (several where robots run
    different laws: ``codes[kind][i]`` is robot i's index among them);
    ``scenarios[i]`` robot i's scenario with rule gains resolved (None for a
    batch built from tables).
    """

    time: TimeBase
    ref: np.ndarray
    X0: np.ndarray
    tables: dict[str, Any]
    """Kind -> an (N, columns) array, or a list of rows of different widths."""
    components: dict[str, tuple[Any, ...]]
    codes: dict[str, np.ndarray] = field(default_factory=dict)
    scenarios: list[Scenario] = field(default_factory=list)
    steer: SteerData | None = None
    """Sampled steering laws' state rows and paths (None: every law continuous)."""

    def __len__(self) -> int:
        return self.X0.shape[0]

    def __getitem__(self, index: int | slice) -> Batch:
        if not isinstance(index, slice):
            index = slice(index, index + 1)
        return Batch(
            self.time,
            self.ref,
            self.X0[index],
            {k: t[index] for k, t in self.tables.items()},
            dict(self.components),
            {k: c[index] for k, c in self.codes.items()},
            self.scenarios[index] if self.scenarios else [],
            None if self.steer is None else self.steer[index],
        )

    def steer_data(self) -> SteerData:
        """:attr:`steer`, or the data of robots on continuous laws."""
        return SteerData.continuous(len(self)) if self.steer is None else self.steer

    @classmethod
    def from_scenario(cls, scenario: Scenario, stream: int = 0, reference: Evaluable | None = None) -> Batch:
        """One robot.  ``reference`` (any object with ``evaluate(t) -> (len(t), 7)``)
        overrides ``[reference]``; ``stream`` numbers the robot's random draws."""
        return cls.from_scenarios([scenario], [stream], reference)

    @classmethod
    def from_scenarios(
        cls,
        scenarios: Iterable[Scenario],
        streams: Sequence[int] | None = None,
        reference: Evaluable | None = None,
        ref: np.ndarray | None = None,
    ) -> Batch:
        """One robot per scenario; all share the first one's reference and time
        base (raises ScenarioError if a scenario's row cannot be built).
        ``streams`` number the robots' random draws (default 0, 1, 2, ...);
        ``ref`` gives the reference table already evaluated."""
        batch, errors = cls.build(scenarios, streams, reference, ref)
        if errors:
            raise next(iter(errors.values()))
        assert batch is not None  # every robot was built
        return batch

    @classmethod
    def build(
        cls,
        scenarios: Iterable[Scenario],
        streams: Sequence[int] | None = None,
        reference: Evaluable | None = None,
        ref: np.ndarray | None = None,
    ) -> tuple[Batch | None, dict[int, ScenarioError]]:
        """(batch, errors): the robots whose rows can be built, and for each
        scenario that cannot, its index -> ScenarioError (it is left out)."""
        scenarios = list(scenarios)
        first = scenarios[0]
        time = TimeBase.of(first.simulation)
        if ref is None:
            if reference is not None:
                ref = reference_table(reference, time.n_steps, time.dt)
            else:
                ref = spec_table(first.reference, time.n_steps, time.dt)
        streams = range(len(scenarios)) if streams is None else streams
        ref0 = ref[0]
        rows = {k: [] for k in KINDS}
        comps = {k: [] for k in KINDS}
        X0, kept, errors, steer_rows = [], [], {}, []
        memo: dict = {}
        for n, (sc, stream) in enumerate(zip(scenarios, streams)):
            try:
                built = {}
                for kind, b in BUILDERS.items():
                    key = (kind, tuple(id(getattr(sc, t)) for t in b.reads(sc)))
                    r = memo.get(key)
                    if r is None:
                        r = memo[key] = b.build(sc, ref0)
                    built[kind] = r
                vel = sc.velocity
                if vel.uses_rule and not moves_at_commands(
                    sc
                ):  # the gains the rule chose, once per (law, start, steering)
                    key = ("rule", id(vel), id(sc.initial), id(sc.steering))
                    vel = memo.get(key) or memo.setdefault(key, resolve_velocity(sc, ref0))
                steer_row = None
                if sc.steering.sample_period() > 0.0 or hasattr(sc.reference, "vertices"):
                    key = ("steer", id(sc.steering), id(sc.reference))
                    steer_row = memo.get(key) or memo.setdefault(key, steer_data_row(sc, time.dt))
            except ScenarioError as err:
                errors[n] = err
                continue
            for kind in KINDS:
                rows[kind].append(built[kind])
                comps[kind].append(BUILDERS[kind].component(sc))
            X0.append(initial_state(sc))
            steer_rows.append(steer_row)
            kept.append((sc if vel is sc.velocity else sc.replace(velocity=vel), stream))
        if not kept:
            return None, errors
        tables: dict[str, Any] = {
            k: np.array(rows[k]) if len({r.shape for r in rows[k]}) == 1 else rows[k] for k in KINDS
        }
        stream_column = np.array([s for _, s in kept], dtype=np.float64)
        components, codes = {}, {}
        for kind in KINDS:
            funcs = list(dict.fromkeys(comps[kind]))
            if kind in PROMOTE:
                components[kind] = (promoted(kind, funcs),)
            else:
                components[kind] = tuple(funcs)
                if len(funcs) > 1:
                    codes[kind] = np.array([funcs.index(f) for f in comps[kind]], dtype=np.int64)
        for kind, col in STREAM_COLUMNS.items():
            tables[kind] = np.array(tables[kind])
            tables[kind][:, col] = stream_column
        steer = None
        if any(r is not None for r in steer_rows):
            scratch = max(
                sc.steering.scratch_size(0 if r is None or r[1] is None else r[1].shape[0])
                for (sc, _), r in zip(kept, steer_rows)
            )
            steer = SteerData.of([(np.zeros(0), None, 0, 0) if r is None else r for r in steer_rows], scratch)
        batch = cls(time, ref, np.array(X0), tables, components, codes, [sc for sc, _ in kept], steer)
        return batch, errors

    def engine_tables(self) -> dict[str, np.ndarray]:
        """The tables the kernel receives: where robots run different laws, rows
        padded with zeros to one width and the law's code in a last column."""
        out = {}
        for kind in KINDS:
            table = self.tables[kind]
            if kind not in self.codes:
                out[kind] = np.asarray(table, dtype=np.float64)
                continue
            out[kind] = dispatch_rows(table, self.codes[kind])
        return out

    def kernel(self) -> Any:
        """The compiled kernel of this batch's components (with the path code
        where a robot follows a path, :attr:`steer`)."""
        return kernel_for(
            *(self.components[k] if len(self.components[k]) > 1 else self.components[k][0] for k in KINDS),
            paths=self.steer is not None,
        )


def kernel_of(scenario: Scenario) -> Any:
    """The compiled kernel a batch of ``scenario`` runs (compiled, or loaded from
    the disk cache, without building the batch)."""
    paths = scenario.steering.sample_period() > 0.0 or hasattr(scenario.reference, "vertices")
    return kernel_for(*(BUILDERS[k].component(scenario) for k in KINDS), paths=paths)


def concat(batches: Iterable[Batch]) -> Batch:
    """One batch of the robots of ``batches`` (same reference and time base);
    laws that differ between them are dispatched robot by robot."""
    batches = list(batches)
    first = batches[0]
    for b in batches[1:]:
        if b.time != first.time or not (b.ref is first.ref or np.array_equal(b.ref, first.ref)):
            raise ValueError("batches to join must share the reference and the time base")
    components, codes, tables = {}, {}, {}
    for kind in KINDS:
        funcs = list(dict.fromkeys(f for b in batches for f in b.components[kind]))
        if kind in PROMOTE:
            components[kind] = (promoted(kind, funcs),)
            tables[kind] = np.concatenate([b.tables[kind] for b in batches])
            continue
        components[kind] = tuple(funcs)
        rows = [r for b in batches for r in b.tables[kind]]
        tables[kind] = np.array(rows) if len({len(r) for r in rows}) == 1 else rows
        if len(funcs) > 1:
            codes[kind] = np.concatenate(
                [
                    np.array(
                        [
                            funcs.index(b.components[kind][c])
                            for c in b.codes.get(kind, np.zeros(len(b), dtype=np.int64))
                        ],
                        dtype=np.int64,
                    )
                    for b in batches
                ]
            )
    return Batch(
        first.time,
        first.ref,
        np.concatenate([b.X0 for b in batches]),
        tables,
        components,
        codes,
        [s for b in batches for s in b.scenarios],
        None
        if all(b.steer is None for b in batches)
        else SteerData.concat([b.steer_data() for b in batches]),
    )
