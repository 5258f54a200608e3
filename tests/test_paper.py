"""The paper's experiments, end to end."""

import json
import subprocess
import sys

import pytest

from wmrtrack.studies.paper import PAPER, STEADY_KEYS

# Tolerance for the uncertainty paragraph: same sign and within 25 % of the
# paper's value.  The paper's Simulink solver and read-off time are unknown and
# the errors oscillate with the path, so closer agreement is not expected; a
# wrong model or law misses by orders of magnitude or in sign.
REL = 0.25


@pytest.mark.parametrize("key", STEADY_KEYS)
def test_uncertain_steady_state_agrees_with_paper(paper_runs, key):
    ours = paper_runs["uncertain"].final[key]
    theirs = PAPER["uncertain"]["steady_state"][key]
    assert ours * theirs > 0, (ours, theirs)
    assert abs(ours / theirs - 1) < REL, (ours, theirs)


def test_every_paper_case_completes(paper_runs):
    assert {n: r.status for n, r in paper_runs.items()} == {n: "ok" for n in paper_runs}


def test_reproduce_writes_everything(tmp_path):
    out = tmp_path / "paper"
    proc = subprocess.run([sys.executable, "-m", "wmrtrack.cli", "reproduce", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    names = {p.name for p in out.iterdir()}
    assert {"fig5.png", "fig6.png", "fig7.png", "path.png", "table1.md", "paper_results.json"} <= names
    data = json.loads((out / "paper_results.json").read_text())
    assert set(data) >= {"nominal", "uncertain", "ctc", "nominal_as_published", "ctc_as_published"}
    assert data["nominal"]["gains"]["k1"] == pytest.approx(1.789, abs=5e-4)
    assert data["nominal"]["gains"]["k2"] == pytest.approx(2.625, abs=5e-4)
    assert set(data["ctc"]["gains"]) == {"k_l", "k_a"}
    assert set(data["uncertain"]["steady_state"]) == set(STEADY_KEYS)
    table = (out / "table1.md").read_text()
    assert "-2.122e-05" in table and "1.789" in table  # paper's value beside ours
    assert "| k1 | 1.79 | 1.789 |" in proc.stdout
    for png in ("fig5.png", "fig6.png", "fig7.png", "path.png"):
        assert (out / png).stat().st_size > 20_000
