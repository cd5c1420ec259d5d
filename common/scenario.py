"""Scenario files: one TOML document that describes a whole mission, declared field by field.

A scenario holds the map region and cell size, the currents, the obstacles and the sonar, the
waypoint graph (or the parameters that generate it), the tasks, the vehicle's limits, the time
budget, the planners' parameters and the seed. Every field is declared once, here: its type, its
bounds, its default and what it means (``Annotated[..., Meta(...)]``). The defaults are the
paper's setting (sections 2-5), so an empty file is the paper's mission; ``scenarios/paper.toml``
spells them all out. :mod:`auv_mission.common.scenario_reader` reads and validates a file against
these declarations; the tables of ``docs/scenario.md`` are generated from them
(:func:`auv_mission.common.declared.reference`, ``python3 dev.py docs``).

Intervals are ``[low, high]`` (a single number means ``[x, x]``). Units are in the names.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import asdict, dataclass, field
from typing import Annotated, Any, Literal, get_args

import numpy as np
from msgspec import Meta

from auv_mission.common.declared import INTERVAL, Declared
from auv_mission.common.kinematics import VehicleLimits

Positive = Annotated[float, Meta(gt=0)]
NonNegative = Annotated[float, Meta(ge=0)]
Point2 = tuple[float, float]
Point3 = tuple[float, float, float]
Interval = tuple[float, float]


def about(text: str, **bounds: Any) -> Meta:
    """A field's bounds and meaning (its row in docs/scenario.md)."""
    return Meta(description=text, **bounds)


@dataclass(frozen=True)
class MapConfig(Declared):
    """`[map]`: the box and its raster (section 2; defaults: off Port Adelaide, SA)."""

    center_lat_deg: Annotated[float, about("box centre latitude", ge=-85.0, le=85.0)] = -34.85
    center_lon_deg: Annotated[float, about("box centre longitude", ge=-180.0, le=180.0)] = 138.49
    width_m: Annotated[float, about("east-west size (at most 200 km)", gt=0.0, le=200_000.0)] = 10_000.0
    height_m: Annotated[float, about("north-south size (at most 200 km)", gt=0.0, le=200_000.0)] = 10_000.0
    cell_m: Annotated[
        float, about("raster cell size (at most a quarter of the box; at most 25 million cells)", gt=0.0)
    ] = 50.0
    coast_band_m: Annotated[
        float, about("sea cells this close to the shore are uncertain, valued in (0, 0.3]", ge=0.0)
    ] = 150.0
    coastline: Annotated[
        str,
        about(
            "the shipped Gulf St Vincent extract (`builtin`), or the path of an extract file made by"
            " `auv-mission world extract-coastline`; the box must lie inside its region"
        ),
    ] = "builtin"
    bathymetry: Annotated[
        str,
        about(
            "a NetCDF seabed grid (GEBCO-style elevation, or depth positive down; docs/ocean-data.md):"
            " paths keep `seabed_clearance_m` above it, shallower cells count as land (default: none)"
        ),
    ] = ""
    bathymetry_variable: Annotated[str, about("the file's seabed variable (default: found by name)")] = ""
    seabed_clearance_m: Annotated[
        float, about("with `bathymetry`: the least height kept above the seabed", ge=0.0)
    ] = 5.0


@dataclass(frozen=True)
class VortexSpec(Declared):
    """`[[currents.vortices]]`: one Lamb vortex of eq. 5 given explicitly."""

    center_m: Annotated[Point2, about("[x, y] of the centre")]
    radius_m: Annotated[float, about("the vortex radius", gt=0.0)]
    strength_m2ps: Annotated[float, about("circulation (positive: counter-clockwise)")]


