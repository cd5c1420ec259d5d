"""The path problem of docs/contracts.md: read, validated and held as arrays.

Start and goal waypoints, the vehicle's speed through the water, the bounds of the search box,
the current (Lamb vortices of eq. 5, optionally a uniform stream), spherical obstacles (already
grown by their uncertainty, if the caller wants them avoided with a margin) and optional land
polygons. A problem may also carry ``"cell_m"`` (the land raster's cell, default 25 m),
``"limits"`` (the vehicle limits of section 3.3 in SI units, angles in radians:
:class:`auv_mission.common.kinematics.VehicleLimits`) and
``"map"``: a raster of cells the path must keep out of (the world's land *and* uncertain coastal
band, what the vehicle's simulator treats as a collision), as ``{"origin_m": [x, y], "cell_m": c,
"blocked": [[0 or 1, ...], ...]}`` with row 0 at the south.

Size limits (docs/contracts.md, "Size limits"), checked as the problem is read, before any
work: a problem over one is refused with an :class:`InputError` naming the field, the value and
the limit. They bound what one request can cost the path planner (memory above all: the land
raster, the grid planner and the polish grow with these counts), and are set well above the
project's own problems (a leg of the paper's 10 km map: a box of at most 10 km x 10 km, 160 000
raster cells of 25 m, a map window of at most 202 x 202 cells, 12 vortices, 6-8 obstacles, 42 land
rings of 5186 vertices).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from auv_mission.common.currents import CurrentField, GriddedField, LambField
from auv_mission.common.geometry import land_mask
from auv_mission.common.kinematics import VehicleLimits
from auv_mission.common.validation import Fields, InputError, check_vector

MAX_BOX_CELLS = 1_048_576
"""At most this many land-raster cells (``cell_m`` squares, 1024 x 1024) over the bounds: the
raster, its distance transform and the cost's look-ups grow with it (a 25.6 km square at the
default 25 m; the issue's 200 km square at 25 m would be 64 million)."""
MAX_BOX_SIDE_M = 100_000.0
"""At most this wide and long a box (m): the returned path is sampled every 10 m or less, so its
length (and the reply) grows with the box."""
MAX_DEPTH_M = 11_000.0
"""``bounds.z_m`` lies within this of the surface (m, either way): the ocean's deepest (a depth
of 2^63 m once asked the path planner for a 685 PiB grid)."""
MAX_SPEED_MPS = 50.0
"""At most this fast a vehicle (m/s): far above any AUV; 1e300 made the kinematics overflow."""
MAX_OBSTACLES = 100
"""At most this many obstacles (the grid planner tests every cell and move against each)."""
MAX_VORTICES = 100
"""At most this many Lamb vortices (every sample of every candidate path sums them, eq. 5)."""
MAX_GRID_VALUES = 4_000_000
"""At most this many values in each velocity of a gridded current (times x rows x columns; 32 MB
as floats): a day of hourly fields on a 400 x 400 grid."""
MAX_LAND_POLYGONS = 1000
"""At most this many land polygons."""
MAX_LAND_VERTICES = 200_000
"""At most this many land vertices, all polygons together."""
MAX_MAP_CELLS = 1_048_576
"""At most this many cells (rows x columns) in the ``map`` raster."""
MAX_ALTERNATIVES = 100
"""A ``path.request`` asks for at most this many alternatives (it gets at most the planner's
nine next-best paths in any case)."""
MAX_FIREFLIES = 2000
"""A ``path.request``'s ``[path_planner]`` config has at most this many fireflies
(``population``, ``polish_population``): each iteration holds a few population x population
matrices (2000: 32 MB each; the config itself allows 10 000, 800 MB each)."""


