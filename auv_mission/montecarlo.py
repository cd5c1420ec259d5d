"""``auv-mission montecarlo``: the paper's section 5 study, flown through the services.

Each mission is the scenario (default: the paper's, whose defaults are section 5's protocol:
30-50 waypoints, a random topology, 15 tasks, 7200 s, the real map, a static current, random
uncertain obstacles) with seed ``S + i``. ``J`` jobs run side by side, each with its own
supervisor (router and the four services) on a port of its own, or, given an endpoint, all
through the services already serving there (started by ``up``, by compose, or on other machines
behind linked routers), each mission under its own vehicle name ``mc-<seed>``; each mission is flown by
:func:`auv_mission.run.run_mission` (recorded to ``DIR/missions/seed-N/mission.mcap``), so what is
measured is the system over the bus. For each mission the study also solves the *offline
optimum*: the exact route planner (HiGHS MILP) on the same graph with perfect knowledge of the
current and the whole budget (no reserve), each edge at its straight leg through the true current
in the direction the route takes it (the exact planner over directed arcs; paths detour round
obstacles, though a curved path can also beat the straight leg), so the report can say how much of
the best possible weight each mission obtained; and the same with each edge at the slower of its
directions (the *conservative* optimum: what an undirected route model can promise).

Rows are appended to ``DIR/runs.csv`` and ``DIR/edges.csv`` as each mission ends, so an
interrupted study resumes where it stopped (seeds already in ``runs.csv`` are skipped). At the
end: ``DIR/fig9.png``, ``fig10.png``, ``fig11.png`` (the paper's Fig. 9-11) and ``DIR/report.md``.
"""

from __future__ import annotations

import csv
import statistics
import sys
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from auv_mission.common.bus import endpoints_in
from auv_mission.common.scenario import Scenario
from auv_mission.common.scenario_reader import load_scenario
from auv_mission.common.security import vehicle_role
from auv_mission.common.validation import InputError
from auv_mission.run import run_mission
from auv_mission.supervisor import Supervisor, check_credentials, free_endpoint

RUN_COLUMNS = (
    "seed",
    "waypoints",
    "edges",
    "tasks_available",
    "success",
    "outcome",
    "weight",
    "tasks_done",
    "optimum_weight",
    "optimum_proved",
    "weight_share",
    "conservative_weight",
    "conservative_proved",
    "conservative_share",
    "route_cost_s",
    "path_cost",
    "route_violation_s",
    "path_violation",
    "unsafe_paths",
    "edges_over_limits",
    "route_cpu_s",
    "path_cpu_s",
    "planner_cpu_s",
    "route_calls",
    "path_calls",
    "reroutes",
    "reroutes_ahead",
    "unflyable_edges",
    "route_time_s",
    "remaining_s",
    "collisions",
    "mission_wall_s",
)
EDGE_COLUMNS = (
    "seed",
    "index",
    "u",
    "v",
    "task",
    "t_exp_s",
    "t_path_s",
    "t_path_eq25_s",
    "t_flown_s",
    "path_cpu_s",
    "path_violation",
    "path_safe",
    "limits_broken",
    "replans",
)
OPTIMUM_TIME_LIMIT_S = 30.0


Optimum = tuple[float, bool, int, int]
"""``(weight, proved, nodes, edges)`` of one offline optimum."""