@dataclass(frozen=True)
class CurrentsConfig(Declared):
    """`[currents]`: the true current (eq. 5) and the error of the vehicle's estimate of it.

    Random vortices (when ``vortices`` lists none): ``count`` centres uniform over the box grown by
    ``center_margin_m``, radii uniform in ``radius_m``, a random sense of rotation, and a strength
    chosen so that the vortex alone peaks at a speed uniform in ``peak_speed_mps``. If the sum then
    exceeds ``max_speed_mps`` anywhere on a 200 x 200 grid of the box, every strength is scaled
    down to meet it, so the current never beats the vehicle.
    """

    count: Annotated[
        int, about("number of random Lamb vortices (ignored when `vortices` lists some)", ge=0, le=1000)
    ] = 12
    radius_m: Annotated[tuple[Positive, Positive], INTERVAL, about("vortex radius")] = (300.0, 1000.0)
    peak_speed_mps: Annotated[
        tuple[NonNegative, NonNegative],
        INTERVAL,
        about("the peak speed of each vortex alone; sets its strength"),
    ] = (0.1, 0.5)
    max_speed_mps: Annotated[
        float, about("the whole field is scaled down to peak at most this (0: no current)", ge=0.0)
    ] = 1.0
    center_margin_m: Annotated[float, about("vortex centres may lie this far outside the box", ge=0.0)] = (
        1000.0
    )
    uniform_mps: Annotated[Point2, about("a constant stream (east, north) added to the vortices")] = (
        0.0,
        0.0,
    )
    vortices: Annotated[tuple[VortexSpec, ...], about("listed vortices, in place of the random ones")] = ()
    estimate_center_sigma_m: Annotated[
        float, about("error of the vehicle's estimate: vortex centres, per axis", ge=0.0)
    ] = 50.0
    estimate_radius_sigma: Annotated[
        float, about("relative error of the estimated radii", ge=0.0, lt=1.0)
    ] = 0.05
    estimate_strength_sigma: Annotated[float, about("relative error of the estimated strengths", ge=0.0)] = (
        0.1
    )
    netcdf: Annotated[
        str,
        about(
            "a CF NetCDF file of an ocean model's current (HYCOM, Copernicus Marine, ROMS) in place of"
            " the vortices: what the vehicle plans with (docs/ocean-data.md; a relative path is taken"
            " from the working directory)"
        ),
    ] = ""
    netcdf_truth: Annotated[
        str, about("the current the vehicle really meets, from another such file (default: `netcdf`)")
    ] = ""
    netcdf_u: Annotated[str, about("the file's east velocity variable (default: found by name)")] = ""
    netcdf_v: Annotated[str, about("the file's north velocity variable (default: found by name)")] = ""
    netcdf_depth_m: Annotated[
        float, about("the depth a file with depth layers is read at (interpolated)", ge=0.0)
    ] = 0.0
    netcdf_start_time: Annotated[
        str, about("the UTC time of mission time 0, ISO 8601 (default: the file's first time)")
    ] = ""


@dataclass(frozen=True)
class ObstacleSpec(Declared):
    """`[[obstacles.obstacles]]`: one true obstacle, a sphere, present from ``appear_time_s`` on."""

    center_m: Annotated[Point3, about("[x, y, z] of the centre, in the map box")]
    radius_m: Annotated[float, about("the sphere's radius", gt=0.0)]
    appear_time_s: Annotated[float, about("when it appears (0: from the start)", ge=0.0)] = 0.0


@dataclass(frozen=True)
class ObstaclesConfig(Declared):
    """`[obstacles]`: true obstacles (section 2), random near the graph's edges, or listed.

    A random obstacle sits on a random edge (uniform along it, Gaussian ``lateral_sigma_m``
    across it: the paper's ``Theta_p ~ N(0, sigma_p^2)`` between ``p^a`` and ``p^b``), at a depth
    uniform in ``depth_m``, with a radius uniform in ``radius_m``, in navigable water and at least
    ``clearance_m`` (horizontally) from every waypoint. ``sudden`` of them appear during the
    mission at times uniform in ``appear_time_s`` (the paper's sudden changes).
    """

    count: Annotated[
        int, about("number of random obstacles (ignored when `obstacles` lists some)", ge=0, le=1000)
    ] = 6
    radius_m: Annotated[tuple[Positive, Positive], INTERVAL, about("obstacle radius (spheres)")] = (
        50.0,
        150.0,
    )
    depth_m: Annotated[Interval, INTERVAL, about("depth of the centre")] = (0.0, 100.0)
    lateral_sigma_m: Annotated[float, about("spread across the edge an obstacle is placed on", ge=0.0)] = (
        100.0
    )
    clearance_m: Annotated[
        float, about("every waypoint stays this far beyond an obstacle's radius (horizontally)", ge=0.0)
    ] = 50.0
    sudden: Annotated[
        int, about("how many appear during the mission (default 2, or `count` if less)", ge=0)
    ] = 2
    appear_time_s: Annotated[
        tuple[NonNegative, NonNegative], INTERVAL, about("when the sudden ones appear")
    ] = (
        600.0,
        3600.0,
    )
    obstacles: Annotated[
        tuple[ObstacleSpec, ...], about("listed obstacles, in place of the random ones")
    ] = ()


