"""The whole operating field of one scenario: the truth the world service owns.

:func:`build_world` assembles, from a :class:`auv_mission.common.scenario.Scenario`, the map raster
of the real coastline, the true current and the vehicle's estimate of it, the waypoint graph with its tasks,
the start and goal, and the true obstacles. Each part draws from its own named random stream of
the scenario seed, so the same seed gives the same world.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import numpy as np
from numpy.typing import NDArray

from auv_mission.common.currents import CurrentField
from auv_mission.common.geo import LocalFrame
from auv_mission.common.route_problem import RouteProblem
from auv_mission.common.scenario import Scenario
from auv_mission.common.validation import InputError
from auv_mission.services.world import coastline as coast
from auv_mission.services.world.graph import (
    assign_tasks,
    choose_start_goal,
    generate_nodes_and_edges,
    route_problem,
    task_graph,
)
from auv_mission.services.world.obstacles import Obstacles, random_obstacles
from auv_mission.services.world.ocean import estimated_field, true_field
from auv_mission.services.world.ocean_data import OceanFile, read_currents, read_seabed
from auv_mission.services.world.seamap import SeaMap, rasterise, with_seabed


@dataclass(frozen=True, eq=False)
class World:
    scenario: Scenario
    frame: LocalFrame
    coastline: coast.Coastline
    seamap: SeaMap
    currents: CurrentField
    """The true current the vehicle flies through."""
    currents_known: CurrentField
    """The vehicle's estimate of it, what the planners see."""
    graph: nx.Graph
    start: int
    goal: int
    obstacles: Obstacles

    @property
    def nodes_m(self) -> NDArray[np.float64]:
        return np.array([self.graph.nodes[i]["pos"] for i in range(self.graph.number_of_nodes())])

    def task_edges(self) -> list[tuple[int, int]]:
        return sorted((u, v) for u, v, t in self.graph.edges(data="task") if t is not None)

    def route_problem(self) -> RouteProblem:
        """The route problem of docs/contracts.md for the whole mission."""
        s = self.scenario
        return route_problem(
            self.graph,
            self.start,
            self.goal,
            s.mission.time_budget_s,
            s.vehicle.speed_mps,
            s.tasks.plain_edge_weight,
        )

    def summary(self) -> dict[str, object]:
        """What the world holds, for people (``auv-mission world info``)."""
        s = self.scenario
        west, east, south, north = self.frame.bounds_deg()
        tasks = [t for _, _, t in self.graph.edges(data="task") if t is not None]
        literal = np.array([t.priority / t.risk_pct for t in tasks]) if tasks else np.zeros(0)
        speed = self.currents.max_speed_on_grid(
            np.linspace(0, self.frame.width_m, 200), np.linspace(0, self.frame.height_m, 200)
        )
        return {
            "scenario": s.name,
            "seed": s.seed,
            "map": {
                "center_deg": [s.map.center_lat_deg, s.map.center_lon_deg],
                "bounds_deg": {"west": west, "east": east, "south": south, "north": north},
                "size_m": [self.frame.width_m, self.frame.height_m],
                "cell_m": self.seamap.cell_m,
                "cells": self.seamap.counts(),
                "coastline_polygons": self.coastline.polygon_count,
            },
            "currents": {
                "field": self.currents.describe(),
                "vortices": getattr(self.currents, "count", 0),
                "max_speed_mps": round(speed, 3),
            },
            "obstacles": {
                "count": self.obstacles.count,
                "sudden": int(np.count_nonzero(self.obstacles.appear_time_s > 0)),
            },
            "graph": {
                "waypoints": self.graph.number_of_nodes(),
                "edges": self.graph.number_of_edges(),
                "connected": nx.is_connected(self.graph),
                "start": self.start,
                "goal": self.goal,
                "start_goal_distance_m": round(
                    float(np.linalg.norm(self.nodes_m[self.start, :2] - self.nodes_m[self.goal, :2])), 1
                ),
            },
            "tasks": {
                "count": len(tasks),
                "weight_model": s.tasks.weight_model,
                "eq3_literal_below_plain_edge": int(np.count_nonzero(literal < s.tasks.plain_edge_weight)),
            },
            "time_budget_s": s.mission.time_budget_s,
        }


def load_coastline(spec: str) -> coast.Coastline:
    """The shipped extract (``"builtin"``) or an extract file."""
    if spec == "builtin":
        return coast.load()
    path = Path(spec)
    if not path.is_file():
        raise InputError("map.coastline", spec, 'no such file (use "builtin" or an extract path)')
    return coast.load(path)


def currents_of(scenario: Scenario, frame: LocalFrame) -> tuple[CurrentField, CurrentField]:
    """The true current and the vehicle's knowledge of it: eq. 5's random vortices and the
    estimate with errors (:mod:`~auv_mission.services.world.ocean`), or an ocean model's file
    (``currents.netcdf``, :mod:`~auv_mission.services.world.ocean_data`): the vehicle plans with
    it, and meets it, or the field of ``currents.netcdf_truth``."""
    c, m = scenario.currents, scenario.map
    if not c.netcdf:
        truth = true_field(c, m.width_m, m.height_m, scenario.rng("currents"))
        return truth, estimated_field(truth, c, scenario.rng("currents-estimate"))

    def read(path: str, field_name: str) -> CurrentField:
        source = OceanFile(path, c.netcdf_u, c.netcdf_v, c.netcdf_depth_m, c.netcdf_start_time, field_name)
        return read_currents(source, frame)

    known = read(c.netcdf, "currents.netcdf")
    return (read(c.netcdf_truth, "currents.netcdf_truth") if c.netcdf_truth else known), known


def build_world(scenario: Scenario) -> World:
    """Everything of the scenario's world (module docstring)."""
    m = scenario.map
    frame = LocalFrame(m.center_lat_deg, m.center_lon_deg, m.width_m, m.height_m)
    coastline = load_coastline(m.coastline)
    if not coastline.covers(frame):
        raise InputError(
            "map.center_lat_deg/center_lon_deg",
            [m.center_lat_deg, m.center_lon_deg],
            f"the box is not inside the coastline extract's region {coastline.region}",
        )
    land = [ring for level, ring in coastline.to_local(frame) if level == 1]
    seamap = rasterise(frame, land, m.cell_m, m.coast_band_m)
    if m.bathymetry:
        depth = read_seabed(m.bathymetry, m.bathymetry_variable, frame, seamap.cell_m, seamap.shape)
        seamap = with_seabed(seamap, depth, m.seabed_clearance_m)
    currents, currents_known = currents_of(scenario, frame)
    nodes, edges = generate_nodes_and_edges(scenario.graph, seamap, scenario.rng("graph"))
    if seamap.seabed_m is not None:  # no waypoint under the seabed: at most the clearance above it
        row, col, _ = seamap.cell_of(nodes[:, 0], nodes[:, 1])
        nodes[:, 2] = np.minimum(nodes[:, 2], seamap.seabed_m[row, col] - m.seabed_clearance_m)
    tasks = assign_tasks(edges, scenario.tasks, scenario.rng("tasks"), scenario.tasks.fixed_rng())
    graph = task_graph(
        nodes,
        edges,
        tasks,
        scenario.vehicle.speed_mps,
        scenario.tasks.weight_model,
        scenario.tasks.plain_edge_weight,
    )
    start, goal = choose_start_goal(nodes, scenario.graph, scenario.rng("start-goal"))
    obstacles = random_obstacles(scenario.obstacles, nodes, edges, seamap, scenario.rng("obstacles"))
    return World(scenario, frame, coastline, seamap, currents, currents_known, graph, start, goal, obstacles)