def offline_optima(scenario: Scenario, time_limit_s: float = OPTIMUM_TIME_LIMIT_S) -> tuple[Optimum, Optimum]:
    """The best weight with perfect knowledge (module docstring), two ways: ``(directed, conservative)``.

    Directed: each edge at its straight leg through the true current in the direction the route
    takes it (the exact planner over directed arcs). Conservative: each edge at the slower of its
    two directions (what an undirected route model can promise, as the vehicle plans). One world
    and one set of straight-leg times serve both.
    """
    from auv_mission.common.expected_times import straight_leg_times_s
    from auv_mission.services.route_planner.exact import solve_exact
    from auv_mission.services.route_planner.routes import RouteGraph
    from auv_mission.services.world.model import build_world

    world = build_world(scenario)
    problem = world.route_problem()
    there, back = straight_leg_times_s(problem, world.currents)

    def solve(travel_s: np.ndarray, directed: tuple[np.ndarray, np.ndarray] | None) -> Optimum:
        graph = RouteGraph.from_problem(replace(problem, travel_s=travel_s))
        result = solve_exact(graph, time_limit_s, directed_times_s=directed)
        route = np.asarray(result.route, dtype=np.intp)
        weight = float(graph.weight[route[:-1], route[1:]].sum()) if len(route) > 1 else 0.0
        return weight, bool(result.optimal), problem.node_count, problem.edge_count

    # Directed: the undirected times are the faster direction's, lower bounds for the pruning.
    directed = solve(np.minimum(there, back), (there + problem.duration_s, back + problem.duration_s))
    return directed, solve(np.maximum(there, back), None)


def mission_row(
    seed: int,
    summary: dict[str, Any],
    optimum: Optimum,
    conservative: Optimum = (0.0, False, 0, 0),
) -> dict[str, Any]:
    """One line of ``runs.csv`` from a mission's summary and its two offline optima."""
    weight, proved, nodes, edges = optimum
    obtained = float(summary.get("weight", 0.0))
    calls = summary.get("planner_calls", [])
    route_calls = [c for c in calls if c["service"] == "route_planner"]
    path_calls = [c for c in calls if c["service"] == "path_planner"]
    flown = summary.get("edges", [])
    routes = [r for r in summary.get("routes", []) if r.get("reason") != "home"]
    route_cpu, path_cpu = float(summary.get("route_cpu_s", 0.0)), float(summary.get("path_cpu_s", 0.0))
    return {
        "seed": seed,
        "waypoints": nodes,
        "edges": edges,
        "tasks_available": summary.get("tasks_available", ""),
        "success": bool(summary.get("success")),
        "outcome": summary.get("outcome", "error"),
        "weight": round(float(summary.get("weight", 0.0)), 4),
        "tasks_done": int(summary.get("tasks_done", 0)),
        "optimum_weight": round(weight, 4),
        "optimum_proved": proved,
        "weight_share": round(obtained / weight, 4) if weight > 0 else "",
        "conservative_weight": round(conservative[0], 4),
        "conservative_proved": conservative[1],
        "conservative_share": round(obtained / conservative[0], 4) if conservative[0] > 0 else "",
        "route_cost_s": round(statistics.mean(r["expected_s"] for r in routes), 2) if routes else "",
        "path_cost": round(statistics.mean(e["path_cost"] for e in flown), 2) if flown else "",
        "route_violation_s": round(sum(r.get("violation_s", 0.0) for r in routes), 4),
        "path_violation": round(sum(e.get("path_violation", 0.0) for e in flown), 6),
        "unsafe_paths": sum(not e.get("path_safe", True) for e in flown),
        "edges_over_limits": sum(bool(e.get("path_broken")) for e in flown),
        "route_cpu_s": round(route_cpu, 4),
        "path_cpu_s": round(path_cpu, 4),
        "planner_cpu_s": round(route_cpu + path_cpu, 4),
        "route_calls": len(route_calls),
        "path_calls": len(path_calls),
        "reroutes": int(summary.get("reroutes", 0)),
        "reroutes_ahead": int(summary.get("reroutes_ahead", 0)),
        "unflyable_edges": len(summary.get("unflyable_edges", [])),
        "route_time_s": round(float(summary.get("end_time_s", 0.0)), 2),
        "remaining_s": round(float(summary.get("remaining_s", 0.0)), 2),
        "collisions": int(summary.get("outcome") in ("land", "obstacle")),
        "mission_wall_s": round(float(summary.get("wall_s", 0.0)), 3),
    }


