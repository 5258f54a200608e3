"""Checks that need the reference evaluated, without simulating."""

from __future__ import annotations

import json
import re
from pathlib import Path

from wmrtrack.errors import ScenarioError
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
    from wmrtrack.engine.rows import resolve_velocity

    sim = scenario.simulation
    problems: list[str] = []
    table = None
    with np.errstate(all="ignore"):
        try:
            table = reference_table(scenario.reference.build(), sim.n_steps, sim.dt)
        except ScenarioError as err:
            problems.extend(err.problems)
        except (ValueError, TypeError, ArithmeticError) as err:
            problems.append(f"[reference] cannot be evaluated: {err}")
    if table is not None:
        state0 = scenario.initial.state()
        code, *_ = scenario.steering.commands(table[0], *state0)
        if code != 0:
            problems.append(f"[initial] theta = {state0[2]:g}: the steering law "
                            f"{json.dumps(getattr(scenario.steering, 'type', ''))} is singular "
                            "at the initial pose")
        else:
            try:
                resolve_velocity(scenario, table[0])
            except ScenarioError as err:
                problems.extend(err.problems)
    if problems:
        raise ScenarioError(locate_problems(problems, source), source)


_NAMED = re.compile(r"^\[([^\]]+)\](?:\s+([A-Za-z_][A-Za-z0-9_]*))?")


def locate_problems(problems: list[str], source) -> list[str]:
    """Prefix ``source:line:`` to lines that start with "[table] key", when
    ``source`` is a readable TOML file holding that table or key."""
    if not source:
        return problems
    try:
        lines = key_lines(Path(source).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError):
        lines = {}
    out = []
    for p in problems:
        m = _NAMED.match(p)
        n = None
        if m:
            loc = tuple(m.group(1).split(".")) + ((m.group(2),) if m.group(2) else ())
            n = locate(lines, loc)
        out.append(f"{source}:{n}: {p}" if n else f"{source}: {p}")
    return out
