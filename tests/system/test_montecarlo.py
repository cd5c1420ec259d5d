"""``auv-mission montecarlo``: a 3-mission study end to end through the real services."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from auv_mission.cli import main
from auv_mission.common.bus import Bus, BusOptions
from auv_mission.montecarlo import EDGE_COLUMNS, RUN_COLUMNS
from auv_mission.recording import read_recording
from auv_mission.supervisor import Supervisor, free_endpoint

pytestmark = pytest.mark.system  # real processes: `pytest -m "not system"` leaves these out

ROOT = Path(__file__).resolve().parents[2]


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("study")
    code = main(
        [
            "montecarlo",
            "--runs",
            "3",
            "--seed",
            "1",
            "--jobs",
            "2",
            "--scenario",
            str(ROOT / "scenarios/small.toml"),
            "--out",
            str(out),
        ]
    )
    assert code == 0
    return out


def test_a_study_writes_its_tables_figures_and_report(study: Path) -> None:
    runs = rows(study / "runs.csv")
    assert [int(r["seed"]) for r in sorted(runs, key=lambda r: int(r["seed"]))] == [1, 2, 3]
    assert tuple(runs[0].keys()) == RUN_COLUMNS
    for r in runs:
        assert r["outcome"] in ("goal", "late", "land", "obstacle", "stranded", "error")
        assert float(r["optimum_weight"]) >= 0.0
        assert int(r["path_calls"]) >= 1
        assert float(r["planner_cpu_s"]) == pytest.approx(
            float(r["route_cpu_s"]) + float(r["path_cpu_s"]), abs=1e-3
        )
    edges = rows(study / "edges.csv")
    assert tuple(edges[0].keys()) == EDGE_COLUMNS
    assert {int(e["seed"]) for e in edges} == {1, 2, 3}
    for name in ("fig9.png", "fig10.png", "fig11.png"):
        assert (study / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (study / "report.md").read_text()
    assert "Monte Carlo study: 3 missions" in report
    assert "scenario `small`" in report
    for r in runs:
        assert (study / "missions" / f"seed-{r['seed']}" / "mission.mcap").stat().st_size > 0


def test_an_interrupted_study_resumes_where_it_stopped(study: Path) -> None:
    before = rows(study / "runs.csv")
    code = main(
        [
            "montecarlo",
            "--runs",
            "3",
            "--seed",
            "1",
            "--jobs",
            "1",
            "--scenario",
            str(ROOT / "scenarios/small.toml"),
            "--out",
            str(study),
        ]
    )
    assert code == 0
    assert rows(study / "runs.csv") == before  # nothing flown again


@pytest.mark.parametrize("args", [["--runs", "0"], ["--jobs", "0"], ["--seed", "-1"]])
def test_bad_numbers_exit_2_naming_the_option(args: list[str], tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "auv_mission", "montecarlo", *args, "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert args[0] in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "runs.csv").exists()


def test_a_study_flies_through_services_already_serving_each_mission_its_own_vehicle(
    study: Path, tmp_path: Path
) -> None:
    """``--endpoint``: the 3 missions through one set of services (2 path planners), 2 at a time."""
    shared = Supervisor(free_endpoint(), log_dir=tmp_path / "logs", replicas={"path_planner": 2})
    out = tmp_path / "study"
    try:
        shared.start()
        shared.wait_ready(60.0)
        argv = ["montecarlo", "--runs", "3", "--seed", "1", "--jobs", "2", "--endpoint", shared.endpoint]
        assert main([*argv, "--scenario", str(ROOT / "scenarios/small.toml"), "--out", str(out)]) == 0
        with Bus(BusOptions(connect=(shared.endpoint,))) as bus:
            # Every instance's status: the query ends once all have answered (60 s only bound a hang;
            # the default 2 s could leave a busy instance out).
            served = [s.requests for s in bus.statuses(60.0) if s.service == "path_planner"]
    finally:
        shared.stop()
    mine = {r["seed"]: r for r in rows(out / "runs.csv")}
    theirs = {r["seed"]: r for r in rows(study / "runs.csv")}
    assert {s: r["outcome"] for s, r in mine.items()} == {s: r["outcome"] for s, r in theirs.items()}
    assert len(served) == 2
    assert min(served) > 0  # both replicas planned
    for seed in mine:  # each mission's recording holds its own vehicle's keys alone
        keys = {m.key for m in read_recording(out / "missions" / f"seed-{seed}" / "mission.mcap").messages}
        assert keys
        assert all(k.startswith(f"auv/mc-{seed}/") for k in keys)