def edge_rows(seed: int, summary: dict[str, Any]) -> list[dict[str, Any]]:
    out = []
    for i, e in enumerate(summary.get("edges", [])):
        row = {k: e.get(k, "") for k in EDGE_COLUMNS if k not in ("seed", "index", "limits_broken")}
        broken = ";".join(f"{k}={v:.3g}" for k, v in sorted(e.get("path_broken", {}).items()))
        out.append({"seed": seed, "index": i, **row, "limits_broken": broken})
    return out


def done_seeds(path: Path) -> set[int]:
    """Seeds already in ``runs.csv`` (a study resumes after them)."""
    if not path.is_file():
        return set()
    with path.open(newline="") as f:
        return {int(row["seed"]) for row in csv.DictReader(f) if row.get("seed", "").isdigit()}


class Appender:
    """Appends rows to a CSV file (header once), one thread at a time, flushed per mission."""

    def __init__(self, path: Path, columns: tuple[str, ...]) -> None:
        self.path, self.columns, self.lock = path, columns, threading.Lock()

    def add(self, rows: list[dict[str, Any]]) -> None:
        with self.lock:
            new = not self.path.is_file() or self.path.stat().st_size == 0
            with self.path.open("a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=self.columns)
                if new:
                    writer.writeheader()
                writer.writerows(rows)


def run_study(
    runs: int,
    seed: int,
    jobs: int,
    out: Path,
    scenario_file: Path | None = None,
    on_mission: Callable[[dict[str, Any]], None] = lambda row: None,
    commands: dict[str, list[str]] | None = None,
    stop: threading.Event | None = None,
    endpoint: str | None = None,
    security: str = "",
) -> list[dict[str, Any]]:
    """Fly the study (module docstring); returns every row of ``runs.csv`` (old and new).
    ``security``: every supervisor, service and run takes its role's credentials from that folder
    (docs/security.md); through ``endpoint``, each mission's vehicle ``mc-<seed>`` needs its own.

    ``stop`` set: each job ends after the mission it flies (a resumed study flies the rest).
    ``endpoint``: fly through the services serving there instead of a supervisor per job."""
    base = load_scenario(scenario_file)  # bad input stops here
    out.mkdir(parents=True, exist_ok=True)
    runs_csv, edges_csv = out / "runs.csv", out / "edges.csv"
    skip = done_seeds(runs_csv)
    todo = [s for s in range(seed, seed + runs) if s not in skip]
    appender, edges_appender = Appender(runs_csv, RUN_COLUMNS), Appender(edges_csv, EDGE_COLUMNS)
    queue = list(todo)
    queue_lock = threading.Lock()

    def worker(_: int) -> None:
        own = endpoint is None
        where = free_endpoint(scheme) if endpoint is None else endpoint
        supervisor = None
        if own:
            logs = out / "logs" / where.rsplit(":", 1)[-1]
            # kind: its state file tells each run_mission that a supervisor serves there (a
            # probe of the port could time out under load, and the run would start its own).
            supervisor = Supervisor(
                where, log_dir=logs, commands=commands or {}, security=security, kind="montecarlo"
            )
            supervisor.start()
        try:
            if supervisor is not None:
                supervisor.wait_ready()
            while stop is None or not stop.is_set():
                with queue_lock:
                    if not queue:
                        return
                    mission_seed = queue.pop(0)
                summary = run_mission(
                    scenario_file,
                    mission_seed,
                    out / "missions" / f"seed-{mission_seed}",
                    where,
                    vehicle="auv1" if own else f"mc-{mission_seed}",
                    show_progress=False,
                    figure=False,
                    security=security,
                )
                optimum, conservative = offline_optima(replace(base, seed=mission_seed))
                summary["tasks_available"] = base.tasks.count
                row = mission_row(mission_seed, summary, optimum, conservative)
                appender.add([row])
                edges_appender.add(edge_rows(mission_seed, summary))
                on_mission(row)
        finally:
            if supervisor is not None:
                supervisor.stop()

    if commands and endpoint is not None:
        raise InputError("--replace", sorted(commands)[0], f"the services at {endpoint} are not this study's")
    scheme = "tcp"
    if security:
        scheme = "tls" if any(e.startswith("tls/") for e in endpoints_in(security, "router")) else "tcp"
        vehicles = ["auv1"] if endpoint is None else [f"mc-{s}" for s in todo]
        check_credentials(security, [vehicle_role(v) for v in vehicles])
    if todo:
        workers = max(1, min(jobs, len(todo)))
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(worker, range(workers)))
    rows = read_rows(runs_csv)
    wanted = set(range(seed, seed + runs))
    return [r for r in rows if int(r["seed"]) in wanted]


