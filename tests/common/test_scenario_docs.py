"""The scenario documentation and the example files stay true to the code."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from auv_mission.common.declared import reference
from auv_mission.common.scenario import Scenario
from auv_mission.common.scenario_docs import SECTIONS, with_tables
from auv_mission.common.scenario_reader import load_scenario

ROOT = Path(__file__).resolve().parents[2]


def _fields(instance: object, prefix: str = "") -> list[str]:
    names = []
    for f in dataclasses.fields(instance):  # type: ignore[arg-type]
        value = getattr(instance, f.name)
        if dataclasses.is_dataclass(value):
            names.extend(_fields(value, f"{f.name}."))
        else:
            names.append(prefix + f.name)
    return names


def test_every_scenario_field_is_documented() -> None:
    doc = (ROOT / "docs" / "scenario.md").read_text()
    for name in _fields(Scenario()):
        section, _, field = name.rpartition(".")
        if section:
            assert f"## `[{section}]`" in doc, section
        assert re.search(rf"`{re.escape(field)}`", doc) or f"[[{name}]]" in doc, name


def test_paper_toml_spells_out_the_defaults() -> None:
    assert load_scenario(ROOT / "scenarios" / "paper.toml") == Scenario(
        description="Gulf St Vincent off Port Adelaide, 10 km x 10 km; 30-50 waypoints, 15 tasks, 7200 s"
    )


def test_the_documented_listed_example_is_the_shipped_one() -> None:
    doc = (ROOT / "docs" / "scenario.md").read_text()
    example = doc.split("```toml\n", 1)[1].split("```", 1)[0]
    shipped = (ROOT / "scenarios" / "listed.toml").read_text()
    body = shipped.split("[graph]", 1)[1]
    assert body.strip() == example.split("[graph]", 1)[1].strip()


def test_the_field_tables_are_generated_from_the_declarations() -> None:
    """Each field is declared once (common/scenario.py); `python3 dev.py docs` writes the tables."""
    doc = (ROOT / "docs" / "scenario.md").read_text()
    assert with_tables(doc) == doc, "docs/scenario.md is out of date: run python3 dev.py docs"


def test_every_section_has_a_table_of_its_own() -> None:
    doc = (ROOT / "docs" / "scenario.md").read_text()
    for name, cls in SECTIONS.items():
        heading = "## Top level" if not name else f"## `[{name}]`"
        assert heading in doc, name
        assert reference(cls) in doc, name