@dataclass(frozen=True)
class SonarConfig(Declared):
    """`[sonar]`: contacts within ``range_m``, Gaussian noise, uncertainty growing with time.

    A track's uncertainty radius is ``sigmas * position_sigma_m`` when just seen and grows by
    ``uncertainty_growth_mps`` for every second since the obstacle was last seen.
    """

    range_m: Annotated[float, about("obstacles whose surface is this close are seen", gt=0.0)] = 400.0
    position_sigma_m: Annotated[float, about("Gaussian noise of a contact's centre, per axis", ge=0.0)] = 10.0
    radius_sigma_m: Annotated[float, about("Gaussian noise of a contact's radius", ge=0.0)] = 5.0
    sigmas: Annotated[
        float,
        about(
            "uncertainty radius right after a contact, in position sigmas (divided by the square"
            " root of the number of contacts)",
            ge=0.0,
        ),
    ] = 3.0
    uncertainty_growth_mps: Annotated[
        float, about("growth of the uncertainty radius per second since last seen", ge=0.0)
    ] = 0.2


@dataclass(frozen=True)
class TaskSpec(Declared):
    """`[[tasks.tasks]]`: one task (eq. 1) on the edge ``(u, v)`` (needs a listed graph)."""

    edge: Annotated[
        tuple[Annotated[int, Meta(ge=0)], Annotated[int, Meta(ge=0)]], about("[u, v] of graph.edges")
    ]
    priority: Annotated[float, about("within [1, 10]", ge=1.0, le=10.0)]
    risk_pct: Annotated[float, about("in (0, 100]", gt=0.0, le=100.0)]
    duration_s: Annotated[float, about("time to do the task", ge=0.0)]


@dataclass(frozen=True)
class GraphConfig(Declared):
    """`[graph]`: the waypoint graph (eq. 2, 4): generated, or listed as ``nodes`` and ``edges``.

    Generated: ``waypoints`` nodes uniform over navigable water at depths uniform in ``depth_m``;
    edges from the Delaunay triangulation that are no longer than ``max_edge_m`` and whose straight
    segment stays on navigable water; then the shortest such segments between components until the
    graph is connected (docs/world.md). ``start``/``goal`` default to a random pair at least
    ``min_start_goal_m`` apart (the farthest pair if none is).

    ``layout = "gaussian"`` draws the waypoints' horizontal positions from a Gaussian instead, kept
    where they fall on navigable water (rejection: a truncated Gaussian). The paper, section 5:
    "the network topology also transforms randomly with a Gaussian distribution on the problem
    search space"; it gives neither the mean nor the spread (and eq. 4 of section 2 is uniform).
    Ours: centred on ``gaussian_center_m`` (default: the centroid of the navigable water, the
    search space; the box centre off Port Adelaide is on land), ``gaussian_sigma_m`` per axis
    (default: the navigable water's own standard deviation per axis, so the cloud is as wide as
    the water and denser in its middle).
    """

    waypoints: Annotated[
        tuple[Annotated[int, Meta(ge=2, le=5000)], Annotated[int, Meta(ge=2, le=5000)]],
        INTERVAL,
        about("number of waypoints, an integer or a uniform integer range [low, high] within [2, 5000]"),
    ] = (30, 50)
    depth_m: Annotated[Interval, INTERVAL, about("waypoint depth")] = (0.0, 100.0)
    max_edge_m: Annotated[
        float, about("longest Delaunay edge kept (longer ones only to connect pieces)", gt=0.0)
    ] = 3000.0
    min_start_goal_m: Annotated[
        float, about("a random start and goal are at least this far apart", ge=0.0)
    ] = 5000.0
    start: Annotated[
        Annotated[int, Meta(ge=0)] | None, about("node index of the start (default: random)")
    ] = None
    goal: Annotated[Annotated[int, Meta(ge=0)] | None, about("node index of the goal (default: random)")] = (
        None
    )
    nodes: Annotated[
        tuple[Point3, ...], about("listed waypoints [[x, y, z], ...], each on navigable water; needs `edges`")
    ] = ()
    edges: Annotated[
        tuple[tuple[Annotated[int, Meta(ge=0)], Annotated[int, Meta(ge=0)]], ...],
        about("listed edges [[u, v], ...]; the graph must be connected"),
    ] = ()
    layout: Annotated[
        Literal["uniform", "gaussian"],
        about(
            "generated waypoints: `uniform` over navigable water (eq. 4), or `gaussian` (section 5:"
            ' "a Gaussian distribution on the problem search space"), truncated to navigable water'
        ),
    ] = "uniform"
    gaussian_center_m: Annotated[
        Point2 | None,
        about("[x, y] mean of the `gaussian` layout (default: the centroid of the navigable water)"),
    ] = None
    gaussian_sigma_m: Annotated[
        tuple[Positive, Positive] | None,
        about(
            "[x, y] standard deviation of the `gaussian` layout (default: the navigable water's own,"
            " per axis)"
        ),
    ] = None