def read_rows(path: Path) -> list[dict[str, Any]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


# -- The paper's protocol as printed, beside ours (docs/montecarlo/paper-as-printed.md) -----------

PRINTED_SCENARIO = Path("scenarios/paper-as-printed.toml")
"""The paper's protocol as printed (run from the repository's root)."""

DEPARTURES: tuple[tuple[str, str, str, tuple[str, ...]], ...] = (
    # (name, departure, section of scenarios/paper-as-printed.toml, its keys; () = all of them)
    ("topology", "D3: waypoints uniform over the water, not Gaussian", "graph", ("layout",)),
    ("fixed-tasks", "D4: the tasks drawn per mission, not one fixed set", "tasks", ("seed",)),
    ("weights", "D2: the intent weights, not eq. 3's priority / risk", "tasks", ("weight_model",)),
    ("still-water", "D17: expected times through the known current", "mission", ("current_aware_times",)),
    ("reserve", "D17: a 5% time reserve", "mission", ("time_reserve",)),
    ("reroute-ahead", "re-routing when ahead of time", "mission", ("reroute_when_ahead",)),
    ("route-planner", "D5: DE's additions (budget-aware, greedy, polish, restarts)", "route_planner", ()),
    (
        "path-planner",
        "D7-D8: Firefly's additions (grid seed, feasible first, polish, grid fallback)",
        "path_planner",
        (),
    ),
)
"""Our departures from the paper that a scenario switch can turn back, one at a time."""


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


def departure_variants(printed: Path = PRINTED_SCENARIO) -> dict[str, tuple[str, str]]:
    """``{name: (departure, TOML text)}``: the default scenario with one departure turned back to
    the paper, taking the settings of ``printed`` (a group none of whose keys it sets is left out)."""
    import tomllib

    table = tomllib.loads(printed.read_text(encoding="utf-8"))
    variants = {}
    for name, departure, section, keys in DEPARTURES:
        values = {k: v for k, v in table.get(section, {}).items() if not keys or k in keys}
        if values:
            body = "\n".join(f"{k} = {_toml_value(v)}" for k, v in values.items())
            text = f'name = "paper-but-{name}"\nseed = 1\n\n[{section}]\n{body}\n'
            variants[name] = (departure, text)
    return variants


def study_figures(
    rows: list[dict[str, Any]], edges: list[dict[str, Any]], share_seeds: set[str] | None = None
) -> dict[str, Any]:
    """The figures the comparison puts side by side, from one study's ``runs.csv``/``edges.csv`` rows.

    The share of the optimum is over the missions whose optimum was proved, and among them only
    ``share_seeds`` when given (the seeds proved in both studies of a pair: whether the exact
    planner proves one within its 30 s depends on the machine's load)."""

    def values(name: str, among: list[dict[str, Any]] | None = None) -> list[float]:
        return [float(r[name]) for r in (rows if among is None else among) if r.get(name) not in ("", None)]

    def median(xs: list[float]) -> float | None:
        return statistics.median(xs) if xs else None

    proved = [
        r
        for r in rows
        if r.get("optimum_proved") in ("True", True) and (share_seeds is None or r["seed"] in share_seeds)
    ]
    ratio = [
        float(e["t_path_s"]) / float(e["t_exp_s"])
        for e in edges
        if e.get("t_path_s") not in ("", None) and float(e.get("t_exp_s") or 0.0) > 0.0
    ]
    left = values("remaining_s")
    return {
        "missions": len(rows),
        "on_time": sum(r["success"] in ("True", True) for r in rows),
        "collisions": int(sum(values("collisions"))),
        "edges_flown": len(edges) if edges else None,
        "unsafe_paths": int(sum(values("unsafe_paths"))),
        "edges_over_limits": int(sum(values("edges_over_limits"))),
        "share": median(values("weight_share", proved)),
        "share_min": min(values("weight_share", proved), default=None),
        "proved": len(proved),
        "tasks_done": median(values("tasks_done")),
        "remaining": median(left),
        "remaining_min": min(left, default=None),
        "reroutes": median(values("reroutes")),
        "cpu": median(values("planner_cpu_s")),
        "cpu_max": max(values("planner_cpu_s"), default=None),
        "ratio": median(ratio),
        "ratio_p90": float(np.percentile(ratio, 90)) if ratio else None,
    }


def proved_seeds(rows: list[dict[str, Any]]) -> set[str]:
    """The seeds whose offline optimum was proved."""
    return {r["seed"] for r in rows if r.get("optimum_proved") in ("True", True)}


def _num(value: float | None, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _figure_rows(f: dict[str, Any]) -> list[str]:
    """One study's column of the comparison table."""
    n = f["missions"]
    return [
        f"{f['on_time']} of {n}",
        f"median {_num(f['remaining'], 0)} s, min {_num(f['remaining_min'], 0)} s",
        f"{f['collisions']}",
        f"{f['unsafe_paths']}" + (f" of {f['edges_flown']}" if f["edges_flown"] else ""),
        f"{f['edges_over_limits']}" + (f" of {f['edges_flown']}" if f["edges_flown"] else ""),
        f"median {_num(f['share'], 3)}, min {_num(f['share_min'], 3)} ({f['proved']} proved)",
        f"{_num(f['tasks_done'], 1)}",
        f"{_num(f['reroutes'], 1)}",
        f"median {_num(f['cpu'])} s, max {_num(f['cpu_max'])} s",
        f"median {_num(f['ratio'], 3)}, 90th percentile {_num(f['ratio_p90'], 3)}",
    ]


FIGURE_NAMES = (
    "at the goal on time",
    "time left at the goal",
    "collisions",
    "unsafe paths flown (land, obstacle, depth, current)",
    "edges flown over a kinodynamic limit",
    "weight / offline optimum (the proved ones)",
    "tasks done per mission, median",
    "re-routes per mission, median",
    "planner CPU per mission",
    "T_path / T_exp per edge",
)
PAPER_CLAIMS = (
    "50 of 50",
    "small and positive in all",
    "none",
    "violation near zero (1e-4)",
    "violation near zero (1e-4)",
    "-",
    "-",
    "-",
    "about 100 s",
    "close to 1",
)


def _delta(name: str, ours: dict[str, Any], back: dict[str, Any]) -> str:
    """What turning one departure back did, figure by figure (ours -> the paper's)."""
    n, m = ours["missions"], back["missions"]
    parts = [f"on time {ours['on_time']}/{n} -> {back['on_time']}/{m}"]
    for key, label, digits, unit in (
        ("share", "share of the optimum", 3, ""),
        ("tasks_done", "tasks", 1, ""),
        ("remaining", "time left", 0, " s"),
        ("cpu", "planner CPU", 2, " s"),
        ("ratio", "T_path/T_exp", 3, ""),
    ):
        parts.append(f"{label} {_num(ours[key], digits)} -> {_num(back[key], digits)}{unit}")
    for key, label in (
        ("collisions", "collisions"),
        ("unsafe_paths", "unsafe paths"),
        ("edges_over_limits", "edges over limits"),
    ):
        if ours[key] or back[key]:
            parts.append(f"{label} {ours[key]} -> {back[key]}")
    return ", ".join(parts)


def paper_as_printed_markdown(
    ours: dict[str, Any],
    printed: dict[str, Any],
    variants: dict[str, tuple[str, dict[str, Any], dict[str, Any]]],
    command: str,
) -> str:
    """docs/montecarlo/paper-as-printed.md: ``printed`` beside ``ours``, then one line per departure
    (``variants``: ``{name: (departure, ours on the variant's seeds, the variant)}``)."""
    lines = [
        "# The paper's protocol as printed, beside ours",
        "",
        "Generated by the command below from the studies' tables (`runs.csv`, `edges.csv`); do not edit.",
        "",
        "```",
        command,
        "```",
        "",
        "*Ours* is the default scenario (`scenarios/paper.toml`, every departure of",
        "[docs/equations.md](../equations.md) in place); *as printed* is",
        "`scenarios/paper-as-printed.toml`: section 5 as the paper prints it where a switch exists",
        "(Gaussian waypoint topology, one fixed set of 15 tasks, eq. 3's weights `priority / risk`,",
        "still-water expected times `d / V + delta`, no time reserve, the paper's DE and Firefly).",
        "The same seeds, currents, obstacles and map; the offline optimum of",
        "each mission is taken under that mission's own weights, so the shares compare. Both flown",
        "through the four services over the Zenoh bus. The tables and the as-printed study's Fig. 9-11",
        "and report are in [paper-as-printed/](paper-as-printed/).",
        "",
        f"| per mission | the paper (section 5) | ours ({ours['missions']} missions) |"
        f" as printed ({printed['missions']} missions) |",
        "| --- | --- | --- | --- |",
    ]
    for label, claim, a, b in zip(
        FIGURE_NAMES, PAPER_CLAIMS, _figure_rows(ours), _figure_rows(printed), strict=True
    ):
        lines.append(f"| {label} | {claim} | {a} | {b} |")
    lines += [
        "",
        "Weights are not compared across the two columns: eq. 3's weights are another scale (a",
        "plain edge weighs 1, most task edges less); the share of each mission's own optimum is.",
        "",
        "## What each departure buys",
        "",
        "Each line: the default scenario with that one departure turned back to the paper (the",
        "setting of `paper-as-printed.toml`), flown on the first seeds of the study, against ours on",
        "the same seeds (ours -> with the paper's setting); the shares of the optimum over the seeds",
        "proved in both. A departure buys what turning it back loses. A few seeds say little: read",
        "these as signs, the two full columns above as the measurement.",
        "",
    ]
    for name, (departure, base, back) in variants.items():
        lines.append(f"- **{departure}** (`{name}`, {back['missions']} seeds): {_delta(name, base, back)}.")
    if not variants:
        lines.append("- (no variants flown)")
    lines.append("")
    return "\n".join(lines)


def paper_as_printed(
    runs: int = 50,
    variant_runs: int = 10,
    jobs: int = 2,
    ours_dir: Path = Path("out/montecarlo"),
    printed_dir: Path = Path("out/paper-as-printed"),
    docs_dir: Path = Path("docs/montecarlo"),
    tables_only: bool = False,
    stop: threading.Event | None = None,
) -> Path:
    """Fly (or resume) the three kinds of study and write docs/montecarlo/paper-as-printed.md.

    Ours: the default scenario, seeds 1..``runs``, in ``ours_dir``; as printed:
    ``scenarios/paper-as-printed.toml`` in ``printed_dir``; one study of ``variant_runs`` seeds per
    departure in ``printed_dir/variants/NAME`` (its scenario written there as ``NAME.toml``).
    Seeds a study already holds are not flown again; ``tables_only`` flies nothing and writes the
    document from the tables there are. The as-printed study's tables, Fig. 9-11 and report, and
    the variants' ``runs.csv``, go to ``docs_dir/paper-as-printed/``."""
    import shutil

    from auv_mission.study_report import write_all

    def fly(out: Path, n: int, scenario: Path | None) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        if not tables_only:
            run_study(n, 1, jobs, out, scenario, stop=stop)
        rows = [r for r in read_rows(out / "runs.csv") if int(r["seed"]) <= n]
        seeds = {r["seed"] for r in rows}
        edges_csv = out / "edges.csv"
        edges = [e for e in read_rows(edges_csv) if e["seed"] in seeds] if edges_csv.is_file() else []
        return rows, edges

    ours_rows, ours_edges = fly(ours_dir, runs, None)
    printed_rows, printed_edges = fly(printed_dir, runs, PRINTED_SCENARIO)
    variants = {}
    for name, (departure, text) in departure_variants().items():
        folder = printed_dir / "variants" / name
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{name}.toml").write_text(text)
        if not tables_only or (folder / "runs.csv").is_file():
            rows, edges = fly(folder, variant_runs, folder / f"{name}.toml")
            seeds = {r["seed"] for r in rows}
            both = proved_seeds(rows) & proved_seeds(ours_rows)
            base = study_figures(
                [r for r in ours_rows if r["seed"] in seeds],
                [e for e in ours_edges if e["seed"] in seeds],
                both,
            )
            variants[name] = (departure, base, study_figures(rows, edges, both))
    command = (
        f".venv/bin/python -m auv_mission.montecarlo --runs {runs} --variant-runs {variant_runs}"
        f" --jobs {jobs} --ours {ours_dir} --printed {printed_dir}"
    )
    text = paper_as_printed_markdown(
        study_figures(ours_rows, ours_edges), study_figures(printed_rows, printed_edges), variants, command
    )
    tables = docs_dir / "paper-as-printed"
    (tables / "variants").mkdir(parents=True, exist_ok=True)
    for name in ("runs.csv", "edges.csv"):
        if (printed_dir / name).is_file():
            shutil.copyfile(printed_dir / name, tables / name)
    for name in variants:
        shutil.copyfile(printed_dir / "variants" / name / "runs.csv", tables / "variants" / f"{name}.csv")
    printed_command = (
        f"auv-mission montecarlo --runs {runs} --seed 1 --jobs {jobs}"
        f" --scenario scenarios/paper-as-printed.toml --out {printed_dir}"
    )
    write_all(printed_rows, printed_edges, tables, None, printed_command, "paper-as-printed")
    out = docs_dir / "paper-as-printed.md"
    out.write_text(text)
    return out


def main(argv: list[str] | None = None) -> int:
    """``python -m auv_mission.montecarlo``: :func:`paper_as_printed` from the command line."""
    import argparse

    from auv_mission.supervisor import until_signalled

    parser = argparse.ArgumentParser(
        prog="python -m auv_mission.montecarlo",
        description="the paper's protocol as printed beside ours: docs/montecarlo/paper-as-printed.md",
    )
    parser.add_argument("--runs", type=int, default=50, help="missions of each full study (default 50)")
    parser.add_argument("--variant-runs", type=int, default=10, help="missions per departure (default 10)")
    parser.add_argument("--jobs", type=int, default=2, help="missions flown at a time (default 2)")
    parser.add_argument(
        "--ours", type=Path, default=Path("out/montecarlo"), help="the default study's folder"
    )
    parser.add_argument(
        "--printed", type=Path, default=Path("out/paper-as-printed"), help="the as-printed study's"
    )
    parser.add_argument("--docs", type=Path, default=Path("docs/montecarlo"), help="where the document goes")
    parser.add_argument(
        "--tables-only", action="store_true", help="fly nothing: write from the tables there are"
    )
    args = parser.parse_args(argv)
    for name, value in (("--runs", args.runs), ("--variant-runs", args.variant_runs), ("--jobs", args.jobs)):
        if value < 1:
            parser.error(f"{name} = {value}: must be >= 1")
    if args.variant_runs > args.runs:
        parser.error(f"--variant-runs = {args.variant_runs}: must be <= --runs ({args.runs})")
    stop = until_signalled()
    out = paper_as_printed(
        args.runs, args.variant_runs, args.jobs, args.ours, args.printed, args.docs, args.tables_only, stop
    )
    if stop.is_set():
        print("stopped: the same command flies the rest", file=sys.stderr)
        return 143
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
