"""Figures: the world as in the paper's Fig. 1 and 4 (map, currents, obstacles, task graph), the
path of Fig. 4 and the mission flown of Fig. 12 (by one vehicle, or by a fleet: :func:`render_fleet`).

The map figures draw a :class:`Scene`: what they show, taken from a built world
(:meth:`Scene.of_world`) or from a recording's messages (``auv_mission.replay.scene``), so a
recorded mission is drawn without building its world again. Drawn with matplotlib's object API
(``Figure``, no pyplot), so no global backend state is touched.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from numpy.typing import NDArray

from auv_mission.common.currents import CurrentField
from auv_mission.common.path_problem import PathProblem
from auv_mission.common.route_problem import RouteProblem
from auv_mission.services.path_planner.planner import PathResult
from auv_mission.services.world.model import World

LAND_RGB = (0.80, 0.74, 0.58)
WATER_RGB = (0.86, 0.93, 1.00)
BAND_RGB = (0.55, 0.58, 0.62)


@dataclass(frozen=True, eq=False)
class Scene:
    """What a map figure shows (all local metres; raster row 0 at the south).

    ``values`` is the map raster (0 land, 1 water, between: the uncertain coastal band) of cells
    ``cell_m`` wide; ``west_deg``/``south_deg`` the geographic corner of the box; ``currents`` the
    TRUE current; obstacles as the world holds them (``appear_s > 0``: appear during the
    mission), ``fresh_uncertainty_m`` the radius a fresh sonar contact adds; ``graph`` the route
    problem of the whole mission (waypoints, edges, tasks, weights, start, goal).
    """

    name: str
    seed: int
    values: NDArray[np.float32]
    cell_m: float
    west_deg: float
    south_deg: float
    currents: CurrentField
    obstacle_centers_m: NDArray[np.float64]
    obstacle_radii_m: NDArray[np.float64]
    obstacle_appear_s: NDArray[np.float64]
    fresh_uncertainty_m: float
    graph: RouteProblem
    weight_model: str

    @classmethod
    def of_world(cls, world: World) -> Scene:
        s = world.scenario
        west, _, south, _ = world.frame.bounds_deg()
        obstacles = world.obstacles
        return cls(
            name=s.name,
            seed=s.seed,
            values=world.seamap.values,
            cell_m=world.seamap.cell_m,
            west_deg=west,
            south_deg=south,
            currents=world.currents,
            obstacle_centers_m=obstacles.centers_m,
            obstacle_radii_m=obstacles.radii_m,
            obstacle_appear_s=obstacles.appear_time_s,
            fresh_uncertainty_m=s.sonar.sigmas * s.sonar.position_sigma_m,
            graph=world.route_problem(),
            weight_model=s.tasks.weight_model,
        )

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the raster."""
        rows, cols = self.values.shape
        return 0.0, cols * self.cell_m, 0.0, rows * self.cell_m

    def value_at(self, x_m: NDArray[np.float64], y_m: NDArray[np.float64]) -> NDArray[np.float32]:
        """The raster value at each point (0 outside it)."""
        rows, cols = self.values.shape
        col, row = np.floor(x_m / self.cell_m).astype(np.intp), np.floor(y_m / self.cell_m).astype(np.intp)
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
        hit = self.values[np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)]
        return np.where(inside, hit, np.float32(0.0))

    def task_edges(self) -> NDArray[np.intp]:
        return np.flatnonzero(self.graph.has_task)


def _figure(ax: Axes) -> Figure:
    figure = ax.get_figure()
    assert isinstance(figure, Figure)
    return figure


def map_image(values_raster: NDArray[np.float32]) -> NDArray[np.float64]:
    """RGB image of the raster: land sand, coastal band grey (lighter further out), water blue."""
    values = values_raster.astype(float)
    image = np.empty((*values.shape, 3))
    image[:] = WATER_RGB
    image[values == 0.0] = LAND_RGB
    band = (values > 0.0) & (values < 1.0)
    shade = (values[band] / 0.3)[:, np.newaxis]
    image[band] = np.asarray(BAND_RGB) * (1 - 0.4 * shade) + np.asarray(WATER_RGB) * 0.4 * shade
    return image


