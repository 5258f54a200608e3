"""The outputs of reproduce, compare and Monte Carlo stay bit-identical to the
files recorded in tests/golden/ (regenerate them only when a change of the
numbers is intended, and state the largest relative difference)."""

import json
from pathlib import Path

import pytest

from wmrtrack.scenario import load_scenario
from wmrtrack.studies import compare, paper
from wmrtrack.studies.montecarlo import monte_carlo
from wmrtrack.studies.single import simulate_many

GOLDEN = Path(__file__).with_name("golden")
ROOT = Path(__file__).parents[1]


def _same_text(path: Path, golden: Path):
    new, old = path.read_text().splitlines(), golden.read_text().splitlines()
    diff = [(k, a, b) for k, (a, b) in enumerate(zip(new, old)) if a != b]
    assert len(new) == len(old) and not diff, (
        f"{golden.name} changed: {len(diff)} lines differ, first: {diff[:1]}")


def test_reproduce_paper_results_are_bit_identical(tmp_path):
    summary = paper._summary(simulate_many(paper.cases()))
    out = tmp_path / "paper_results.json"
    out.write_text(json.dumps(summary, indent=2) + "\n")
    _same_text(out, GOLDEN / "paper_results.json")


def test_compare_csv_is_bit_identical(tmp_path):
    result = compare.run_compare(compare.load_spec())
    _same_text(compare.write_csv(result.rows, tmp_path / "compare.csv"), GOLDEN / "compare.csv")


@pytest.mark.parametrize("threads", [2])
def test_montecarlo_samples_csv_is_bit_identical(tmp_path, threads):
    sc = load_scenario(ROOT / "scenarios" / "montecarlo.toml")
    result = monte_carlo(sc, samples=500, threads=threads)
    _same_text(result.to_csv(tmp_path / "samples.csv"), GOLDEN / "samples.csv")
