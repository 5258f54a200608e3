"""The study tables of a scenario parsed, each by its own study: what
``wmrtrack check`` and ``wmrtrack run`` refuse besides the scenario itself."""

from __future__ import annotations

from os import PathLike
from typing import TYPE_CHECKING

from wmrtrack.errors import ScenarioError

if TYPE_CHECKING:
    from wmrtrack.scenario.scenario import Scenario


def check_study_tables(sc: Scenario, path: str | PathLike[str]) -> None:
    """Parse ``[montecarlo]``, ``[sweep]`` (every point a valid scenario) and
    ``[tune]`` where ``sc`` has them; a problem raises :class:`ScenarioError`
    with the file ``path`` and line."""
    from wmrtrack.scenario.check import located

    try:
        if "montecarlo" in sc.extras:
            from wmrtrack.studies.montecarlo import MonteCarloSpec

            MonteCarloSpec.of(sc)
        if "sweep" in sc.extras:
            from wmrtrack.studies.sweep import plan

            plan(sc, yes=True)
        if "tune" in sc.extras:
            from wmrtrack.studies.tune.spec import TuneSpec

            TuneSpec.of(sc)
    except ScenarioError as err:
        raise located(err, path) from None
