"""The study tables of a scenario parsed, each by its own study: what
``wmrtrack check`` and ``wmrtrack run`` refuse besides the scenario itself."""

from __future__ import annotations

from os import PathLike
from typing import TYPE_CHECKING

from wmrtrack.errors import ScenarioError

if TYPE_CHECKING:
    from wmrtrack.scenario.scenario import Scenario


def check_study_tables(sc: Scenario, path: str | PathLike[str]) -> None:
    """Parse each study table of ``sc`` by its study's registered check
    (:data:`~wmrtrack.scenario.scenario.STUDY_CHECKS`: ``[montecarlo]``,
    ``[sweep]`` with every point a valid scenario, ``[tune]``); a problem
    raises :class:`ScenarioError` with the file ``path`` and line."""
    from wmrtrack.scenario.check import located
    from wmrtrack.scenario.scenario import STUDY_CHECKS, load_study_tables

    try:
        if any(name not in STUDY_CHECKS for name in sc.extras):
            load_study_tables()
        for name in sc.extras:
            check = STUDY_CHECKS.get(name)
            if check is not None:
                check(sc)
    except ScenarioError as err:
        raise located(err, path) from None