@dataclass(frozen=True, eq=False)
class PathProblem:
    start_m: NDArray[np.float64]
    goal_m: NDArray[np.float64]
    speed_mps: float
    bounds_m: NDArray[np.float64]
    """``(3, 2)``: [low, high] of x, y and z."""
    currents: CurrentField
    obstacle_centers_m: NDArray[np.float64]
    obstacle_radii_m: NDArray[np.float64]
    land: tuple[NDArray[np.float64], ...] = ()
    cell_m: float = 25.0
    limits: VehicleLimits = field(default_factory=VehicleLimits)
    map_blocked: NDArray[np.bool_] | None = None
    """Optional raster ``(rows, cols)`` of blocked cells, row 0 at the south (module docstring)."""
    map_origin_m: tuple[float, float] = (0.0, 0.0)
    map_cell_m: float = 50.0
    depart_s: float = 0.0
    """When the vehicle sets off (mission time): a current that changes in time is taken at the
    time it passes each point (issue 16; a steady one does not care)."""
    seabed_m: NDArray[np.float64] | None = None
    """Optional seabed depth per cell (m, positive down; row 0 at the south) of the raster at
    ``seabed_origin_m``, ``seabed_cell_m`` wide: the path keeps ``seabed_clearance_m`` above it
    (issue 16's bathymetry; outside the raster only the depth limits hold)."""
    seabed_origin_m: tuple[float, float] = (0.0, 0.0)
    seabed_cell_m: float = 50.0
    seabed_clearance_m: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The JSON document of docs/contracts.md that :func:`path_problem_from_dict` reads back
        to this problem: what a sender puts in a ``path.request``."""
        (x0, x1), (y0, y1), (z0, z1) = (map(float, axis) for axis in self.bounds_m)
        out: dict[str, Any] = {
            "start": [float(v) for v in self.start_m],
            "goal": [float(v) for v in self.goal_m],
            "speed_mps": float(self.speed_mps),
            "bounds": {"x_m": [x0, x1], "y_m": [y0, y1], "z_m": [z0, z1]},
            "currents": self.currents.to_dict(),
            "obstacles": [
                {"center": [float(v) for v in c], "radius_m": float(r)}
                for c, r in zip(self.obstacle_centers_m, self.obstacle_radii_m, strict=True)
            ],
            "land": [np.asarray(ring, dtype=float).tolist() for ring in self.land],
            "cell_m": float(self.cell_m),
            "limits": self.limits.to_dict(),
        }
        if self.depart_s:
            out["depart_s"] = float(self.depart_s)
        if self.seabed_m is not None:
            out["seabed"] = {
                "origin_m": [float(self.seabed_origin_m[0]), float(self.seabed_origin_m[1])],
                "cell_m": float(self.seabed_cell_m),
                "depth_m": np.round(self.seabed_m, 2).tolist(),
                "clearance_m": float(self.seabed_clearance_m),
            }
        if self.map_blocked is not None:
            out["map"] = {
                "origin_m": [float(self.map_origin_m[0]), float(self.map_origin_m[1])],
                "cell_m": float(self.map_cell_m),
                "blocked": self.map_blocked.astype(int).tolist(),
            }
        return out

    def deepest_m(self, x_m: NDArray[np.float64], y_m: NDArray[np.float64]) -> NDArray[np.float64]:
        """The deepest the path may be at each point: the depth limit, or less over a seabed
        (its depth less the clearance; land cells of the seabed raster count at depth 0)."""
        deepest = np.full(np.shape(x_m), self.limits.z_max_m)
        if self.seabed_m is None:
            return deepest
        rows, cols = self.seabed_m.shape
        col = np.floor((x_m - self.seabed_origin_m[0]) / self.seabed_cell_m).astype(np.intp)
        row = np.floor((y_m - self.seabed_origin_m[1]) / self.seabed_cell_m).astype(np.intp)
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
        floor = self.seabed_m[np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)] - self.seabed_clearance_m
        return np.asarray(np.where(inside, np.minimum(deepest, floor), deepest), dtype=np.float64)

    @property
    def has_land(self) -> bool:
        return bool(self.land) or self.map_blocked is not None

    def map_blocked_at(self, x_m: NDArray[np.float64], y_m: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether each point lies in a blocked cell of :attr:`map_blocked` (outside it: not)."""
        if self.map_blocked is None:
            return np.zeros(np.shape(x_m), dtype=bool)
        rows, cols = self.map_blocked.shape
        col = np.floor((x_m - self.map_origin_m[0]) / self.map_cell_m).astype(np.intp)
        row = np.floor((y_m - self.map_origin_m[1]) / self.map_cell_m).astype(np.intp)
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
        hit = self.map_blocked[np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)]
        return np.asarray(inside & hit, dtype=bool)

    @cached_property
    def land_grid(self) -> tuple[NDArray[np.bool_], float, float]:
        """The land polygons filled on a grid over the bounds: ``(mask (rows, cols), x0, y0)``.

        A cell is also blocked if its centre or any corner lies in a blocked cell of the map
        raster (conservative: the raster may be coarser and not aligned). Filled once per problem
        (the input check, the cost and the grid planner all use it).
        """
        (x0, x1), (y0, y1) = self.bounds_m[0], self.bounds_m[1]
        cols = max(int(np.ceil((x1 - x0) / self.cell_m)), 1)
        rows = max(int(np.ceil((y1 - y0) / self.cell_m)), 1)
        xs = x0 + (np.arange(cols, dtype=np.float64) + 0.5) * self.cell_m
        ys = y0 + (np.arange(rows, dtype=np.float64) + 0.5) * self.cell_m
        mask = land_mask(list(self.land), xs, ys)
        if self.map_blocked is not None:
            gx, gy = np.meshgrid(xs, ys)
            half = 0.5 * self.cell_m
            for dx, dy in ((0.0, 0.0), (-half, -half), (half, -half), (-half, half), (half, half)):
                mask |= self.map_blocked_at(gx + dx, gy + dy)
        return mask, float(x0), float(y0)


