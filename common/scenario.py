"""Scenario files: one TOML document that describes a whole mission.

A scenario holds the map region and cell size, the currents, the obstacles and the sonar, the
waypoint graph (or the parameters that generate it), the tasks, the vehicle's limits, the time
budget, the planners' parameters and the seed. Every field has a default, and the defaults are
the paper's setting (sections 2-5), so an empty file is the paper's mission; ``scenarios/paper.toml``
spells them all out. The format is documented field by field in ``docs/scenario.md``.

Reading validates everything: an unknown field, a wrong type or a value out of range raises
:class:`auv_mission.common.validation.InputError` naming the dotted field and the value (exit code 2).
"""

from __future__ import annotations

import math
import tomllib
import zlib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from auv_mission.common.kinematics import VehicleLimits
from auv_mission.common.validation import Fields, InputError, check_vector

Interval = tuple[float, float]
Point2 = tuple[float, float]
Point3 = tuple[float, float, float]


@dataclass(frozen=True)
class MapConfig:
    """The operating box and its raster (section 2; defaults: off Port Adelaide, SA)."""

    center_lat_deg: float = -34.85
    center_lon_deg: float = 138.49
    width_m: float = 10_000.0
    height_m: float = 10_000.0
    cell_m: float = 50.0
    coast_band_m: float = 150.0
    coastline: str = "builtin"
    """``"builtin"`` (the shipped Gulf St Vincent extract) or the path of an extract file."""


@dataclass(frozen=True)
class VortexSpec:
    """One Lamb vortex of eq. 5 given explicitly."""

    center_m: Point2
    radius_m: float
    strength_m2ps: float


@dataclass(frozen=True)
class CurrentsConfig:
    """The true current (eq. 5) and the error of the vehicle's estimate of it.

    Random vortices (when ``vortices`` lists none): ``count`` centres uniform over the box grown by
    ``center_margin_m``, radii uniform in ``radius_m``, a random sense of rotation, and a strength
    chosen so that the vortex alone peaks at a speed uniform in ``peak_speed_mps``. If the sum then
    exceeds ``max_speed_mps`` anywhere on a 200 x 200 grid of the box, every strength is scaled
    down to meet it, so the current never beats the vehicle.
    """

    count: int = 12
    radius_m: Interval = (300.0, 1000.0)
    peak_speed_mps: Interval = (0.1, 0.5)
    max_speed_mps: float = 1.0
    center_margin_m: float = 1000.0
    uniform_mps: Point2 = (0.0, 0.0)
    vortices: tuple[VortexSpec, ...] = ()
    estimate_center_sigma_m: float = 50.0
    estimate_radius_sigma: float = 0.05
    estimate_strength_sigma: float = 0.1
    """Relative (radius, strength) and absolute (centre) Gaussian errors of the known field."""


@dataclass(frozen=True)
class ObstacleSpec:
    """One true obstacle, a sphere, present from ``appear_time_s`` on."""

    center_m: Point3
    radius_m: float
    appear_time_s: float = 0.0


@dataclass(frozen=True)
class ObstaclesConfig:
    """True obstacles (section 2): random near the graph's edges, or listed.

    A random obstacle sits on a random edge (uniform along it, Gaussian ``lateral_sigma_m``
    across it: the paper's ``Theta_p ~ N(0, sigma_p^2)`` between ``p^a`` and ``p^b``), at a depth
    uniform in ``depth_m``, with a radius uniform in ``radius_m``, in navigable water and at least
    ``clearance_m`` (horizontally) from every waypoint. ``sudden`` of them appear during the
    mission at times uniform in ``appear_time_s`` (the paper's sudden changes).
    """

    count: int = 6
    radius_m: Interval = (50.0, 150.0)
    depth_m: Interval = (0.0, 100.0)
    lateral_sigma_m: float = 100.0
    clearance_m: float = 50.0
    sudden: int = 2
    """How many of ``count`` appear later (when not given: 2, or ``count`` if that is less)."""
    appear_time_s: Interval = (600.0, 3600.0)
    obstacles: tuple[ObstacleSpec, ...] = ()


