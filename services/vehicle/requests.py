"""What the vehicle knows before it starts, and the requests it builds from it (docs/contracts.md).

:class:`MissionSetup` is what the world service gave the vehicle (the map, the graph, the current
estimate) and the truth its simulator flies through. :func:`path_request` is the ``path.request``
body for one leg: the box round its two ends grown by ``mission.path_margin_m``, the current
estimate, the obstacles known at the time (grown by their uncertainty), the land polygons and the
map's non-navigable cells over the box, the vehicle's limits in SI units; :func:`route_request`
the ``route.request`` body from a waypoint, without the edges flown, for the time that may be
planned. Pure: arrays and dataclasses in, message bodies out.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.currents import CurrentField
from auv_mission.common.messages import PathRequest, RouteRequest
from auv_mission.common.path_problem import PathProblem, currents_from_dict
from auv_mission.common.route_problem import RouteProblem
from auv_mission.common.scenario import Scenario, config_table
from auv_mission.services.vehicle.flight import Terrain


@dataclass(frozen=True, eq=False)
class MissionSetup:
    """What the vehicle knows before it starts (from the world service), and the truth it flies."""

    scenario: Scenario
    problem: RouteProblem
    land: list[NDArray[np.float64]]
    size_m: tuple[float, float]
    currents_known: dict[str, Any]
    terrain: Terrain
    navigable: NDArray[np.bool_] | None = None
    """The map's navigable cells (row 0 south), ``cell_m`` apart: paths keep to them."""
    cell_m: float = 50.0
    seabed_m: NDArray[np.float32] | None = None
    """The seabed's depth per cell of ``navigable`` (``map.bathymetry``): paths keep
    ``map.seabed_clearance_m`` above it."""

    @functools.cached_property
    def known_field(self) -> CurrentField:
        """``currents_known`` read once (a gridded field's lists are long): every path request and
        the mission's pricing use this one."""
        return currents_from_dict(self.currents_known)


def path_request(
    setup: MissionSetup,
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    obstacle_centers_m: NDArray[np.float64],
    obstacle_radii_m: NDArray[np.float64],
    seed: int,
    depart_s: float = 0.0,
) -> PathRequest:
    """The ``path.request`` body of one leg (module docstring), to set off at ``depart_s``.

    An obstacle round an end of the leg (where the vehicle is or must go) is shrunk to keep that
    end outside it; one centred on an end is left out.
    """
    s = setup.scenario
    width, height = setup.size_m
    margin = s.mission.path_margin_m
    lo = np.maximum(np.minimum(start[:2], goal[:2]) - margin, 0.0)
    hi = np.minimum(np.maximum(start[:2], goal[:2]) + margin, [width, height])
    ends = np.minimum(
        np.linalg.norm(obstacle_centers_m - start, axis=1), np.linalg.norm(obstacle_centers_m - goal, axis=1)
    )
    kept = ends > 1.0
    land = tuple(
        ring
        for ring in setup.land
        if ring[:, 0].max() >= lo[0]
        and ring[:, 0].min() <= hi[0]
        and ring[:, 1].max() >= lo[1]
        and ring[:, 1].min() <= hi[1]
    )
    v = s.vehicle
    blocked, origin = (
        (None, (0.0, 0.0)) if setup.navigable is None else map_window(setup.navigable, setup.cell_m, lo, hi)
    )
    seabed, seabed_origin = None, (0.0, 0.0)
    if setup.seabed_m is not None:
        window, seabed_origin = raster_window(setup.seabed_m, setup.cell_m, lo, hi)
        seabed = np.asarray(window, dtype=np.float64)
    currents = setup.known_field
    problem = PathProblem(
        start_m=start,
        goal_m=goal,
        speed_mps=v.speed_mps,
        bounds_m=np.array([[lo[0], hi[0]], [lo[1], hi[1]], [v.z_min_m, v.z_max_m]]),
        currents=currents,
        obstacle_centers_m=obstacle_centers_m[kept].reshape(-1, 3),
        obstacle_radii_m=np.minimum(obstacle_radii_m[kept], 0.95 * ends[kept]),
        land=land,
        limits=v.limits(),
        map_blocked=blocked,
        map_origin_m=origin,
        map_cell_m=setup.cell_m,
        depart_s=0.0 if currents.steady else depart_s,  # a steady current: the request as before
        seabed_m=seabed,
        seabed_origin_m=seabed_origin,
        seabed_cell_m=setup.cell_m,
        seabed_clearance_m=s.map.seabed_clearance_m,
    )
    return PathRequest(problem=problem.to_dict(), seed=seed, config=config_table(s.path_planner))


def map_window(
    navigable: NDArray[np.bool_], cell_m: float, lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> tuple[NDArray[np.bool_], tuple[float, float]]:
    """The non-navigable cells over the box ``lo``-``hi``, one cell more each side (row 0 south),
    and the window's origin: the path problem's ``map``."""
    window, origin = raster_window(navigable, cell_m, lo, hi)
    return ~window, origin


def raster_window(
    raster: NDArray[Any], cell_m: float, lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> tuple[NDArray[Any], tuple[float, float]]:
    """The cells of ``raster`` over the box ``lo``-``hi``, one cell more each side, and the
    window's origin (the map's cells, and the seabed's)."""
    rows, cols = raster.shape
    c0, r0 = (max(int(np.floor(x / cell_m)) - 1, 0) for x in lo)
    c1, r1 = (int(np.ceil(x / cell_m)) + 1 for x in hi)
    c1, r1 = min(c1, cols), min(r1, rows)
    return raster[r0:r1, c0:c1], (c0 * cell_m, r0 * cell_m)


def route_request(
    setup: MissionSetup,
    node: int,
    used: list[tuple[int, int]],
    plannable_s: float,
    seed: int,
    problem: RouteProblem | None = None,
) -> RouteRequest:
    """The ``route.request`` body from waypoint ``node``, without the ``used`` edges, within
    ``plannable_s`` (section 4.3's re-routing; also the first route, from the start), on
    ``problem`` (default: the mission's; the vehicle sends it with the edge times it knows now)."""
    problem = (problem or setup.problem).rerouted(node, used, plannable_s)
    config = config_table(setup.scenario.route_planner)
    return RouteRequest(problem=problem.to_dict(), planner="de", seed=seed, config=config)