def path_problem_from_dict(data: object) -> PathProblem:
    """Validate the JSON document of docs/contracts.md; a bad field raises :class:`InputError`."""
    root = Fields(data)
    start = np.array(root.vector("start", 3))
    goal = np.array(root.vector("goal", 3))
    speed = root.number("speed_mps", gt=0.0)
    if speed > MAX_SPEED_MPS:
        raise InputError(root.name("speed_mps"), speed, f"at most {MAX_SPEED_MPS:g} m/s")
    b = root.table("bounds")
    bounds = np.array([b.interval(k, (0.0, 0.0)) for k in ("x_m", "y_m", "z_m")])
    if not np.all(np.abs(bounds[2]) <= MAX_DEPTH_M):
        raise InputError(
            b.name("z_m"), bounds[2].tolist(), f"at most {MAX_DEPTH_M:g} m from the surface, either way"
        )
    b.done()
    for axis, (lo, hi) in zip(("x_m", "y_m"), bounds[:2], strict=True):
        if not hi > lo:
            raise InputError(f"bounds.{axis}", [lo, hi], "must be [low, high] with low < high")
    cell = root.number("cell_m", 25.0, gt=0.0)
    _check_box(bounds, cell)
    currents = _currents(root.table("currents"))
    centers, radii = [], []
    _check_count(root, "obstacles", MAX_OBSTACLES)
    for o in root.tables("obstacles"):
        centers.append(o.vector("center", 3))
        radii.append(o.number("radius_m", gt=0.0))
        o.done()
    land = []
    raw_land = root.raw("land", [])
    _check_land_size(raw_land)
    for i, ring in enumerate(raw_land):
        if not isinstance(ring, list) or len(ring) < 3:
            raise InputError(f"land[{i}]", ring, "must be a polygon of at least 3 [x, y] points")
        land.append(np.array([check_vector(f"land[{i}][{j}]", p, 2) for j, p in enumerate(ring)]))
    limits = _limits(root.table("limits"))
    blocked, origin, map_cell = _map(root)
    depart = root.number("depart_s", 0.0)
    seabed, seabed_origin, seabed_cell, clearance = _seabed(root)
    root.done()
    problem = PathProblem(
        start_m=start,
        goal_m=goal,
        speed_mps=speed,
        bounds_m=bounds,
        currents=currents,
        obstacle_centers_m=np.array(centers, dtype=float).reshape(-1, 3),
        obstacle_radii_m=np.array(radii, dtype=float),
        land=tuple(land),
        cell_m=cell,
        limits=limits,
        map_blocked=blocked,
        map_origin_m=origin,
        map_cell_m=map_cell,
        depart_s=depart,
        seabed_m=seabed,
        seabed_origin_m=seabed_origin,
        seabed_cell_m=seabed_cell,
        seabed_clearance_m=clearance,
    )
    _check_ends(problem)
    return problem