@dataclass(frozen=True)
class SonarConfig:
    """The sonar: contacts within ``range_m``, Gaussian noise, uncertainty growing with time.

    A track's uncertainty radius is ``sigmas * position_sigma_m`` when just seen and grows by
    ``uncertainty_growth_mps`` for every second since the obstacle was last seen.
    """

    range_m: float = 400.0
    position_sigma_m: float = 10.0
    radius_sigma_m: float = 5.0
    sigmas: float = 3.0
    uncertainty_growth_mps: float = 0.2


@dataclass(frozen=True)
class TaskSpec:
    """One task (eq. 1) on the edge ``(u, v)``."""

    edge: tuple[int, int]
    priority: float
    risk_pct: float
    duration_s: float


@dataclass(frozen=True)
class GraphConfig:
    """The waypoint graph (eq. 2, 4): generated, or listed as ``nodes`` and ``edges``.

    Generated: ``waypoints`` nodes uniform over navigable water at depths uniform in ``depth_m``;
    edges from the Delaunay triangulation that are no longer than ``max_edge_m`` and whose straight
    segment stays on navigable water; then the shortest such segments between components until the
    graph is connected (docs/world.md). ``start``/``goal`` default to a random pair at least
    ``min_start_goal_m`` apart (the farthest pair if none is).
    """

    waypoints: tuple[int, int] = (30, 50)
    depth_m: Interval = (0.0, 100.0)
    max_edge_m: float = 3000.0
    min_start_goal_m: float = 5000.0
    start: int | None = None
    goal: int | None = None
    nodes: tuple[Point3, ...] = ()
    edges: tuple[tuple[int, int], ...] = ()


WEIGHT_MODELS = ("intent", "paper")


@dataclass(frozen=True)
class TasksConfig:
    """Tasks (eq. 1) on random distinct edges, or listed, and the edge weight model (eq. 3).

    ``weight_model``: ``"paper"`` is eq. 3 as printed (``priority / risk``); ``"intent"`` (the
    default) is ``plain_edge_weight + priority * (1 - risk / 100)`` (docs/world.md explains why).
    """

    count: int = 15
    priority: Interval = (1.0, 10.0)
    risk_pct: Interval = (0.0, 100.0)
    duration_s: Interval = (20.0, 200.0)
    weight_model: str = "intent"
    plain_edge_weight: float = 1.0
    tasks: tuple[TaskSpec, ...] = ()


@dataclass(frozen=True)
class VehicleConfig:
    """Speed through the water and the kinodynamic limits of section 3.3.

    Angles are given in degrees here (a scenario is written by people); :meth:`limits` gives the
    limits in SI units, radians, as the messages carry them.
    """

    speed_mps: float = 2.0
    z_min_m: float = 0.0
    z_max_m: float = 100.0
    u_max_mps: float = 2.7
    v_min_mps: float = -0.5
    v_max_mps: float = 0.5
    theta_max_deg: float = 20.0
    yaw_rate_max_dps: float = 17.0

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
class MissionConfig:
    """The mission logic of section 4.3 (the vehicle service).

    Before an edge the vehicle compares the path's time ``T_path`` with the route's expected time
    ``T_exp`` and re-routes when ``T_path > T_exp * (1 + reroute_tolerance)`` (at most once per
    waypoint); after an edge it re-routes when the rest of the route no longer fits the time
    left. Routes are planned for the time left less ``time_reserve`` of it (the paper: 0; its
    expected times are still-water times). With ``current_aware_times`` the expected time of an
    edge is its straight leg through the known current (the slower direction) instead of the
    still-water ``d / V`` of eq. 3. ``state_period_s``/``sonar_period_s``: how often (in mission
    time) it publishes its state and pings the sonar while flying. A path is planned in the box
    around its two waypoints grown by ``path_margin_m``; obstacles are avoided at their radius
    plus uncertainty plus ``obstacle_margin_m``. Planner queries time out after
    ``planner_timeout_s`` and are retried.
    """

    time_budget_s: float = 7200.0
    time_reserve: float = 0.05
    current_aware_times: bool = True
    reroute_tolerance: float = 0.0
    state_period_s: float = 10.0
    sonar_period_s: float = 20.0
    path_margin_m: float = 800.0
    obstacle_margin_m: float = 10.0
    planner_timeout_s: float = 30.0


