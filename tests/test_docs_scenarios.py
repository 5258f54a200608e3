"""docs/scenarios.md documents every key the code accepts, and only those.

The key reference is generated from the models; when a table, law or key is
added, regenerate it with ``python -m wmrtrack.scenario.schema --write docs/scenarios.md``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import wmrtrack.scenario as S
import wmrtrack.studies.montecarlo  # noqa: F401  (registers [montecarlo] in EXTRA_TABLES)
import wmrtrack.studies.sweep  # noqa: F401  (registers [sweep])
import wmrtrack.studies.tune  # noqa: F401  (registers [tune])
from wmrtrack.scenario.schema import BEGIN, END, update_document

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"


@pytest.fixture(scope="module")
def text():
    assert "montecarlo" in S.EXTRA_TABLES
    return DOC.read_text(encoding="utf-8")


def _sections(text: str) -> dict[str, set[str]]:
    """Heading ('[velocity] type = "ctc"', '[robot]', ...) -> keys of its table."""
    block = text.split(BEGIN, 1)[1].split(END, 1)[0]
    out: dict[str, set[str]] = {}
    current = None
    for line in block.splitlines():
        m = re.match(r"^#{3,4} `\[([^\]]+)\]`(?: type = \"([^\"]+)\")?", line)
        if m:
            current = f"[{m.group(1)}]" + (f' type = "{m.group(2)}"' if m.group(2) else "")
            out.setdefault(current, set())
            continue
        m = re.match(r"^\| `([^`]+)` \|", line)
        if m and current:
            out[current].add(m.group(1))
    return {k: v for k, v in out.items() if v}


def _expected() -> dict[str, set[str]]:
    """The same, read from the registered models directly."""
    out = {}
    for name, spec in {**S.TABLES, **S.OPTIONAL_TABLES, **S.EXTRA_TABLES}.items():
        if isinstance(spec, dict):
            for kind, model in spec.items():
                out[f'[{name}] type = "{kind}"'] = set(model.model_fields)
        else:
            out[f"[{name}]"] = set(spec.model_fields)
    return out


def test_generated_reference_is_current(text):
    assert update_document(text) == text, (
        "docs/scenarios.md is out of date: run python -m wmrtrack.scenario.schema --write docs/scenarios.md")


def test_every_key_of_every_table_is_documented_and_every_documented_key_exists(text):
    documented = _sections(text)
    expected = _expected()
    for heading, keys in expected.items():
        assert heading in documented, f"{heading} is not documented"
        assert documented[heading] == keys, (heading, keys ^ documented[heading])
    nested = set(documented) - set(expected)
    for heading in nested:  # nested tables, e.g. [montecarlo.vary.<name>]
        top = heading[1:].split(".")[0].split("]")[0]
        assert top in {**S.TABLES, **S.OPTIONAL_TABLES, **S.EXTRA_TABLES}, heading


def test_every_documented_row_gives_type_default_and_unit_columns(text):
    block = text.split(BEGIN, 1)[1].split(END, 1)[0]
    rows = [line for line in block.splitlines() if line.startswith("| `")]
    assert len(rows) >= 60
    for row in rows:
        cells = row.split(" | ")
        assert len(cells) == 6, row
        assert cells[1].strip() and cells[2].strip(), row  # type and default are never blank
    units = {row.split(" | ")[0]: row.split(" | ")[3] for row in rows[:6]}
    assert units["| `mass`"] == "kg" and units["| `inertia`"] == "kg m^2"


def test_the_doc_states_the_rules_the_code_enforces(text):
    assert f"{S.MAX_RECORDED_SAMPLES:,}" in text
    for fragment in ("whole multiples of `dt`", "must be finite", "exit code", "ScenarioError",
                     "--force", "wmrtrack check", "wmrtrack init"):
        assert fragment in text, fragment
