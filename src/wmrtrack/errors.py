"""The exceptions wmrtrack raises.

Bad input of any kind (a scenario file, a dict, a keyword argument, an
output folder) raises :class:`ScenarioError`; the command line turns it into
one ``error:`` line per problem on stderr and exit code 2.  A simulation
that cannot finish raises (or reports) :class:`SimulationError`, exit code 1.

>>> from wmrtrack import load_scenario, ScenarioError
>>> try:
...     load_scenario("demo.toml")  # doctest: +SKIP
... except ScenarioError as err:
...     for line in err.problems:
...         print(line)          # e.g. "demo.toml:4: [robot] mass = -9: must be > 0"
"""

from collections.abc import Iterable
from dataclasses import dataclass
from os import PathLike


@dataclass(frozen=True)
class Problem:
    """One problem with an input: ``loc`` is where it is, as (table, key, ...)
    (``()`` when it concerns the input as a whole), ``text`` the line that
    names it, without a file or line number."""

    loc: tuple[str | int, ...]
    text: str


class ScenarioError(ValueError):
    """A scenario (file, dict or argument) that is not valid.

    ``issues`` holds the problems as :class:`Problem` objects (location,
    message), all those found in one pass; ``problems`` the lines shown to
    the user, one per problem: ``file:line:`` when the scenario came from a
    file and the location is known (``file:line:column:`` for TOML syntax
    errors), then the table and key, the value and the rule it breaks, e.g.
    ``[simulation] dt = 0: must be > 0`` or ``unknown key 'mas' in [robot];
    did you mean 'mass'?``.  ``source`` is the file the lines name (or None);
    ``str(err)`` joins the lines.  A subclass of ValueError, so ``except
    ValueError`` catches it too.  Problems given as plain strings have no
    location.
    """

    def __init__(
        self, problems: Iterable[Problem | str], source: str | None = None, lines: Iterable[str] | None = None
    ):
        self.issues: list[Problem] = [p if isinstance(p, Problem) else Problem((), str(p)) for p in problems]
        self.problems: list[str] = (
            [str(x) for x in lines] if lines is not None else [p.text for p in self.issues]
        )
        self.source: str | None = source
        super().__init__("\n".join(self.problems))

    def with_source(self, source: str | PathLike[str]) -> "ScenarioError":
        """The same problems, each line prefixed with ``source:`` unless it already names it."""
        source = str(source)
        lines = [p if p.startswith(source + ":") else f"{source}: {p}" for p in self.problems]
        return ScenarioError(self.issues, source, lines)


class SimulationError(RuntimeError):
    """A simulation that could not finish (divergence, singularity)."""