ROUTE_OBJECTIVES = ("weight", "paper-cost")


@dataclass(frozen=True)
class RoutePlannerConfig:
    """Differential Evolution (section 4.1): the paper's parameters, then our additions.

    ``greed`` adds ``greed * (edge weight per second, scaled to [0, 1])`` to a node's key when
    the decoder chooses the next node (0: keys alone, as in the paper); ``budget_aware`` only
    offers steps from which the goal is still reachable in time; ``polish`` runs local search on
    the ``polish_top`` best final routes; after ``patience`` generations without improvement the
    population is drawn anew but for its best, up to ``restarts`` times, then the search stops.
    The paper gives no generation limit; ``generations`` caps them all. ``objective``:
    ``"weight"`` (eq. 16-17) or ``"paper-cost"`` (eq. 22-23 with ``phi = [phi1, phi2]``).
    """

    population: int = 100
    scale_factor: Interval = (0.2, 0.8)
    crossover_rate: float = 0.2
    generations: int = 200
    patience: int = 15
    restarts: int = 3
    greed: float = 1.0
    budget_aware: bool = True
    polish: bool = True
    polish_top: int = 2
    objective: str = "weight"
    phi: Interval = (1.0, 1.0)


@dataclass(frozen=True)
class PathPlannerConfig:
    """Firefly optimisation (section 3.1, 3.3), the paper's parameters."""

    control_points: int = 5
    population: int = 100
    beta0: float = 2.0
    gamma: float = 1.0
    damping: Interval = (0.95, 0.97)
    alpha0: float = 0.4
    iterations: int = 100
    grid_seed_cell_m: float = 50.0
    """Our addition: seed the swarm with a fit of a coarse grid path of this cell (0: off)."""


@dataclass(frozen=True)
class Scenario:
    name: str = "paper"
    description: str = ""
    seed: int = 1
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

    def rng(self, stream: str) -> np.random.Generator:
        """The generator of one named stream, seeded from :attr:`seed`.

        Each part of the world draws from its own stream (``"currents"``, ``"graph"``, ...), so
        changing how many obstacles there are does not move the waypoints.
        """
        return np.random.default_rng(
            np.random.SeedSequence(self.seed, spawn_key=(zlib.crc32(stream.encode()),))
        )


def load_scenario(path: Path | str | None = None, seed: int | None = None) -> Scenario:
    """Read a scenario file (``None``: the paper's default); ``seed`` overrides the file's."""
    if path is None:
        scenario = Scenario()
    else:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise InputError("--scenario", str(path), "no such file") from exc
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError("--scenario", str(path), f"cannot be read ({exc})") from exc
        except tomllib.TOMLDecodeError as exc:
            raise InputError("--scenario", str(path), f"is not valid TOML ({exc})") from exc
        scenario = scenario_from_dict(data)
    return seeded(scenario, seed, "--seed")


def scenario_from_toml(
    text: str, seed: int | None = None, field_name: str = "body.scenario_toml"
) -> Scenario:
    """The scenario of a TOML text (empty: the paper's), with the seed overridden if given.

    What a request carries (``world.load``, ``mission.start``); errors name ``field_name``.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(field_name, str(exc).splitlines()[0], "not valid TOML") from None
    return seeded(scenario_from_dict(data), seed, "body.seed")


def seeded(scenario: Scenario, seed: int | None, field_name: str) -> Scenario:
    """``scenario`` with its seed overridden (``None``: kept); a bad seed names ``field_name``."""
    if seed is None:
        return scenario
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(field_name, seed, "must be an integer >= 0")
    return replace(scenario, seed=seed)


def config_table(config: Any) -> dict[str, Any]:
    """A config dataclass (flat, as ``[route_planner]``) as the TOML table that reads back to it."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}