WeightModel = Literal["intent", "paper"]
WEIGHT_MODELS: tuple[WeightModel, ...] = get_args(WeightModel)


@dataclass(frozen=True)
class TasksConfig(Declared):
    """`[tasks]`: tasks (eq. 1) on random distinct edges, or listed, and the weight model (eq. 3).

    ``weight_model``: ``"paper"`` is eq. 3 as printed (``priority / risk``); ``"intent"`` (the
    default) is ``plain_edge_weight + priority * (1 - risk / 100)`` (docs/world.md explains why).

    ``seed`` set: one fixed set of tasks for every mission. The paper, section 5: "A fixed set of
    15 tasks, which characterized with risk percentage, priority value, and completion time, is
    specified and randomly assigned to some of the edges of the graph." The tasks' priority, risk
    and duration are drawn from a stream of ``seed`` alone (:meth:`fixed_rng`), so every scenario
    seed gets the same tasks; which edges they go on is drawn from the scenario seed's ``"tasks"``
    stream, so on each mission's own graph (the paper changes the graph every run too). Unset (the
    default): each scenario seed draws its own tasks.
    """

    count: Annotated[int, about("tasks on distinct random edges (ignored when `tasks` lists some)", ge=0)] = (
        15
    )
    priority: Annotated[
        tuple[Annotated[float, Meta(ge=1.0, le=10.0)], Annotated[float, Meta(ge=1.0, le=10.0)]],
        INTERVAL,
        about("within [1, 10]"),
    ] = (1.0, 10.0)
    risk_pct: Annotated[
        tuple[Annotated[float, Meta(ge=0.0, le=100.0)], Annotated[float, Meta(ge=0.0, le=100.0)]],
        INTERVAL,
        about("drawn in (low, high]: never 0"),
    ] = (0.0, 100.0)
    duration_s: Annotated[tuple[NonNegative, NonNegative], INTERVAL, about("time to do the task")] = (
        20.0,
        200.0,
    )
    weight_model: Annotated[
        WeightModel,
        about(
            "`intent`: `plain + priority * (1 - risk/100)`; `paper`: eq. 3 as printed, `priority /"
            " risk` (see world.md)"
        ),
    ] = "intent"
    plain_edge_weight: Annotated[float, about("weight of an edge without a task", ge=0.0)] = 1.0
    tasks: Annotated[tuple[TaskSpec, ...], about("listed tasks, in place of the random ones")] = ()
    seed: Annotated[
        Annotated[int, Meta(ge=0)] | None,
        about(
            "one fixed set of tasks for every mission (section 5): priority, risk and duration drawn"
            " from this seed alone, the edges they go on from the scenario seed (default: unset, the"
            " tasks drawn per scenario seed; ignored when `tasks` lists some)"
        ),
    ] = None

    def fixed_rng(self) -> np.random.Generator | None:
        """The stream of the fixed tasks' attributes (``None`` when :attr:`seed` is unset).

        Seeded from :attr:`seed` alone, not the scenario seed, so it gives the same tasks to every
        mission; its own stream name (``"fixed-tasks"``) keeps it apart from the scenario seed's
        ``"tasks"`` stream even when the two seeds are equal."""
        if self.seed is None:
            return None
        key = (zlib.crc32(b"fixed-tasks"),)
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=key))


