"""Shared fixtures: the paper's runs are computed once per test session."""

import pytest


@pytest.fixture(scope="session")
def paper_runs():
    """Results of every case of wmrtrack.paper.cases(), by name."""
    from wmrtrack import simulate
    from wmrtrack.studies import paper

    return {name: simulate(sc) for name, sc in paper.cases().items()}
