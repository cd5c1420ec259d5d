"""The field tables of ``docs/scenario.md``, generated from the declarations of
:mod:`auv_mission.common.scenario` (each field's default and meaning are declared there once).

:func:`with_tables` puts each section's table (:func:`auv_mission.common.declared.reference`)
under its heading, ``## Top level`` or ``## `[name]`...``, in place of the table there;
``python3 dev.py docs`` writes the result back, and a test checks the file is up to date.
"""

from __future__ import annotations

import re
from pathlib import Path

from auv_mission.common.declared import reference
from auv_mission.common.scenario import (
    CurrentsConfig,
    FleetConfig,
    GraphConfig,
    MapConfig,
    MissionConfig,
    ObstaclesConfig,
    PathPlannerConfig,
    RoutePlannerConfig,
    Scenario,
    SonarConfig,
    TasksConfig,
    VehicleConfig,
)

SECTIONS: dict[str, type] = {
    "": Scenario,
    "map": MapConfig,
    "currents": CurrentsConfig,
    "obstacles": ObstaclesConfig,
    "sonar": SonarConfig,
    "graph": GraphConfig,
    "tasks": TasksConfig,
    "vehicle": VehicleConfig,
    "mission": MissionConfig,
    "route_planner": RoutePlannerConfig,
    "path_planner": PathPlannerConfig,
    "fleet": FleetConfig,
}
_HEADING = re.compile(r"^## (?:Top level|`\[(\w+)\]`.*)$")
_TABLE = re.compile(r"\n\| field \| default \| meaning \|\n(?:\|.*\|\n)*")


def with_tables(markdown: str) -> str:
    """``markdown`` with the table under each section heading generated anew (module docstring)."""
    parts = re.split(r"(?m)^(?=## )", markdown)
    out = []
    for part in parts:
        heading = _HEADING.match(part.split("\n", 1)[0])
        if heading is not None:
            cls = SECTIONS[heading.group(1) or ""]
            part, count = _TABLE.subn("\n" + reference(cls).replace("\\", "\\\\") + "\n", part, count=1)
            if not count:
                raise ValueError(f"no field table under {part.splitlines()[0]!r}")
        out.append(part)
    return "".join(out)


def rewrite(path: Path | str) -> bool:
    """Generate the tables of the file at ``path`` anew; whether anything changed."""
    path = Path(path)
    old = path.read_text(encoding="utf-8")
    new = with_tables(old)
    if new != old:
        path.write_text(new, encoding="utf-8")
    return new != old