@dataclass(frozen=True)
class VehicleConfig(Declared):
    """`[vehicle]`: speed through the water and the kinodynamic limits of section 3.3.

    Angles are given in degrees here (a scenario is written by people); :meth:`limits` gives the
    limits in SI units, radians, as the messages carry them.
    """

    speed_mps: Annotated[float, about("speed through the water", gt=0.0)] = 2.0
    z_min_m: Annotated[float, about("shallowest depth", ge=0.0)] = 0.0
    z_max_m: Annotated[float, about("deepest depth (more than `z_min_m`)", gt=0.0)] = 100.0
    u_max_mps: Annotated[float, about("surge limit", gt=0.0)] = 2.7
    v_min_mps: Annotated[float, about("sway limit to port", le=0.0)] = -0.5
    v_max_mps: Annotated[float, about("sway limit to starboard", ge=0.0)] = 0.5
    theta_max_deg: Annotated[float, about("pitch limit", gt=0.0, le=90.0)] = 20.0
    yaw_rate_max_dps: Annotated[
        float, about("yaw rate limit (the paper's psi bounds of +-17 deg)", gt=0.0)
    ] = 17.0

    def limits(self) -> VehicleLimits:
        """The limits of section 3.3 in SI units (radians), as a path problem carries them."""
        return VehicleLimits(
            z_min_m=self.z_min_m,
            z_max_m=self.z_max_m,
            u_max_mps=self.u_max_mps,
            v_min_mps=self.v_min_mps,
            v_max_mps=self.v_max_mps,
            theta_max_rad=math.radians(self.theta_max_deg),
            yaw_rate_max_rps=math.radians(self.yaw_rate_max_dps),
        )


@dataclass(frozen=True)
class MissionConfig(Declared):
    """`[mission]`: the mission logic of section 4.3 (the vehicle service).

    Before an edge the vehicle compares the path's time ``T_path`` with the route's expected time
    ``T_exp`` and re-routes when ``T_path > T_exp * (1 + reroute_tolerance)`` (at most once per
    waypoint); after an edge it re-routes when the rest of the route no longer fits the time
    left. Routes are planned for the time left less ``time_reserve`` of it.
    """

    time_budget_s: Annotated[float, about("the mission's total time", gt=0.0)] = 7200.0
    time_reserve: Annotated[
        float,
        about(
            "routes are planned for the time left less this share of it (the paper: 0): paths"
            " detour round obstacles and the known current is an estimate, so most edges take"
            " longer than their straight leg (docs/mission.md measures it)",
            ge=0.0,
            lt=1.0,
        ),
    ] = 0.05
    current_aware_times: Annotated[
        bool,
        about(
            "an edge's expected time `T_exp` is its straight leg through the known current, the"
            " slower direction (the paper, `false`: still-water `d / V`, eq. 3)"
        ),
    ] = True
    directed_times: Annotated[
        bool,
        about(
            "with `current_aware_times`: an edge's expected time is its straight leg in the direction"
            " flown, so the route planner sees that a leg with the current is quicker than against it"
            " (`false`: the slower direction both ways, a conservative undirected time)"
        ),
    ] = True
    reroute_tolerance: Annotated[
        float,
        about(
            "re-route before an edge when its path time `T_path > T_exp * (1 + this)` (the paper:"
            " 0), at most once per waypoint; 0.01 re-routes less (median 0.5 against 4 per mission"
            " over seeds 1-10) but obtains less weight (mean 29.5 against 30.3)",
            ge=0.0,
        ),
    ] = 0.0
    reroute_when_ahead: Annotated[
        bool,
        about(
            "our addition: after an edge, when the unused time is at least the expected time of the"
            " quickest task edge not done (and has grown by a tenth of it since the last route), ask"
            " for a route from here with the time gained; taken only if it collects more weight"
            " (the paper, `false`: re-route only when late)"
        ),
    ] = True
    plan_ahead_edges: Annotated[
        int,
        about(
            "while flying an edge, the paths of this many next edges of the route are planned"
            " (the paper: 1, the next one); their times are learned before the vehicle decides"
            " whether the rest of the route still fits, and each path is flown when its edge comes"
            " if no obstacle seen since blocks it",
            ge=1,
        ),
    ] = 3
    state_period_s: Annotated[float, about("mission time between two published vehicle states", gt=0.0)] = (
        10.0
    )
    sonar_period_s: Annotated[float, about("mission time between two sonar pings while flying", gt=0.0)] = (
        20.0
    )
    path_margin_m: Annotated[
        float,
        about(
            "a path is planned in the box around its two waypoints grown by this (clipped to the map)", ge=0.0
        ),
    ] = 800.0
    obstacle_margin_m: Annotated[
        float, about("planners avoid an obstacle at its radius plus its uncertainty plus this", ge=0.0)
    ] = 10.0
    planner_timeout_s: Annotated[
        float,
        about(
            "the deadline of a planner or world query (wall time), within which it is sent again"
            " while nobody answers",
            gt=0.0,
        ),
    ] = 30.0


