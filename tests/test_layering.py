"""The layering rule of docs/architecture.md, read from the code's own imports.

``auv_mission.common`` imports nothing of the project but itself; a service imports only
``auv_mission.common`` and its own folder (so any one can be replaced by another process); only the
application package above may import the services. And no module imports the folders by their
old top-level names (``common``, ``services``), which a wheel does not install.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = "auv_mission"
SERVICES = sorted(p.name for p in (ROOT / "services").iterdir() if (p / "service.py").is_file())


def imported(path: Path) -> set[str]:
    """Every module name ``path`` imports (absolute imports; relative ones are resolved by hand)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def project_imports(path: Path) -> set[str]:
    return {n for n in imported(path) if n == PROJECT or n.startswith(PROJECT + ".")}


def test_common_imports_only_common() -> None:
    for path in (ROOT / "common").rglob("*.py"):
        wrong = {n for n in project_imports(path) if not n.startswith(f"{PROJECT}.common")}
        assert not wrong, f"{path.relative_to(ROOT)} imports {sorted(wrong)}"


@pytest.mark.parametrize("service", SERVICES)
def test_a_service_imports_only_common_and_its_own_folder(service: str) -> None:
    allowed = (f"{PROJECT}.common", f"{PROJECT}.services.{service}")
    for path in (ROOT / "services" / service).rglob("*.py"):
        wrong = {n for n in project_imports(path) if not n.startswith(allowed)}
        assert not wrong, f"{path.relative_to(ROOT)} imports {sorted(wrong)}"


def test_nothing_imports_the_folders_by_their_old_top_level_names() -> None:
    for folder in ("common", "services", "auv_mission", "tests", "benchmarks", "examples"):
        for path in (ROOT / folder).rglob("*.py"):
            old = {n for n in imported(path) if n.split(".")[0] in ("common", "services")}
            assert not old, f"{path.relative_to(ROOT)} imports {sorted(old)}"


def test_there_are_services_to_check() -> None:
    assert SERVICES == ["fleet", "path_planner", "route_planner", "vehicle", "world"]
