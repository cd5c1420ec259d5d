"""The Monte Carlo study's figures (the paper's Fig. 9, 10, 11) and its report, from the CSV files.

Everything here reads ``runs.csv`` and ``edges.csv`` only, so a report can be redrawn from the
tables of a study without flying it again.
"""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray


def column(rows: list[dict[str, Any]], name: str) -> NDArray[np.float64]:
    return np.asarray([float(r[name]) for r in rows if r.get(name) not in ("", None)], dtype=float)


def _box(ax: Any, data: list[NDArray[np.float64]], labels: list[str], title: str, ylabel: str) -> None:
    ax.boxplot(data, tick_labels=labels, showmeans=True)
    for i, values in enumerate(data, start=1):
        ax.scatter(np.full(len(values), i) + np.linspace(-0.12, 0.12, len(values)), values, s=8, alpha=0.5)
    ax.set_title(title, fontsize=10)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def figure9(rows: list[dict[str, Any]], out: Path) -> Path:
    """Fig. 9: obtained weight and tasks done; route and path cost and violation, over the missions."""
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5))
    _box(
        axes[0, 0],
        [column(rows, "weight"), column(rows, "optimum_weight")],
        ["obtained", "offline optimum"],
        "weight per mission",
        "weight",
    )
    _box(axes[0, 1], [column(rows, "tasks_done")], ["tasks done"], "completed tasks per mission", "tasks")
    proved = [r for r in rows if r["optimum_proved"] in ("True", True)]
    _box(
        axes[0, 2],
        [column(proved, "weight_share"), column(proved, "conservative_share")],
        ["offline optimum", "conservative"],
        "obtained / offline optimum (proved ones)",
        "ratio",
    )
    _box(axes[1, 0], [column(rows, "route_cost_s")], ["route"], "route cost: expected route time", "s")
    _box(axes[1, 1], [column(rows, "path_cost")], ["path"], "path cost (eq. 14), mean per edge", "cost (s)")
    _box(
        axes[1, 2],
        [column(rows, "route_violation_s"), column(rows, "path_violation")],
        ["route (s)", "path"],
        "violations per mission",
        "violation",
    )
    fig.suptitle(f"Monte Carlo, {len(rows)} missions (paper Fig. 9)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def figure10(rows: list[dict[str, Any]], edges: list[dict[str, Any]], out: Path) -> Path:
    """Fig. 10: planner CPU per mission; T_path against T_exp per mission (box per mission)."""
    fig, (a, b) = plt.subplots(2, 1, figsize=(13, 8))
    _box(
        a,
        [column(rows, "route_cpu_s"), column(rows, "path_cpu_s"), column(rows, "planner_cpu_s")],
        ["route planner", "path planner", "both"],
        "planner CPU time per mission",
        "CPU s",
    )
    seeds = sorted({int(e["seed"]) for e in edges})
    t_path = [column([e for e in edges if int(e["seed"]) == s], "t_path_s") for s in seeds]
    t_exp = [column([e for e in edges if int(e["seed"]) == s], "t_exp_s") for s in seeds]
    pos = np.arange(1, len(seeds) + 1)
    b.boxplot(
        t_exp,
        positions=pos,
        widths=0.7,
        patch_artist=True,
        boxprops={"facecolor": (1.0, 0.85, 0.2, 0.35)},
        showfliers=False,
    )
    b.boxplot(
        t_path,
        positions=pos,
        widths=0.35,
        patch_artist=True,
        boxprops={"facecolor": (0.2, 0.4, 0.9, 0.8)},
        showfliers=False,
    )
    b.set_xticks(pos, [str(s) for s in seeds], fontsize=7, rotation=90)
    b.set_xlabel("mission (seed)")
    b.set_ylabel("edge time (s)")
    b.set_title("T_path (blue, narrow) and T_exp (yellow, wide) of each mission's edges", fontsize=10)
    b.grid(alpha=0.3)
    fig.suptitle("Real-time performance and T_path against T_exp (paper Fig. 10)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def figure11(rows: list[dict[str, Any]], out: Path) -> Path:
    """Fig. 11: route time and remaining time of every mission against the budget."""
    order = sorted(rows, key=lambda r: int(r["seed"]))
    seeds = [int(r["seed"]) for r in order]
    used = column(order, "route_time_s")
    left = column(order, "remaining_s")
    fig, ax = plt.subplots(figsize=(13, 5))
    x = np.arange(len(seeds))
    ax.bar(x, used, color="#4477aa", label="mission time used")
    ax.bar(x, np.maximum(left, 0.0), bottom=used, color="#88cc88", label="remaining time")
    late = left < 0
    if late.any():
        ax.bar(x[late], -left[late], bottom=used[late] + left[late], color="#cc3311", label="over the budget")
    ax.axhline(used[0] + left[0] if len(used) else 7200.0, color="k", lw=1, ls="--", label="budget")
    ax.set_xticks(x, [str(s) for s in seeds], fontsize=7, rotation=90)
    ax.set_xlabel("mission (seed)")
    ax.set_ylabel("s")
    ax.set_title(f"Mission time management over {len(rows)} missions (paper Fig. 11)")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def _fmt(values: NDArray[np.float64], digits: int = 2) -> str:
    if not len(values):
        return "-"
    return (
        f"median {np.median(values):.{digits}f}, min {values.min():.{digits}f}, max {values.max():.{digits}f}"
    )


def report(
    rows: list[dict[str, Any]],
    edges: list[dict[str, Any]],
    out: Path,
    wall_s: float | None,
    command: str,
    scenario: str = "paper",
) -> Path:
    """``report.md``: our figures beside the paper's claims, point by point."""
    n = len(rows)
    success = sum(r["success"] in ("True", True) for r in rows)
    collisions = sum(int(r["collisions"]) for r in rows)
    left = column(rows, "remaining_s")
    proved_rows = [r for r in rows if r["optimum_proved"] in ("True", True)]
    share = column(proved_rows, "weight_share")
    kept = [r for r in rows if r["conservative_proved"] in ("True", True)]
    conservative = column(kept, "conservative_share")
    cpu = column(rows, "planner_cpu_s")
    route_v, path_v = column(rows, "route_violation_s"), column(rows, "path_violation")
    t_path, t_exp = column(edges, "t_path_s"), column(edges, "t_exp_s")
    ratio = t_path / t_exp if len(t_exp) else np.zeros(0)
    proved = sum(r["optimum_proved"] in ("True", True) for r in rows)

    no_violation = route_v.max(initial=0.0) == 0.0 and path_v.max(initial=0.0) == 0.0
    unsafe = sum(e.get("path_safe") in ("False", False) for e in edges)
    over = sum(bool(e.get("limits_broken")) for e in edges)
    worst: dict[str, float] = {}
    for e in edges:
        for item in filter(None, str(e.get("limits_broken", "")).split(";")):
            term, value = item.split("=")
            worst[term] = max(worst.get(term, 0.0), float(value))
    units = {"sway": "m/s", "surge": "m/s", "pitch": "rad", "yaw_rate": "rad/s", "depth": "m"}
    broken_text = (
        "largest mean excess: "
        + ", ".join(f"{k} {v:.2g} {units.get(k, '')}".strip() for k, v in sorted(worst.items()))
        if worst
        else "none"
    )

    def mark(ok: bool) -> str:
        return "met" if ok else "**missed**"

    lines = [
        f"# Monte Carlo study: {n} missions",
        "",
        f"Command: `{command}`" + (f"; wall time {wall_s:.0f} s on this 2-core machine." if wall_s else "."),
        (
            "Each mission: the paper's section 5 protocol (30-50 waypoints, random topology, 15 tasks,"
            " 7200 s, the real Gulf St Vincent map, a static current, random uncertain obstacles),"
            if scenario == "paper"
            else f"Each mission: scenario `{scenario}`, one seed per mission,"
        ),
        "flown through the four services over the Zenoh bus. Offline optimum: the exact route planner with",
        "perfect knowledge of the current and the whole budget, each edge at its straight leg through the"
        " true current in the direction the route takes it"
        f" (proved optimal in {proved} of {n}; a 30 s limit).",
        "",
        "| the paper's claim (section 5) | ours | goal |",
        "| --- | --- | --- |",
        f"| all 50 missions end on time (remaining time positive) | {success} of {n} at the goal on time;"
        f" remaining time {_fmt(left, 0)} s | {mark(success == n)} ({n} of {n}) |",
        f"| no collision | {collisions} collisions | {mark(collisions == 0)} |",
        f"| violations near zero (order 1e-4) | route: {_fmt(route_v, 4)} s over the budget;"
        f" path (eq. 14, weighted, summed over a mission's flown paths): {_fmt(path_v, 4)};"
        f" unsafe paths (land, obstacle, depth, current): {unsafe} of {len(edges)} edges;"
        f" paths over a kinodynamic limit: {over} of {len(edges)} edges ({broken_text})"
        f" | {mark(no_violation)} (zero) |",
        f"| CPU time in the order of 100 s per mission | planner CPU {_fmt(cpu)} s per mission |"
        f" {mark(float(np.median(cpu)) <= 5.0 if len(cpu) else False)} (median <= 5 s) |",
        f"| T_path close to T_exp | T_path / T_exp over {len(ratio)} edges: {_fmt(ratio, 3)} | - |",
        f"| (ours) weight against the offline optimum (the {len(share)} proved) |"
        f" {_fmt(share, 3)} | {mark(float(np.median(share)) >= 0.9 if len(share) else False)}"
        " (median >= 0.90) |",
        f"| (ours) weight against the conservative optimum (the {len(conservative)} proved) |"
        f" {_fmt(conservative, 3)} | - |",
        "",
        f"Weight per mission: {_fmt(column(rows, 'weight'))};"
        f" tasks done: {_fmt(column(rows, 'tasks_done'), 1)};"
        f" re-routes: {_fmt(column(rows, 'reroutes'), 1)}; planner calls per mission:"
        f" route {_fmt(column(rows, 'route_calls'), 0)}, path {_fmt(column(rows, 'path_calls'), 0)}.",
        f"Mission wall time (through the bus): {_fmt(column(rows, 'mission_wall_s'))} s.",
        "",
        "![Fig. 9](fig9.png)",
        "",
        "![Fig. 10](fig10.png)",
        "",
        "![Fig. 11](fig11.png)",
        "",
    ]
    failed = [r for r in rows if r["success"] not in ("True", True)]
    if failed:
        lines += ["## Missions that did not end at the goal on time", ""]
        lines += [
            f"- seed {r['seed']}: {r['outcome']}, remaining {float(r['remaining_s']):.0f} s" for r in failed
        ]
        lines.append("")
    lowest = sorted(proved_rows, key=lambda r: float(r["weight_share"] or 1.0))[:5]
    lines += ["## Lowest shares of the offline optimum", ""]
    lines += [
        f"- seed {r['seed']}: {float(r['weight']):.2f} of {float(r['optimum_weight']):.2f}"
        f" ({r['weight_share']}), {r['reroutes']} re-routes, {float(r['remaining_s']):.0f} s left"
        for r in lowest
    ]
    lines.append("")
    (out / "report.md").write_text("\n".join(lines))
    return out / "report.md"


def write_all(
    rows: list[dict[str, Any]],
    edges: list[dict[str, Any]],
    out: Path,
    wall_s: float | None,
    command: str,
    scenario: str = "paper",
) -> list[Path]:
    return [
        figure9(rows, out / "fig9.png"),
        figure10(rows, edges, out / "fig10.png"),
        figure11(rows, out / "fig11.png"),
        report(rows, edges, out, wall_s, command, scenario),
    ]


def summary_line(rows: list[dict[str, Any]]) -> str:
    ok = sum(r["success"] in ("True", True) for r in rows)
    proved_rows = [r for r in rows if r["optimum_proved"] in ("True", True)]
    share = column(proved_rows, "weight_share")
    kept = [r for r in rows if r["conservative_proved"] in ("True", True)]
    conservative = column(kept, "conservative_share")
    cpu = column(rows, "planner_cpu_s")
    return (
        f"{ok}/{len(rows)} on time; weight share median {statistics.median(share) if len(share) else 0:.3f}"
        f" (conservative {statistics.median(conservative) if len(conservative) else 0:.3f});"
        f" planner CPU median {statistics.median(cpu) if len(cpu) else 0:.2f} s"
    )
