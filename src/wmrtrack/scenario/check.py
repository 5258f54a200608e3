"""Checks that need the reference evaluated, without simulating, and the
placing of a problem's location at its line of the scenario file."""

from __future__ import annotations

import json
from os import PathLike
from pathlib import Path

from wmrtrack.errors import Problem, ScenarioError
from wmrtrack.scenario.scenario import Scenario
from wmrtrack.scenario.toml_lines import key_lines, locate


def check_scenario(scenario: Scenario, source: str | None = None) -> None:
    """The checks that need the reference evaluated, without simulating.

    The reference must build, be finite and keep a non-zero speed on the
    whole run; the steering law must be defined at the initial pose; rule
    gains (Eq 21-22) must be computable.  Raises
    :class:`~wmrtrack.errors.ScenarioError`; with ``source`` (the scenario's
    file) its lines start with ``file:line:``.
    """
    import numpy as np

    from wmrtrack.reference.table import reference_table
    from wmrtrack.scenario.gains import resolve_velocity

    sim = scenario.simulation
    problems: list[Problem] = []
    table = None
    with np.errstate(all="ignore"):
        try:
            table = reference_table(scenario.reference.build(), sim.n_steps, sim.dt, portable=False)
        except ScenarioError as err:
            problems.extend(err.issues)
        except (ValueError, TypeError, ArithmeticError) as err:
            problems.append(Problem(("reference",), f"[reference] cannot be evaluated: {err}"))
    if table is not None:
        state0 = scenario.initial.state()
        code, *_ = scenario.steering.commands(table[0], *state0)
        if code != 0:
            problems.append(
                Problem(
                    ("initial", "theta"),
                    (
                        f"[initial] theta = {state0[2]:g}: the steering law "
                        f"{json.dumps(getattr(scenario.steering, 'type', ''))} "
                        "is singular at the initial pose"
                    ),
                )
            )
        else:
            try:
                resolve_velocity(scenario, table[0])
            except ScenarioError as err:
                problems.extend(err.issues)
    if problems:
        err = ScenarioError(problems)
        raise located(err, source) if source else err


def located(err: ScenarioError, source: str | PathLike[str], text: str | None = None) -> ScenarioError:
    """``err`` with each line prefixed ``source:line:`` (the line of the table
    or key the problem is at, or of the first key inside it, in the TOML file
    ``source``, whose ``text`` is read unless given) or ``source:``.  An
    error whose lines already name a file is returned as it is."""
    if err.source is not None or not source:
        return err
    try:
        lines = key_lines(text if text is not None else Path(source).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError):
        lines = {}
    out = []
    for p in err.issues:
        n = None
        if p.loc:
            n = locate(lines, p.loc) or min(
                (n for k, n in lines.items() if k[: len(p.loc)] == p.loc), default=None
            )
        out.append(f"{source}:{n}: {p.text}" if n else f"{source}: {p.text}")
    return ScenarioError(err.issues, str(source), out)