@dataclass(frozen=True)
class RoutePlannerConfig(Declared):
    """`[route_planner]`: Differential Evolution (section 4.1): the paper's parameters, then ours.

    ``greed`` adds ``greed * (edge weight per second, scaled to [0, 1])`` to a node's key when
    the decoder chooses the next node (0: keys alone, as in the paper); ``budget_aware`` only
    offers steps from which the goal is still reachable in time; ``polish`` runs local search on
    the ``polish_top`` best final routes (``kicks`` times more after random cuts: iterated local
    search); ``lookahead`` lets the greedy bias count the best step after each step (``"auto"``:
    on dense graphs only); after ``patience`` generations without improvement the population is
    drawn wholly anew (each such epoch's best route is kept for the polish), up to ``restarts``
    times, then the search stops.
    """

    population: Annotated[int, about("routes per generation", ge=4, le=100_000)] = 100
    scale_factor: Annotated[
        tuple[Annotated[float, Meta(gt=0.0, le=2.0)], Annotated[float, Meta(gt=0.0, le=2.0)]],
        INTERVAL,
        about("F, drawn per mutation, within (0, 2]"),
    ] = (0.2, 0.8)
    crossover_rate: Annotated[float, about("CR", ge=0.0, le=1.0)] = 0.2
    generations: Annotated[
        int, about("at most this many generations in all (the paper gives no limit)", ge=1, le=100_000)
    ] = 100
    patience: Annotated[
        int, about("after this many generations without improvement: restart, or stop", ge=1, le=100_000)
    ] = 10
    restarts: Annotated[
        int,
        about(
            "restarts on stagnation: a wholly new random population (the best route of each epoch is"
            " polished)",
            ge=0,
            le=1000,
        ),
    ] = 4
    greed: Annotated[
        float,
        about(
            "the decoder adds this times the edge's scaled weight per second to a node's key (0:"
            " keys alone, as in the paper)",
            ge=0.0,
        ),
    ] = 1.0
    lookahead: Annotated[
        bool | Literal["auto"],
        about(
            "the greedy bias looks one step further: a step also counts the best step after it, and"
            ' each node\'s best step gets 1; `"auto"`: only on dense graphs (more than half of all'
            " node pairs joined, e.g. orienteering's complete graphs)"
        ),
    ] = "auto"
    budget_aware: Annotated[
        bool, about("the decoder offers only steps from which the goal can still be reached in time")
    ] = True
    polish: Annotated[bool, about("local search on the best final routes")] = True
    polish_top: Annotated[
        int, about("how many of the best distinct final routes are polished", ge=1, le=1000)
    ] = 3
    kicks: Annotated[
        int,
        about(
            "iterated local search after the polish: this many times, cut random stretches out of the"
            " best route and polish it again, kept if not worse",
            ge=0,
            le=100_000,
        ),
    ] = 60
    objective: Annotated[
        Literal["weight", "paper-cost"],
        about("`weight`: most weight within the budget (eq. 16-17); `paper-cost`: eq. 22-23"),
    ] = "weight"
    phi: Annotated[tuple[NonNegative, NonNegative], about("Phi1, Phi2 of eq. 23 (for `paper-cost`)")] = (
        1.0,
        1.0,
    )