def scenario_from_dict(data: object) -> Scenario:
    """A :class:`Scenario` from the parsed TOML document (validated, see module docstring)."""
    root = Fields(data)
    d = Scenario()
    scenario = Scenario(
        name=root.string("name", d.name),
        description=root.string("description", ""),
        seed=root.integer("seed", d.seed, ge=0),
        map=_map(root.table("map")),
        currents=_currents(root.table("currents")),
        obstacles=_obstacles(root.table("obstacles")),
        sonar=_sonar(root.table("sonar")),
        graph=_graph(root.table("graph")),
        tasks=_tasks(root.table("tasks")),
        vehicle=_vehicle(root.table("vehicle")),
        mission=_mission(root.table("mission")),
        route_planner=_route_planner(root.table("route_planner")),
        path_planner=_path_planner(root.table("path_planner")),
    )
    root.done()
    _check_consistency(scenario)
    return scenario


def _map(t: Fields) -> MapConfig:
    d = MapConfig()
    out = MapConfig(
        center_lat_deg=t.number("center_lat_deg", d.center_lat_deg, ge=-85.0, le=85.0),
        center_lon_deg=t.number("center_lon_deg", d.center_lon_deg, ge=-180.0, le=180.0),
        width_m=t.number("width_m", d.width_m, gt=0.0, le=200_000.0),
        height_m=t.number("height_m", d.height_m, gt=0.0, le=200_000.0),
        cell_m=t.number("cell_m", d.cell_m, gt=0.0),
        coast_band_m=t.number("coast_band_m", d.coast_band_m, ge=0.0),
        coastline=t.string("coastline", d.coastline),
    )
    cells = (out.width_m / out.cell_m) * (out.height_m / out.cell_m)
    if out.cell_m > min(out.width_m, out.height_m) / 4:
        raise InputError(t.name("cell_m"), out.cell_m, "must be at most a quarter of the box size")
    if cells > 25_000_000:
        raise InputError(t.name("cell_m"), out.cell_m, "gives over 25 million cells: too fine")
    t.done()
    return out


def _currents(t: Fields) -> CurrentsConfig:
    d = CurrentsConfig()
    vortices = []
    for v in t.tables("vortices"):
        vortices.append(
            VortexSpec(
                center_m=_point2(v.vector("center_m", 2)),
                radius_m=v.number("radius_m", gt=0.0),
                strength_m2ps=v.number("strength_m2ps"),
            )
        )
        v.done()
    out = CurrentsConfig(
        count=t.integer("count", d.count, ge=0, le=1000),
        radius_m=t.interval("radius_m", d.radius_m, gt=0.0),
        peak_speed_mps=t.interval("peak_speed_mps", d.peak_speed_mps, ge=0.0),
        max_speed_mps=t.number("max_speed_mps", d.max_speed_mps, ge=0.0),
        center_margin_m=t.number("center_margin_m", d.center_margin_m, ge=0.0),
        uniform_mps=_point2(t.vector("uniform_mps", 2, d.uniform_mps)),
        vortices=tuple(vortices),
        estimate_center_sigma_m=t.number("estimate_center_sigma_m", d.estimate_center_sigma_m, ge=0.0),
        estimate_radius_sigma=t.number("estimate_radius_sigma", d.estimate_radius_sigma, ge=0.0, lt=1.0),
        estimate_strength_sigma=t.number("estimate_strength_sigma", d.estimate_strength_sigma, ge=0.0),
    )
    t.done()
    return out


def _obstacles(t: Fields) -> ObstaclesConfig:
    d = ObstaclesConfig()
    listed = []
    for o in t.tables("obstacles"):
        listed.append(
            ObstacleSpec(
                center_m=_point3(o.vector("center_m", 3)),
                radius_m=o.number("radius_m", gt=0.0),
                appear_time_s=o.number("appear_time_s", 0.0, ge=0.0),
            )
        )
        o.done()
    count = t.integer("count", d.count, ge=0, le=1000)
    out = ObstaclesConfig(
        count=count,
        radius_m=t.interval("radius_m", d.radius_m, gt=0.0),
        depth_m=t.interval("depth_m", d.depth_m),
        lateral_sigma_m=t.number("lateral_sigma_m", d.lateral_sigma_m, ge=0.0),
        clearance_m=t.number("clearance_m", d.clearance_m, ge=0.0),
        sudden=t.integer("sudden", min(d.sudden, count), ge=0),
        appear_time_s=t.interval("appear_time_s", d.appear_time_s, ge=0.0),
        obstacles=tuple(listed),
    )
    if out.sudden > out.count:
        raise InputError(t.name("sudden"), out.sudden, f"must be <= obstacles.count ({out.count})")
    t.done()
    return out


