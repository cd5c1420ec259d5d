"""scenarios/paper-as-printed.toml: the paper's section 5 protocol as printed loads and flies.

docs/montecarlo/paper-as-printed.md is the study of it beside the default scenario's.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from auv_mission.common.scenario import RoutePlannerConfig
from auv_mission.common.scenario_reader import load_scenario, scenario_from_toml
from auv_mission.inprocess import fly_in_process
from auv_mission.montecarlo import departure_variants, paper_as_printed_markdown, study_figures
from auv_mission.services.world.model import build_world

PRINTED = Path(__file__).resolve().parents[2] / "scenarios" / "paper-as-printed.toml"


def test_it_switches_every_departure_back() -> None:
    s = load_scenario(PRINTED)
    assert s.name == "paper-as-printed"
    assert s.graph.layout == "gaussian"
    assert s.tasks.seed is not None
    assert s.tasks.weight_model == "paper"
    assert s.mission.current_aware_times is False
    assert s.mission.time_reserve == 0.0
    assert s.mission.reroute_tolerance == 0.0
    assert s.path_planner.grid_seed_cell_m == 0.0
    assert getattr(s.path_planner, "additions", False) is False  # the paper's Firefly
    # The paper's DE, as benchmarks/route.py's PAPER: keys alone, all generations, nothing added.
    paper = RoutePlannerConfig(greed=0.0, budget_aware=False, polish=False, patience=10**5, restarts=0)
    assert s.route_planner == paper
    # What it does not change: the map, currents, obstacles, vehicle and budget of the default.
    default = load_scenario()
    for name in ("map", "currents", "obstacles", "sonar", "vehicle"):
        assert getattr(s, name) == getattr(default, name), name
    assert s.mission.time_budget_s == 7200.0


def test_every_mission_gets_the_same_fifteen_tasks_on_its_own_graph() -> None:
    base = load_scenario(PRINTED)
    worlds = [build_world(replace(base, seed=seed)) for seed in (1, 2)]
    tasks = [
        sorted((t.priority, t.risk_pct, t.duration_s) for _, _, t in w.graph.edges(data="task") if t)
        for w in worlds
    ]
    assert len(tasks[0]) == 15
    assert tasks[0] == tasks[1]
    assert not np.array_equal(worlds[0].nodes_m, worlds[1].nodes_m)  # each mission its own graph


def test_it_flies_a_mission_in_process() -> None:
    summary = fly_in_process(load_scenario(PRINTED, seed=2))
    assert summary["outcome"] in ("goal", "late")  # no collision, no planner error
    assert summary["edges"]
    assert 0 <= summary["tasks_done"] <= 15
    services = {call["service"] for call in summary["planner_calls"]}
    assert {"route_planner", "path_planner"} <= services


def test_each_departure_variant_is_the_default_but_one_section() -> None:
    variants = departure_variants(PRINTED)
    assert {"topology", "fixed-tasks", "weights", "still-water", "reserve", "route-planner"} <= set(variants)
    default, printed = load_scenario(), load_scenario(PRINTED)
    for name, (_, text) in variants.items():
        s = scenario_from_toml(text)
        changed = [
            f
            for f in ("graph", "tasks", "mission", "route_planner", "path_planner")
            if getattr(s, f) != getattr(default, f)
        ]
        assert len(changed) == 1, (name, changed)
        section = changed[0]
        for key, value in vars(getattr(s, section)).items():
            if value != getattr(getattr(default, section), key):
                assert value == getattr(getattr(printed, section), key), (name, key)


def test_the_comparison_is_written_from_the_tables() -> None:
    def row(seed: int, success: bool, share: float) -> dict[str, object]:
        return {
            "seed": str(seed),
            "success": str(success),
            "weight_share": str(share),
            "optimum_proved": "True",
            "collisions": "0",
            "unsafe_paths": "0",
            "edges_over_limits": "1",
            "tasks_done": "3",
            "remaining_s": "100" if success else "-20",
            "reroutes": "2",
            "planner_cpu_s": "4.0",
        }

    ours = study_figures([row(1, True, 0.9), row(2, True, 1.0)], [{"t_path_s": "99", "t_exp_s": "100"}])
    printed = study_figures([row(1, False, 0.5), row(2, True, 0.7)], [])
    assert (ours["on_time"], ours["share"], ours["ratio"]) == (2, 0.95, 0.99)
    assert (printed["on_time"], printed["share"], printed["ratio"]) == (1, 0.6, None)
    text = paper_as_printed_markdown(ours, printed, {"reserve": ("D17: a reserve", ours, printed)}, "CMD")
    assert "| at the goal on time | 50 of 50 | 2 of 2 | 1 of 2 |" in text
    assert "median 0.950, min 0.900 (2 proved)" in text
    assert (
        "- **D17: a reserve** (`reserve`, 2 seeds): on time 2/2 -> 1/2, share of the optimum 0.950 -> 0.600"
        in text
    )
    assert "CMD" in text
