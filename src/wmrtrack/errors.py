"""The exceptions wmrtrack raises for bad input."""


class ScenarioError(ValueError):
    """A scenario (file, dict or argument) that is not valid.

    ``problems`` holds one line per problem, each naming the table and key;
    ``str(err)`` joins them.
    """

    def __init__(self, problems, source: str | None = None):
        self.problems = [str(p) for p in problems]
        self.source = source
        super().__init__("\n".join(self.problems))


class SimulationError(RuntimeError):
    """A simulation that could not finish (divergence, singularity)."""