@dataclass(frozen=True)
class PathPlannerConfig(Declared):
    """`[path_planner]`: Firefly optimisation (sections 3.1, 3.3), the paper's parameters."""

    control_points: Annotated[int, about("B-spline control points", ge=1, le=50)] = 5
    population: Annotated[int, about("fireflies", ge=2, le=10_000)] = 100
    beta0: Annotated[float, about("attraction at distance 0", ge=0.0)] = 2.0
    gamma: Annotated[float, about("light absorption", ge=0.0)] = 1.0
    damping: Annotated[
        tuple[Annotated[float, Meta(gt=0.0, le=1.0)], Annotated[float, Meta(gt=0.0, le=1.0)]],
        INTERVAL,
        about("kappa: randomness decay per iteration, within (0, 1]"),
    ] = (0.95, 0.97)
    alpha0: Annotated[float, about("initial randomness", ge=0.0)] = 0.4
    iterations: Annotated[int, about("at most this many iterations", ge=1, le=10_000)] = 100
    grid_seed_cell_m: Annotated[
        float,
        about(
            "our addition: the start swarm holds a fit of a coarse grid path of this cell size (0: off)",
            ge=0.0,
        ),
    ] = 50.0
    additions: Annotated[
        bool,
        about(
            "our additions below and grid_seed_cell_m; false: the paper's Firefly as written "
            "(the penalty cost of eq. 14 alone, its best path returned)"
        ),
    ] = True
    feasible_first: Annotated[
        bool, about("our addition: a firefly within every limit is brighter than any that breaks one")
    ] = True
    polish_iterations: Annotated[
        int,
        about(
            "our addition: L-BFGS-B iterations per penalty weight of the constrained polish (0: off)",
            ge=0,
            le=1000,
        ),
    ] = 30
    polish_control_points: Annotated[
        int, about("our addition: inner control points of the polished B-spline", ge=1, le=50)
    ] = 9
    polish_samples: Annotated[
        int, about("our addition: samples per path the polish judges", ge=8, le=2000)
    ] = 100
    grid_fallback: Annotated[
        bool,
        about("our addition: if no Firefly path keeps every limit, a polished fit of the 25 m grid path"),
    ] = True
    corridor_starts: Annotated[
        int,
        about(
            "our addition: the polish also starts from up to this many grid paths (cell "
            "grid_seed_cell_m) through different corridors between vortices and obstacles (0: only "
            "the grid seed)",
            ge=0,
            le=20,
        ),
    ] = 6
    batch_polish: Annotated[
        Literal["off", "lockstep", "numpy"],
        about(
            "our addition: polish all starts (and the straight line) in one batch: 'lockstep' runs "
            "scipy's L-BFGS-B core for every start with one batched objective call per round, "
            "'numpy' a projected L-BFGS over the batch; 'off': scipy per start, Firefly's best and "
            "the grid seed only"
        ),
    ] = "lockstep"
    polish_population: Annotated[
        int,
        about(
            "our addition: with the polish on, the swarm has this many fireflies (it only has to "
            "find the basin; 0: population)",
            ge=0,
            le=10_000,
        ),
    ] = 30
    polish_swarm_iterations: Annotated[
        int,
        about(
            "our addition: with the polish on, the swarm runs this many iterations (0: iterations)",
            ge=0,
            le=10_000,
        ),
    ] = 20
    polish_refine: Annotated[
        int,
        about(
            "our addition: this many polished paths that break a limit between the polish's "
            "samples are polished again on as many samples as they are returned with (0: off)",
            ge=0,
            le=20,
        ),
    ] = 2
    swarm_starts: Annotated[
        int,
        about(
            "our addition, with batch_polish: this many more of the final swarm's paths, each distinct "
            "from the brighter ones, are polish starts too",
            ge=0,
            le=50,
        ),
    ] = 3
    polish_evaluations: Annotated[
        int,
        about(
            "our addition: with batch_polish 'lockstep' (and the one-start polish), each start's "
            "L-BFGS-B stops after this many objective values per penalty weight, back at its last "
            "iterate (0: only polish_iterations bounds it; 90 saves ~40% of the polish's CPU for a "
            "little quality)",
            ge=0,
            le=100_000,
        ),
    ] = 0