def _sonar(t: Fields) -> SonarConfig:
    d = SonarConfig()
    out = SonarConfig(
        range_m=t.number("range_m", d.range_m, gt=0.0),
        position_sigma_m=t.number("position_sigma_m", d.position_sigma_m, ge=0.0),
        radius_sigma_m=t.number("radius_sigma_m", d.radius_sigma_m, ge=0.0),
        sigmas=t.number("sigmas", d.sigmas, ge=0.0),
        uncertainty_growth_mps=t.number("uncertainty_growth_mps", d.uncertainty_growth_mps, ge=0.0),
    )
    t.done()
    return out


def _graph(t: Fields) -> GraphConfig:
    d = GraphConfig()
    raw_waypoints = t.raw("waypoints", list(d.waypoints))
    if isinstance(raw_waypoints, int) and not isinstance(raw_waypoints, bool):
        raw_waypoints = [raw_waypoints, raw_waypoints]
    if (
        not isinstance(raw_waypoints, list)
        or len(raw_waypoints) != 2
        or not all(isinstance(n, int) and not isinstance(n, bool) for n in raw_waypoints)
        or not 2 <= raw_waypoints[0] <= raw_waypoints[1] <= 5000
    ):
        raise InputError(
            t.name("waypoints"),
            raw_waypoints,
            "must be an integer or [low, high] with 2 <= low <= high <= 5000",
        )
    nodes = tuple(_point3(_vec(t.name("nodes"), i, n, 3)) for i, n in enumerate(_list(t, "nodes")))
    edges = tuple(_edge(t.name("edges"), i, e) for i, e in enumerate(_list(t, "edges")))
    out = GraphConfig(
        waypoints=(raw_waypoints[0], raw_waypoints[1]),
        depth_m=t.interval("depth_m", d.depth_m),
        max_edge_m=t.number("max_edge_m", d.max_edge_m, gt=0.0),
        min_start_goal_m=t.number("min_start_goal_m", d.min_start_goal_m, ge=0.0),
        start=t.optional_integer("start", ge=0),
        goal=t.optional_integer("goal", ge=0),
        nodes=nodes,
        edges=edges,
    )
    if edges and not nodes:
        raise InputError(t.name("edges"), list(edges[0]), "needs graph.nodes as well")
    if nodes and not edges:
        raise InputError(t.name("nodes"), f"{len(nodes)} nodes", "needs graph.edges as well")
    for i, (u, v) in enumerate(edges):
        for end in (u, v):
            if end >= len(nodes):
                raise InputError(
                    f"{t.name('edges')}[{i}]", [u, v], f"node {end} does not exist ({len(nodes)} nodes)"
                )
        if u == v:
            raise InputError(f"{t.name('edges')}[{i}]", [u, v], "must join two different nodes")
    t.done()
    return out


def _tasks(t: Fields) -> TasksConfig:
    d = TasksConfig()
    listed = []
    for item in t.tables("tasks"):
        listed.append(
            TaskSpec(
                edge=_edge(item.name("edge"), None, item.raw("edge")),
                priority=item.number("priority", ge=1.0, le=10.0),
                risk_pct=item.number("risk_pct", gt=0.0, le=100.0),
                duration_s=item.number("duration_s", ge=0.0),
            )
        )
        item.done()
    out = TasksConfig(
        count=t.integer("count", d.count, ge=0),
        priority=t.interval("priority", d.priority, ge=1.0, le=10.0),
        risk_pct=t.interval("risk_pct", d.risk_pct, ge=0.0, le=100.0),
        duration_s=t.interval("duration_s", d.duration_s, ge=0.0),
        weight_model=t.string("weight_model", d.weight_model, choices=WEIGHT_MODELS),
        plain_edge_weight=t.number("plain_edge_weight", d.plain_edge_weight, ge=0.0),
        tasks=tuple(listed),
    )
    t.done()
    return out