def draw_map(ax: Axes, scene: Scene) -> None:
    x0, x1, y0, y1 = scene.extent_m
    ax.imshow(map_image(scene.values), origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest")


def draw_currents(ax: Axes, scene: Scene, arrows: int = 28) -> None:
    """Current arrows of the true field over water."""
    x0, x1, y0, y1 = scene.extent_m
    x = np.linspace(x0, x1, arrows + 2)[1:-1]
    y = np.linspace(y0, y1, arrows + 2)[1:-1]
    u, v = scene.currents.on_grid(x, y)
    gx, gy = np.meshgrid(x, y)
    wet = scene.value_at(gx, gy) > 0.0
    quiver = ax.quiver(
        gx[wet],
        gy[wet],
        u[wet],
        v[wet],
        color="#1f5f8b",
        scale=18.0,
        width=0.0025,
        alpha=0.8,
        zorder=2,
    )
    ax.quiverkey(quiver, 1.08, -0.06, 0.5, "current 0.5 m/s", labelpos="E", fontproperties={"size": 8})


def draw_obstacles(ax: Axes, scene: Scene) -> None:
    """True obstacles (filled) and the uncertainty a fresh sonar contact leaves (dashed)."""
    fresh = scene.fresh_uncertainty_m
    for (x, y, _), r, t in zip(
        scene.obstacle_centers_m, scene.obstacle_radii_m, scene.obstacle_appear_s, strict=True
    ):
        sudden = t > 0
        ax.add_patch(Circle((x, y), r, color="#c0392b", alpha=0.35 if sudden else 0.7, zorder=3))
        ax.add_patch(Circle((x, y), r + fresh, fill=False, ls="--", lw=1.0, color="#c0392b", zorder=3))
        if sudden:
            ax.annotate(
                f"t={t:.0f} s",
                (x, y),
                textcoords="offset points",
                xytext=(0, r / 30 + 6),
                ha="center",
                fontsize=7,
                color="#7b241c",
                zorder=6,
            )


def draw_graph(ax: Axes, scene: Scene) -> None:
    """Edges (grey), task edges (coloured by weight, labelled with priority), waypoints, start, goal."""
    g = scene.graph
    pos = g.nodes_m[:, :2]
    plain = [(pos[u], pos[v]) for u, v in g.edges[~g.has_task]]
    ax.add_collection(LineCollection(plain, colors="0.35", linewidths=0.7, alpha=0.7, zorder=4))
    tasks = scene.task_edges()
    segments = [(pos[u], pos[v]) for u, v in g.edges[tasks]]
    cmap = ListedColormap(colormaps["plasma"](np.linspace(0.0, 0.8, 256)))
    lines = LineCollection(segments, array=g.weights[tasks], cmap=cmap, linewidths=3.0, zorder=5)
    ax.add_collection(lines)
    _figure(ax).colorbar(
        lines,
        ax=ax,
        orientation="horizontal",
        fraction=0.04,
        pad=0.08,
        aspect=40,
        label=f"task edge weight ({scene.weight_model} model); labels: priority",
    )
    for e in tasks:
        mid = (pos[g.edges[e, 0]] + pos[g.edges[e, 1]]) / 2
        ax.text(
            mid[0],
            mid[1],
            f"{g.priority[e]:.0f}",
            fontsize=7,
            ha="center",
            va="center",
            zorder=7,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
        )
    ax.plot(pos[:, 0], pos[:, 1], "o", ms=3.5, color="black", zorder=6)
    ax.plot(*pos[g.start], "s", ms=10, color="#e74c3c", mec="black", zorder=8)
    ax.plot(*pos[g.goal], "s", ms=10, color="#27ae60", mec="black", zorder=8)


def render_world(world: World, out: Path) -> Path:
    """Write the world figure (the paper's Fig. 1 and 4 in one) as a PNG to ``out``."""
    scene = Scene.of_world(world)
    fig = Figure(figsize=(11, 10), dpi=110)
    ax = fig.subplots()
    _draw_scene(ax, scene)
    ax.set_title(
        f"{scene.name} (seed {scene.seed}): {scene.graph.node_count} waypoints, "
        f"{len(scene.task_edges())} tasks, {len(scene.obstacle_radii_m)} obstacles, "
        f"{scene.currents.describe()}"
    )
    return _legend_and_save(fig, ax, [Patch(color=BAND_RGB, label="uncertain coast band")], [], out)


def _draw_scene(ax: Axes, scene: Scene) -> None:
    """The map, the true current, the obstacles, the graph and the axes of the whole box."""
    draw_map(ax, scene)
    draw_currents(ax, scene)
    draw_obstacles(ax, scene)
    draw_graph(ax, scene)
    _map_axes(ax, scene)


def render_path(problem: PathProblem, best: PathResult, grid: PathResult | None, out: Path) -> Path:
    """The paper's Fig. 4: the best path and its alternatives over the current and obstacles."""
    fig = Figure(figsize=(8.5, 8), dpi=110)
    ax = fig.subplots()
    (x0, x1), (y0, y1) = problem.bounds_m[0], problem.bounds_m[1]
    xs = np.linspace(x0, x1, 30)
    ys = np.linspace(y0, y1, 30)
    u, v = problem.currents.on_grid(xs, ys)
    gx, gy = np.meshgrid(xs, ys)
    ax.quiver(gx, gy, u, v, np.hypot(u, v), cmap="Blues", scale=14.0, width=0.003, zorder=1)
    for ring in problem.land:
        ax.fill(ring[:, 0], ring[:, 1], color=LAND_RGB, zorder=2)
    for center, radius in zip(problem.obstacle_centers_m, problem.obstacle_radii_m, strict=True):
        ax.add_patch(Circle((center[0], center[1]), radius, color="#c0392b", alpha=0.6, zorder=3))
    for alternative in best.alternatives:
        ax.plot(alternative[:, 0], alternative[:, 1], color="#8e44ad", lw=0.9, alpha=0.6, zorder=4)
    if grid is not None and grid.safe:
        ax.plot(
            grid.points[:, 0],
            grid.points[:, 1],
            color="0.2",
            lw=1.2,
            ls="--",
            zorder=5,
            label=f"grid planner: {grid.time_s:.0f} s",
        )
    ax.plot(
        best.points[:, 0],
        best.points[:, 1],
        color="#e67e22",
        lw=2.8,
        zorder=6,
        label=f"Firefly best: {best.time_s:.0f} s",
    )
    ax.plot([], [], color="#8e44ad", lw=0.9, label="Firefly alternatives")
    ax.plot(*problem.start_m[:2], "s", ms=10, color="#e74c3c", mec="black", zorder=7)
    ax.plot(*problem.goal_m[:2], "s", ms=10, color="#27ae60", mec="black", zorder=7)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("Path through the current: best and alternatives (paper Fig. 4)")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    return out


def _map_axes(ax: Axes, scene: Scene) -> None:
    """Limits, kilometre ticks and labels of the whole map."""
    x0, x1, y0, y1 = scene.extent_m
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ticks = np.arange(0, max(x1, y1) + 1, 1000)
    ax.set_xticks(ticks[ticks <= x1], [f"{t / 1000:g}" for t in ticks[ticks <= x1]])
    ax.set_yticks(ticks[ticks <= y1], [f"{t / 1000:g}" for t in ticks[ticks <= y1]])
    west, south = scene.west_deg, scene.south_deg
    ax.set_xlabel(f"east (km) from {abs(west):.4f}° {'E' if west >= 0 else 'W'}")
    ax.set_ylabel(f"north (km) from {abs(south):.4f}° {'S' if south < 0 else 'N'}")


def _legend_and_save(fig: Figure, ax: Axes, after_land: list[Any], before_ends: list[Any], out: Path) -> Path:
    """The map's legend (land, obstacles, sonar, edges, start, goal) with extra entries, then the PNG."""
    handles = [
        Patch(color=LAND_RGB, label="land"),
        *after_land,
        Patch(color="#c0392b", alpha=0.7, label="obstacle (faint: appears later)"),
        Line2D([], [], ls="--", color="#c0392b", label="sonar uncertainty"),
        Line2D([], [], color="0.35", label="edge"),
        *before_ends,
        Line2D([], [], marker="s", ls="", color="#e74c3c", mec="black", label="start"),
        Line2D([], [], marker="s", ls="", color="#27ae60", mec="black", label="goal"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, framealpha=0.9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    return out


def render_mission(
    scene: Scene,
    flown_m: NDArray[np.float64],
    routes: list[tuple[list[int], bool]],
    out: Path,
    title: str | None = None,
) -> Path:
    """The paper's Fig. 12: the routes planned during the mission and the path the vehicle flew.

    Over the map, the true current, the obstacles and the waypoint graph with its task edges:
    each planned route as a polyline over the world's node positions (``routes``: node indices
    and whether the route was discarded by a re-plan: discarded ones dashed grey, the others, the
    final route, solid), the flown track ``flown_m (N, 3)`` as a thick line, its start and end
    marked. Written as a PNG to ``out`` (parent folders created); returns ``out``.
    """
    fig = Figure(figsize=(11, 10), dpi=110)
    ax = fig.subplots()
    _draw_scene(ax, scene)
    discarded = _draw_routes(ax, scene, routes, color="#17becf", lw=2.2, alpha=0.95)
    _draw_flown(ax, flown_m, "#0b3d91")
    if title is None:
        planned = f"{len(routes)} routes planned ({discarded} discarded)"
        title = f"{scene.name} (seed {scene.seed}): mission flown, {planned}"
    ax.set_title(title)
    flown_handles = [
        Line2D([], [], ls="--", lw=1.6, color="0.45", label="discarded route"),
        Line2D([], [], lw=2.2, color="#17becf", label="final route"),
        Line2D([], [], lw=3.2, color="#0b3d91", label="flown path"),
        Line2D([], [], marker="o", ls="", color="white", mec="#0b3d91", mew=2.0, label="flight start"),
        Line2D([], [], marker="X", ls="", color="#0b3d91", mec="white", ms=10, label="flight end"),
    ]
    return _legend_and_save(fig, ax, [], flown_handles, out)


def _draw_routes(
    ax: Axes, scene: Scene, routes: list[tuple[list[int], bool]], color: str, lw: float, alpha: float
) -> int:
    """Each route over the graph's nodes: discarded ones dashed grey, the others solid in ``color``;
    returns how many were discarded."""
    pos = scene.graph.nodes_m[:, :2]
    discarded = 0
    for nodes, dropped in routes:
        if len(nodes) < 2:
            continue
        xy = pos[np.asarray(nodes, dtype=np.intp)]
        if dropped:
            discarded += 1
            ax.plot(xy[:, 0], xy[:, 1], ls="--", lw=1.6, color="0.45", alpha=0.9, zorder=9)
        else:
            ax.plot(xy[:, 0], xy[:, 1], ls="-", lw=lw, color=color, alpha=alpha, zorder=10)
    return discarded


def _draw_flown(ax: Axes, flown_m: NDArray[np.float64], color: str) -> None:
    """The track flown ``(N, 3)`` as a thick line in ``color``, its start (o) and end (X) marked."""
    flown = np.asarray(flown_m, dtype=float).reshape(-1, 3)
    if len(flown):
        ax.plot(flown[:, 0], flown[:, 1], lw=3.2, color=color, solid_capstyle="round", zorder=11)
        ax.plot(*flown[0, :2], "o", ms=8, color="white", mec=color, mew=2.0, zorder=12)
        ax.plot(*flown[-1, :2], "X", ms=11, color=color, mec="white", zorder=12)


FLEET_COLORS = ("#0b3d91", "#00897b", "#8b4513", "#00bcd4", "#212121", "#827717", "#546e7a")
"""One colour per vehicle of a fleet figure, in order (then again from the first): none of them
the red of the start and the obstacles, the green of the goal, the blue of the water or the
purples and oranges of the task edges' weight scale."""


@dataclass(frozen=True, eq=False)
class Flight:
    """One vehicle of a fleet figure: its legend ``label`` (its name first), the track it flew
    ``flown_m (N, 3)`` and the routes it planned (as :func:`render_mission` takes them)."""

    label: str
    flown_m: NDArray[np.float64]
    routes: list[tuple[list[int], bool]]


def render_fleet(scene: Scene, flights: list[Flight], out: Path, title: str | None = None) -> Path:
    """Fig. 12 of a fleet: :func:`render_mission` with each vehicle's final route(s) and track in its
    own colour (:data:`FLEET_COLORS`) and one legend entry per vehicle (``Flight.label``); the
    discarded routes of every vehicle dashed grey. Written as a PNG to ``out``; returns ``out``."""
    fig = Figure(figsize=(11, 10), dpi=110)
    ax = fig.subplots()
    _draw_scene(ax, scene)
    colors = [FLEET_COLORS[i % len(FLEET_COLORS)] for i in range(len(flights))]
    for flight, color in zip(flights, colors, strict=True):
        _draw_routes(ax, scene, flight.routes, color=color, lw=1.8, alpha=0.6)
        _draw_flown(ax, flight.flown_m, color)
    ax.set_title(title if title is not None else f"{scene.name} (seed {scene.seed}): fleet of {len(flights)}")
    handles = [
        Line2D([], [], ls="--", lw=1.6, color="0.45", label="discarded route"),
        Line2D([], [], lw=1.8, color="0.2", alpha=0.6, label="final route (thin, vehicle's colour)"),
        *(
            Line2D([], [], lw=3.2, color=color, label=flight.label)
            for flight, color in zip(flights, colors, strict=True)
        ),
        Line2D([], [], marker="o", ls="", color="white", mec="0.2", mew=2.0, label="flight start"),
        Line2D([], [], marker="X", ls="", color="0.2", mec="white", ms=10, label="flight end"),
    ]
    return _legend_and_save(fig, ax, [], handles, out)