@dataclass(frozen=True)
class FleetVehicleSpec(Declared):
    """`[[fleet.vehicles]]`: one vehicle of the fleet by name, with its own start and goal."""

    name: Annotated[str, about("its name: the key prefix auv/<name>/... (a plain name)")]
    start: Annotated[
        Annotated[int, Meta(ge=0)] | None, about("node index of its start (default: the mission's)")
    ] = None
    goal: Annotated[
        Annotated[int, Meta(ge=0)] | None, about("node index of its goal (default: the mission's)")
    ] = None


@dataclass(frozen=True)
class FleetConfig(Declared):
    """`[fleet]`: several vehicles share the mission's tasks (issue 15; the paper flies one).

    A fleet coordinator allocates the tasks over the vehicles (the team orienteering problem:
    each task done once), re-allocates when one runs late or is lost, and every vehicle keeps
    `separation_m` from the others. `vehicles` names the fleet by count (``auv1``, ``auv2``, ...)
    unless `[[fleet.vehicles]]` tables name each one.
    """

    count: Annotated[
        int, about("how many vehicles (when no `[[fleet.vehicles]]` names them)", ge=1, le=64)
    ] = 1
    vehicles: Annotated[
        tuple[FleetVehicleSpec, ...], about("the vehicles by name, each with an optional start and goal")
    ] = ()
    separation_m: Annotated[
        float, about("the least distance between two vehicles at the same time", ge=0.0)
    ] = 50.0
    lost_after_s: Annotated[
        float, about("a vehicle silent this long (wall seconds, its process gone) is lost", gt=0.0)
    ] = 10.0
    deconflict: Annotated[
        bool, about("vehicles hold at waypoints until their next path is clear of the others")
    ] = True
    timing_margin: Annotated[
        float, about("the error allowed on a path's planned times, as a fraction of them", ge=0.0, le=1.0)
    ] = 0.05
    timing_margin_s: Annotated[
        float, about("the error allowed on a path's planned times, in seconds", ge=0.0)
    ] = 30.0
    hold_reserve: Annotated[
        float,
        about(
            "a fleet's vehicle plans for the time left less this fraction more than `mission.time_reserve`: "
            "the time it may hold to keep apart",
            ge=0.0,
            lt=1.0,
        ),
    ] = 0.05

    def reserve(self, mission: MissionConfig) -> float:
        """The fraction of the time left a fleet's vehicle keeps out of its routes."""
        return min(mission.time_reserve + self.hold_reserve, 0.99)

    def names(self) -> list[str]:
        """The vehicles' names: the listed ones, else ``auv1`` ... ``auv<count>``."""
        if self.vehicles:
            return [v.name for v in self.vehicles]
        return [f"auv{i + 1}" for i in range(self.count)]


@dataclass(frozen=True)
class Scenario(Declared):
    """The top level: a scenario's name, description and seed, and its sections."""

    name: Annotated[str, about("a label for outputs")] = "paper"
    description: Annotated[str, about("free text")] = ""
    seed: Annotated[int, about("seeds every random stream of the world and the planners", ge=0)] = 1
    map: MapConfig = field(default_factory=MapConfig)
    currents: CurrentsConfig = field(default_factory=CurrentsConfig)
    obstacles: ObstaclesConfig = field(default_factory=ObstaclesConfig)
    sonar: SonarConfig = field(default_factory=SonarConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    tasks: TasksConfig = field(default_factory=TasksConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    route_planner: RoutePlannerConfig = field(default_factory=RoutePlannerConfig)
    path_planner: PathPlannerConfig = field(default_factory=PathPlannerConfig)
    fleet: FleetConfig = field(default_factory=FleetConfig)

    def rng(self, stream: str) -> np.random.Generator:
        """The generator of one named stream, seeded from :attr:`seed`.

        Each part of the world draws from its own stream (``"currents"``, ``"graph"``, ...), so
        changing how many obstacles there are does not move the waypoints.
        """
        return np.random.default_rng(
            np.random.SeedSequence(self.seed, spawn_key=(zlib.crc32(stream.encode()),))
        )


def config_table(config: Any) -> dict[str, Any]:
    """A config dataclass (flat, as ``[route_planner]``) as the TOML table that reads back to it."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}