def _vehicle(t: Fields) -> VehicleConfig:
    d = VehicleConfig()
    out = VehicleConfig(
        speed_mps=t.number("speed_mps", d.speed_mps, gt=0.0),
        z_min_m=t.number("z_min_m", d.z_min_m, ge=0.0),
        z_max_m=t.number("z_max_m", d.z_max_m, gt=0.0),
        u_max_mps=t.number("u_max_mps", d.u_max_mps, gt=0.0),
        v_min_mps=t.number("v_min_mps", d.v_min_mps, le=0.0),
        v_max_mps=t.number("v_max_mps", d.v_max_mps, ge=0.0),
        theta_max_deg=t.number("theta_max_deg", d.theta_max_deg, gt=0.0, le=90.0),
        yaw_rate_max_dps=t.number("yaw_rate_max_dps", d.yaw_rate_max_dps, gt=0.0),
    )
    if out.z_min_m >= out.z_max_m:
        raise InputError(t.name("z_max_m"), out.z_max_m, f"must be > z_min_m ({out.z_min_m:g})")
    t.done()
    return out


def _mission(t: Fields) -> MissionConfig:
    d = MissionConfig()
    out = MissionConfig(
        time_budget_s=t.number("time_budget_s", d.time_budget_s, gt=0.0),
        time_reserve=t.number("time_reserve", d.time_reserve, ge=0.0, lt=1.0),
        current_aware_times=t.boolean("current_aware_times", d.current_aware_times),
        reroute_tolerance=t.number("reroute_tolerance", d.reroute_tolerance, ge=0.0),
        state_period_s=t.number("state_period_s", d.state_period_s, gt=0.0),
        sonar_period_s=t.number("sonar_period_s", d.sonar_period_s, gt=0.0),
        path_margin_m=t.number("path_margin_m", d.path_margin_m, ge=0.0),
        obstacle_margin_m=t.number("obstacle_margin_m", d.obstacle_margin_m, ge=0.0),
        planner_timeout_s=t.number("planner_timeout_s", d.planner_timeout_s, gt=0.0),
    )
    t.done()
    return out


def _route_planner(t: Fields) -> RoutePlannerConfig:
    d = RoutePlannerConfig()
    out = RoutePlannerConfig(
        population=t.integer("population", d.population, ge=4),
        scale_factor=t.interval("scale_factor", d.scale_factor, gt=0.0, le=2.0),
        crossover_rate=t.number("crossover_rate", d.crossover_rate, ge=0.0, le=1.0),
        generations=t.integer("generations", d.generations, ge=1),
        patience=t.integer("patience", d.patience, ge=1),
        restarts=t.integer("restarts", d.restarts, ge=0),
        greed=t.number("greed", d.greed, ge=0.0),
        budget_aware=t.boolean("budget_aware", d.budget_aware),
        polish=t.boolean("polish", d.polish),
        polish_top=t.integer("polish_top", d.polish_top, ge=1),
        objective=t.string("objective", d.objective, choices=ROUTE_OBJECTIVES),
        phi=_point2(t.vector("phi", 2, d.phi)),
    )
    if min(out.phi) < 0.0:
        raise InputError(t.name("phi"), list(out.phi), "must be two numbers >= 0")
    t.done()
    return out


def _path_planner(t: Fields) -> PathPlannerConfig:
    d = PathPlannerConfig()
    out = PathPlannerConfig(
        control_points=t.integer("control_points", d.control_points, ge=1, le=50),
        population=t.integer("population", d.population, ge=2),
        beta0=t.number("beta0", d.beta0, ge=0.0),
        gamma=t.number("gamma", d.gamma, ge=0.0),
        damping=t.interval("damping", d.damping, gt=0.0, le=1.0),
        alpha0=t.number("alpha0", d.alpha0, ge=0.0),
        iterations=t.integer("iterations", d.iterations, ge=1),
        grid_seed_cell_m=t.number("grid_seed_cell_m", d.grid_seed_cell_m, ge=0.0),
    )
    t.done()
    return out


