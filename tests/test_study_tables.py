"""Study tables register themselves and are found by their entry points
(``wmrtrack.study_tables``): the scenario layer imports no study."""

import json
import subprocess
import sys

SCRIPT = """
import json, sys
import wmrtrack.scenario as S
from wmrtrack.scenario import scenario as m
before = sorted(m.STUDY_TABLES), sorted(n for n in sys.modules if n.startswith("wmrtrack.studies"))
sc = S.parse_scenario({"montecarlo": {"samples": 4, "vary": {"robot.mass": {"relative": 0.1}}}})
parsed = sorted(sc.extras), sorted(m.STUDY_CHECKS)
print(json.dumps({"before": before, "parsed": parsed, "public": sorted(S.STUDY_TABLES)}))
"""


def test_a_fresh_process_finds_the_study_tables_by_their_entry_points():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120, check=True)
    got = json.loads(out.stdout)
    assert got["before"] == [[], []]  # nothing of the studies loaded by importing the scenario layer
    assert got["parsed"] == [["montecarlo"], ["montecarlo", "sweep", "tune"]]  # loaded on the first study table
    assert got["public"] == ["identify", "montecarlo", "sweep", "tune"]


def test_reading_study_tables_from_the_package_loads_them_all():
    code = "from wmrtrack.scenario import STUDY_TABLES; print(sorted(STUDY_TABLES))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "['identify', 'montecarlo', 'sweep', 'tune']"