def _check_box(bounds: NDArray[np.float64], cell_m: float) -> None:
    """The box within :data:`MAX_BOX_SIDE_M` and, over ``cell_m``, :data:`MAX_BOX_CELLS`."""
    width, height = (float(hi - lo) for lo, hi in bounds[:2])
    cols = max(math.ceil(width / cell_m), 1)
    rows = max(math.ceil(height / cell_m), 1)
    if cols * rows > MAX_BOX_CELLS:
        raise InputError(
            "bounds",
            {"x_m": bounds[0].tolist(), "y_m": bounds[1].tolist(), "cell_m": cell_m},
            f"is {cols} x {rows} = {cols * rows} cells of cell_m {cell_m:g} m: at most "
            f"{MAX_BOX_CELLS} (a smaller box or a larger cell_m)",
        )
    for axis, side in (("x_m", width), ("y_m", height)):
        if side > MAX_BOX_SIDE_M:
            raise InputError(
                f"bounds.{axis}", bounds[0 if axis == "x_m" else 1].tolist(),
                f"spans {side:g} m: at most {MAX_BOX_SIDE_M:g} m",
            )  # fmt: skip


def _check_count(t: Fields, key: str, limit: int) -> None:
    """The list ``key`` of ``t`` (if it is one) holds at most ``limit`` items."""
    value = t.raw(key, [])
    if isinstance(value, list) and len(value) > limit:
        raise InputError(t.name(key), f"{len(value)} items", f"at most {limit} are allowed")


def _check_land_size(raw: object) -> None:
    """At most :data:`MAX_LAND_POLYGONS` polygons of :data:`MAX_LAND_VERTICES` vertices in all."""
    if not isinstance(raw, list):
        raise InputError("land", raw, "must be a list of polygons")
    if len(raw) > MAX_LAND_POLYGONS:
        raise InputError("land", f"{len(raw)} polygons", f"at most {MAX_LAND_POLYGONS} are allowed")
    vertices = sum(len(ring) for ring in raw if isinstance(ring, list))
    if vertices > MAX_LAND_VERTICES:
        raise InputError("land", f"{vertices} vertices", f"at most {MAX_LAND_VERTICES} in all are allowed")


def _limits(t: Fields) -> VehicleLimits:
    """The optional ``limits`` object (SI units, radians); each field defaults to the paper's."""
    d = VehicleLimits()
    out = VehicleLimits(
        z_min_m=t.number("z_min_m", d.z_min_m, ge=0.0),
        z_max_m=t.number("z_max_m", d.z_max_m, gt=0.0),
        u_max_mps=t.number("u_max_mps", d.u_max_mps, gt=0.0),
        v_min_mps=t.number("v_min_mps", d.v_min_mps, le=0.0),
        v_max_mps=t.number("v_max_mps", d.v_max_mps, ge=0.0),
        theta_max_rad=t.number("theta_max_rad", d.theta_max_rad, gt=0.0, le=math.pi / 2),
        yaw_rate_max_rps=t.number("yaw_rate_max_rps", d.yaw_rate_max_rps, gt=0.0),
    )
    if out.z_min_m >= out.z_max_m:
        raise InputError(t.name("z_max_m"), out.z_max_m, f"must be > z_min_m ({out.z_min_m:g})")
    t.done()
    return out


def _map(root: Fields) -> tuple[NDArray[np.bool_] | None, tuple[float, float], float]:
    """The optional ``map`` raster (module docstring)."""
    if root.raw("map", None) is None:
        return None, (0.0, 0.0), 50.0
    t = root.table("map")
    origin = t.vector("origin_m", 2)
    cell = t.number("cell_m", gt=0.0)
    raw = t.raw("blocked")
    t.done()
    if not (isinstance(raw, list) and raw and all(isinstance(r, list) and r for r in raw)):
        raise InputError("map.blocked", raw, "must be a non-empty list of rows of 0/1")
    width = len(raw[0])
    if len(raw) * width > MAX_MAP_CELLS:
        raise InputError(
            "map.blocked",
            f"{len(raw)} x {width} cells",
            f"at most {MAX_MAP_CELLS} cells are allowed",
        )
    for i, r in enumerate(raw):
        if len(r) != width:
            raise InputError(f"map.blocked[{i}]", len(r), f"has a different length than row 0 ({width})")
        if not all(v in (0, 1) and not isinstance(v, float) for v in r):
            raise InputError(f"map.blocked[{i}]", r[:8], "must hold only 0 and 1 (or false/true)")
    return np.array(raw, dtype=bool), (origin[0], origin[1]), cell