def _check_consistency(s: Scenario) -> None:
    """Rules that join two sections."""
    _check_depths(s)
    _check_start_goal(s)
    _check_listed_tasks(s)
    _check_in_box(s)


def _check_depths(s: Scenario) -> None:
    for label, (low, high) in (
        ("graph.depth_m", s.graph.depth_m),
        ("obstacles.depth_m", s.obstacles.depth_m),
    ):
        if low < s.vehicle.z_min_m or high > s.vehicle.z_max_m:
            raise InputError(
                label,
                [low, high],
                f"must lie within the vehicle's depth limits [{s.vehicle.z_min_m:g}, {s.vehicle.z_max_m:g}]",
            )


def _check_start_goal(s: Scenario) -> None:
    n_nodes = len(s.graph.nodes)
    for label, index in (("graph.start", s.graph.start), ("graph.goal", s.graph.goal)):
        if index is not None and n_nodes and index >= n_nodes:
            raise InputError(label, index, f"node does not exist ({n_nodes} nodes)")
        if index is not None and not n_nodes and index >= s.graph.waypoints[0]:
            raise InputError(label, index, f"must be < graph.waypoints ({s.graph.waypoints[0]})")
    if s.graph.start is not None and s.graph.start == s.graph.goal:
        raise InputError("graph.goal", s.graph.goal, "must differ from graph.start")


def _check_listed_tasks(s: Scenario) -> None:
    if s.tasks.tasks and not s.graph.edges:
        raise InputError("tasks.tasks", "listed tasks", "need a listed graph (graph.nodes and graph.edges)")
    edge_set = {frozenset(e) for e in s.graph.edges}
    seen: set[frozenset[int]] = set()
    for i, task in enumerate(s.tasks.tasks):
        key = frozenset(task.edge)
        if key not in edge_set:
            raise InputError(f"tasks.tasks[{i}].edge", list(task.edge), "is not an edge of graph.edges")
        if key in seen:
            raise InputError(f"tasks.tasks[{i}].edge", list(task.edge), "already has a task")
        seen.add(key)
    if s.tasks.risk_pct[1] <= 0.0:
        raise InputError("tasks.risk_pct", list(s.tasks.risk_pct), "must allow a risk above 0")


def _check_in_box(s: Scenario) -> None:
    for i, o in enumerate(s.obstacles.obstacles):
        if not 0.0 <= o.center_m[0] <= s.map.width_m or not 0.0 <= o.center_m[1] <= s.map.height_m:
            raise InputError(
                f"obstacles.obstacles[{i}].center_m", list(o.center_m), "must lie in the map box"
            )
    for i, node in enumerate(s.graph.nodes):
        if not (0.0 <= node[0] <= s.map.width_m and 0.0 <= node[1] <= s.map.height_m):
            raise InputError(f"graph.nodes[{i}]", list(node), "must lie in the map box")
        if not s.vehicle.z_min_m <= node[2] <= s.vehicle.z_max_m:
            raise InputError(
                f"graph.nodes[{i}]", list(node), "depth must lie within the vehicle's depth limits"
            )


def _list(t: Fields, key: str) -> list[object]:
    value = t.raw(key, [])
    if not isinstance(value, list):
        raise InputError(t.name(key), value, "must be a list")
    return value


def _vec(name: str, index: int, value: object, length: int) -> tuple[float, ...]:
    return check_vector(f"{name}[{index}]", value, length)


def _edge(name: str, index: int | None, value: object) -> tuple[int, int]:
    label = name if index is None else f"{name}[{index}]"
    if (
        not isinstance(value, list | tuple)
        or len(value) != 2
        or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in value)
    ):
        raise InputError(label, value, "must be a pair of node indices [u, v]")
    return int(value[0]), int(value[1])


def _point2(v: tuple[float, ...]) -> Point2:
    return v[0], v[1]


def _point3(v: tuple[float, ...]) -> Point3:
    return v[0], v[1], v[2]
