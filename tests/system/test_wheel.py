"""The package as a user installs it: a wheel built from the checkout, in a fresh virtual environment.

Only ``auv_mission`` (and its dist-info) may land in site-packages: ``common/`` and ``services/``
are shipped under the project's name (pyproject.toml's package-dir), with the shoreline extract as
package data. The wheel's own dependency list is what installs the rest (pinned by
requirements.lock as constraints), so a dependency the code needs but the wheel does not declare
fails here. The commands run from a folder outside the checkout, so nothing of it is on the path.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

ROOT = Path(__file__).resolve().parents[2]
NOT_SOURCE = shutil.ignore_patterns(
    ".git", ".venv", "out", "build", "dist", "*.egg-info", "__pycache__", ".*_cache", ".hypothesis"
)


ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
"""The fresh venv's processes write the bytecode of what they import (its packages are installed
without it, which is quicker): the first command compiles, the mission's processes reuse it."""


def run(*argv: str | Path, cwd: Path, timeout_s: float = 300.0) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(
        [str(a) for a in argv], cwd=cwd, capture_output=True, text=True, timeout=timeout_s, env=ENV
    )
    assert done.returncode == 0, f"{argv}: exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the wheel of a copy of the checkout installed; its bin folder."""
    work = tmp_path_factory.mktemp("wheel")
    source = work / "source"
    shutil.copytree(ROOT, source, ignore=NOT_SOURCE)
    run(sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", work / "dist", source, cwd=work)
    wheels = list((work / "dist").glob("auv_mission-*.whl"))
    assert len(wheels) == 1, wheels
    venv.EnvBuilder(with_pip=True).create(work / "fresh")
    python = work / "fresh" / "bin" / "python"
    # --no-compile: no bytecode for the dependencies up front (what runs compiles as it imports).
    run(
        python,
        "-m",
        "pip",
        "install",
        "-q",
        "--no-compile",
        wheels[0],
        "-c",
        ROOT / "requirements.lock",
        cwd=work,
    )
    return work / "fresh" / "bin"


def test_site_packages_holds_the_project_under_its_own_name_only(installed: Path) -> None:
    code = (
        "import auv_mission, sysconfig; print(sysconfig.get_paths()['purelib']); print(auv_mission.__file__)"
    )
    purelib, module = run(installed / "python", "-c", code, cwd=installed).stdout.split()
    assert Path(module).is_relative_to(purelib)
    top = {p.name for p in Path(purelib).iterdir()}
    assert "auv_mission" in top
    assert not {"common", "services"} & top
    record = next(Path(purelib).glob("auv_mission-*.dist-info")) / "RECORD"
    roots = {line.split("/", 1)[0] for line in record.read_text().splitlines()}
    installed_here = {r for r in roots if not r.endswith(".dist-info") and r != ".."}  # ..: bin/
    assert installed_here == {"auv_mission"}


def test_the_installed_command_reads_the_shipped_map_and_flies_a_mission(
    installed: Path, tmp_path: Path
) -> None:
    info = json.loads(run(installed / "auv-mission", "world", "info", "--json", cwd=tmp_path).stdout)
    assert info["map"]["coastline_polygons"] > 0  # the shoreline extract came with the wheel
    scenario = tmp_path / "small.toml"
    shutil.copyfile(ROOT / "scenarios" / "small.toml", scenario)
    out = tmp_path / "out"
    run(installed / "auv-mission", "run", "--scenario", scenario, "--out", out, "--quiet", cwd=tmp_path)
    for name in ("mission.mcap", "summary.json", "mission.png"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "summary.json").read_text())["success"] is True