def _seabed(root: Fields) -> tuple[NDArray[np.float64] | None, tuple[float, float], float, float]:
    """The optional ``seabed`` raster: ``origin_m``, ``cell_m``, ``depth_m`` (rows of depths, m,
    positive down, row 0 at the south) and ``clearance_m``."""
    if root.raw("seabed", None) is None:
        return None, (0.0, 0.0), 50.0, 0.0
    t = root.table("seabed")
    origin = t.vector("origin_m", 2)
    cell = t.number("cell_m", gt=0.0)
    clearance = t.number("clearance_m", 0.0, ge=0.0)
    raw = t.raw("depth_m")
    t.done()
    try:
        depth = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise InputError("seabed.depth_m", raw, "must be rows of numbers") from None
    if depth.ndim != 2 or not depth.size:
        raise InputError("seabed.depth_m", list(depth.shape), "must be a non-empty list of rows of numbers")
    if depth.size > MAX_MAP_CELLS:
        raise InputError("seabed.depth_m", depth.size, f"at most {MAX_MAP_CELLS} cells are allowed")
    if not np.all(np.isfinite(depth)):
        raise InputError("seabed.depth_m", "a value", "must be finite (land: a depth of 0)")
    return depth, (origin[0], origin[1]), cell, clearance


def currents_from_dict(data: object, name: str = "currents") -> CurrentField:
    """The ``currents`` object of docs/contracts.md's path problem, validated: Lamb vortices
    (eq. 5) or a ``grid`` (an ocean model's field, :class:`GriddedField`)."""
    return _currents(Fields(data, name))


def _currents(t: Fields) -> CurrentField:
    if t.raw("grid", None) is not None:
        grid = _grid(t.table("grid"))
        t.done()
        return grid
    centers, radii, strengths = [], [], []
    _check_count(t, "lamb_vortices", MAX_VORTICES)
    for v in t.tables("lamb_vortices"):
        centers.append(v.vector("center", 2))
        radii.append(v.number("radius_m", gt=0.0))
        strengths.append(v.number("strength"))
        v.done()
    uniform = t.vector("uniform_mps", 2, (0.0, 0.0))
    t.done()
    return LambField(
        np.array(centers, dtype=float).reshape(-1, 2),
        np.array(radii, dtype=float),
        np.array(strengths, dtype=float),
        (uniform[0], uniform[1]),
    )


def _grid(t: Fields) -> GriddedField:
    """``currents.grid``: axes ``x_m``, ``y_m``, ``times_s`` and velocities ``(times, y, x)``."""
    arrays = {}
    for key, dims in (("x_m", 1), ("y_m", 1), ("times_s", 1), ("u_mps", 3), ("v_mps", 3)):
        raw = t.raw(key)
        try:
            value = np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            raise InputError(t.name(key), raw, "must be an array of numbers") from None
        if value.ndim != dims:
            raise InputError(t.name(key), list(value.shape), f"must have {dims} dimension(s)")
        if value.size > MAX_GRID_VALUES:
            raise InputError(t.name(key), value.size, f"at most {MAX_GRID_VALUES} values are allowed")
        arrays[key] = value
    t.done()
    try:
        return GriddedField(**arrays)
    except ValueError as exc:
        raise InputError(t.name("u_mps"), list(arrays["u_mps"].shape), str(exc)) from None


def _check_ends(p: PathProblem) -> None:
    """Start and goal must be inside the bounds, off land and outside every obstacle."""
    mask, x0, y0 = p.land_grid if p.land else (None, 0.0, 0.0)
    for name, point in (("start", p.start_m), ("goal", p.goal_m)):
        if p.map_blocked_at(point[:1], point[1:2])[0]:
            raise InputError(name, point.tolist(), "is in a blocked cell of the map")
    for name, point in (("start", p.start_m), ("goal", p.goal_m)):
        lo, hi = p.bounds_m[:, 0], p.bounds_m[:, 1]
        if np.any(point < lo) or np.any(point > hi):
            raise InputError(name, point.tolist(), "must lie within the bounds")
        inside = np.linalg.norm(p.obstacle_centers_m - point, axis=1) < p.obstacle_radii_m
        if inside.any():
            raise InputError(name, point.tolist(), f"is inside obstacles[{int(np.flatnonzero(inside)[0])}]")
        if mask is not None:
            col = min(int((point[0] - x0) // p.cell_m), mask.shape[1] - 1)
            row = min(int((point[1] - y0) // p.cell_m), mask.shape[0] - 1)
            if mask[row, col]:
                raise InputError(name, point.tolist(), "is on land")
