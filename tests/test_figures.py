"""Figures quoted in README.md and docs/performance.md are the results files'.

A marker ``<!-- fig: <file>.<figure> -->`` before a number names the figure
in ``benchmarks/results/<file>.json`` (benchmarks/README.md); the number must
be that figure at the rounding shown.  No benchmark runs here.
"""

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("_results", ROOT / "benchmarks" / "_results.py")
results = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(results)

DOCS = ("README.md", "docs/performance.md", "docs/identify.md", "docs/controllers.md", "docs/ros2.md")

REQUIRED_IN_README = {
    "bench_compile.c_paper_compile_cpu_s",
    "bench_compile.numba_paper_compile_cpu_s",
    "bench_cold_start.reproduce_fresh_wall_s",
    "bench_cold_start.reproduce_warm_wall_s",
    "bench_cold_start.figures_warm_s",
    "bench_cold_start.check_wall_s",
    "bench_controller.ismc_step_us",
    "bench_export_c.ismc_m4_bytes",
    "bench_export_c.ismc_wmr_step_us",
    "bench_cli_compare.cold_wall_s",
    "bench_cli_compare.warm_wall_s",
    "bench_cli_montecarlo.warm_wall_s",
    "bench_serve.page_ms",
    "bench_tune.whole_s",
    "bench_tune.p95_rms_ratio",
}
"""Benchmark figures README.md must quote through a marker."""

_DATE = re.compile(
    r"\b\d{1,2} (Jan|Feb|Mar|Apr|May|Jun|Jul|Aug|Sep|Oct|Nov|Dec)[a-z]* \d{4}\b|\b\d{4}-\d{2}-\d{2}\b"
)


@pytest.mark.parametrize("doc", DOCS)
def test_every_marker_quotes_its_results_file(doc):
    markers = results.check_markdown((ROOT / doc).read_text(), where=doc)
    assert markers, f"{doc} has no figure marker"


def test_readme_quotes_the_benchmark_figures_through_markers():
    found = {f"{m['file']}.{m['figure']}" for m in results.find_markers((ROOT / "README.md").read_text())}
    missing = REQUIRED_IN_README - found
    assert not missing, sorted(missing)


def test_every_at_a_glance_row_has_a_marker_or_a_date():
    text = (ROOT / "docs/performance.md").read_text()
    section = text.split("## At a glance", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("|") and not line.startswith("|---")][1:]
    assert len(rows) >= 10
    for row in rows:
        measured = row.split("|")[2]
        assert results.MARKER.search(measured) or _DATE.search(measured), row


# ---- the checker itself, on a synthetic document ---------------------------------------------


@pytest.fixture
def folder(tmp_path):
    rec = results.Results("bench_demo", argv=["benchmarks/bench_demo.py", "--results"])
    rec.figure("cold_s", 16.24, "s", values=[15.61, 16.24, 19.8])
    rec.figure("m4_bytes", 13552, "B", lo=13472, hi=13552)
    rec.figure("ratio", 266.4, "x")
    rec.figure("failures", 0, "")
    rec.write(tmp_path / "bench_demo.json")
    return tmp_path


def check(text, folder):
    return results.check_markdown(text, folder, where="doc.md")


def test_the_writer_follows_the_schema(folder):
    doc = json.loads((folder / "bench_demo.json").read_text())
    assert doc["schema"] == results.SCHEMA == 1
    assert doc["benchmark"] == "bench_demo.py"
    assert doc["command"] == "python benchmarks/bench_demo.py --results"
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", doc["date"])
    assert {"cpu", "cores", "os", "python", "numpy", "numba", "wmrtrack", "commit"} <= set(doc["machine"])
    assert set(doc["load_1min"]) == {"before", "after"}
    cold = doc["figures"]["cold_s"]
    assert cold == {
        "value": 16.24,
        "unit": "s",
        "values": [15.61, 16.24, 19.8],
        "median": 16.24,
        "lo": 15.61,
        "hi": 19.8,
    }
    assert doc["figures"]["m4_bytes"] == {"value": 13552, "unit": "B", "lo": 13472, "hi": 13552}


def test_a_quoted_figure_matches_at_the_rounding_shown(folder):
    text = (
        "cold <!-- fig: bench_demo.cold_s -->16.2 s, <!-- fig: bench_demo.cold_s -->16 s, "
        "<!-- fig: bench_demo.cold_s -->16.24 s, range <!-- fig: bench_demo.cold_s -->16–20 s; "
        "| <!-- fig: bench_demo.m4_bytes -->13,552 B | <!-- fig: bench_demo.m4_bytes -->13,472–13,552 B |\n"
        "<!-- fig: bench_demo.ratio -->266× lower, <!-- fig: bench_demo.ratio -->266x, "
        "<!-- fig: bench_demo.failures -->0 failures"
    )
    assert len(check(text, folder)) == 9


@pytest.mark.parametrize(
    "text, message",
    [
        ("<!-- fig: bench_demo.cold_s -->16.3 s", "quoted 16.3"),  # stale
        ("<!-- fig: bench_demo.cold_s -->16.25 s", "quoted 16.25"),  # more decimals, wrong
        ("<!-- fig: bench_demo.cold_s -->17 s", "quoted 17"),
        ("<!-- fig: bench_demo.cold_s -->15–20 s", "quoted 15–20"),  # range, lo wrong
        ("<!-- fig: bench_demo.m4_bytes -->13,553 B", "quoted 13,553"),
        ("<!-- fig: bench_demo.ratio -->266 s", "unit 'x'"),  # wrong unit
        ("<!-- fig: bench_demo.cold_s -->16.2 ms", "unit 's'"),
        ("<!-- fig: bench_demo.ratio -->2–300×", "no lo/hi"),
        ("<!-- fig: bench_demo.cold_s --> about 16 s", "no number"),
        ("<!-- fig: bench_demo.cold -->16.2 s", "no such figure"),  # unknown figure
        ("<!-- fig: bench_gone.cold_s -->16.2 s", "no results file"),  # missing results file
    ],
)
def test_a_wrong_quote_fails(folder, text, message):
    with pytest.raises(results.FigureError, match=re.escape(message)):
        check("fine <!-- fig: bench_demo.cold_s -->16.2 s\n" + text, folder)


def test_a_marker_in_code_is_not_a_quote(folder):
    text = "`<!-- fig: bench_gone.x -->1 s`\n```markdown\n<!-- fig: bench_demo.cold_s -->99 s\n```\n"
    markers = check(text + "<!-- fig: bench_demo.cold_s -->16.2 s", folder)
    assert [m["line"] for m in markers] == [5]


def test_a_results_file_of_another_schema_fails(folder):
    doc = json.loads((folder / "bench_demo.json").read_text())
    (folder / "bench_demo.json").write_text(json.dumps({**doc, "schema": 2}))
    with pytest.raises(results.FigureError, match="schema 2"):
        check("<!-- fig: bench_demo.cold_s -->16.2 s", folder)


def test_rounding_and_numbers():
    assert results.parse_number("13,552") == (13552.0, 0)
    assert results.parse_number("0.15") == (0.15, 2)
    assert results.rounds_to("16.2", 16.24) and results.rounds_to("16.2", 16.15)
    assert not results.rounds_to("16.2", 16.26) and not results.rounds_to("16.2", 16.3)
    assert results.rounds_to("13,552", 13552.4) and not results.rounds_to("13,552", 13553)
