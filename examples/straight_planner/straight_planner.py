"""A straight-leg path planner for the auv-mission bus, written from the wire contract alone.

It answers the path planner's queries (``auv/*/path_planner/plan``) the way a MOOS-IvP waypoint
behaviour flies a leg: the vehicle follows the straight track line from the start to the goal,
whatever the current, the obstacles or the land. It plans nothing; it is the yardstick that shows
what current-aware path planning buys, and a proof that any process speaking the contract can
stand in for the project's planner. It imports nothing from auv-mission: only the standard
library, ``zenoh`` and ``msgpack`` (no numpy).

The contract it follows (docs/contracts.md, "A replacement service", and the project's code it
describes: ``common/bus.py``, ``common/messages.py``, ``common/path_problem.py``):

- Bus: a Zenoh client session (multicast scouting off, ``scouting/delay`` 0, shared memory off,
  patient connect) to the endpoints of ``--connect`` (default ``$AUV_ZENOH_CONNECT`` or
  ``tcp/127.0.0.1:7447``). A queryable on ``auv/*/path_planner/plan``; each request payload is
  published again on ``<key>/request`` and each reply on ``<key>/reply`` (``<key>`` the concrete
  key queried, congestion control BLOCK) so the recorder sees every query; a liveliness token
  ``auv/@alive/path_planner/straight-<pid>`` says the service is up.
- Messages: msgpack maps ``{"type", "version", "time_s", "id", "body"}``; arrays travel as
  ``{"__ndarray__": [dtype code, shape, little-endian bytes]}``. A ``path.request`` carries
  ``body.problem``, the path problem, read by its rules (unknown fields are errors at every
  level; the start and the goal inside the bounds, off land, out of blocked map cells and
  obstacles). It is at version 2, whose ``limits`` carry angles in radians (``theta_max_rad``,
  ``yaw_rate_max_rps``); any other version is refused. ``planner``, ``seed``, ``config`` and
  ``alternatives`` are checked for their kind and otherwise ignored: whatever planner is named,
  the answer is the straight leg. The ``path.reply`` (version 2) carries the request's ``id``
  and ``time_s`` and ``points`` ((N, 3) ``f8``, at most 10 m apart, start and goal exact),
  ``time_s`` through the current, ``length_m``, ``violation`` (eq. 14: the weighted sum of
  ``violations``), the eight ``violations`` terms, ``safe``, ``feasible`` (every term zero),
  ``binding`` (per broken term: the limit, the worst place, the value there, the bound, broken),
  ``cpu_s``, ``reason`` and ``alternatives`` (always empty). A request that cannot be used
  gets an ``error`` reply ``{"error", "field", "value"}`` naming the field (``body.problem.start``, ...).
- Physics: the current of eq. 5 (Lamb vortices, plus an optional uniform stream) at each piece's
  midpoint; the ground speed along a straight piece ``s = c.T + sqrt((c.T)^2 - |c|^2 + V^2)``; a
  piece with no positive ``s`` is infeasible and priced at a tenth of the water speed, as the
  project's cost prices it.

The pure parts (:func:`read_request`, :func:`read_problem`, :func:`straight_leg`,
:func:`current_at`, :func:`fly_pieces`, :func:`travel_time_s`, :func:`judge`, :func:`plan`,
:func:`encode_reply`, :func:`answer`) need no bus; :class:`StraightPlannerNode` binds them to a
Zenoh session and :func:`main` is the program.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import signal
import struct
import sys
import threading
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import msgpack
import zenoh

# -- the contract's constants -------------------------------------------------------------------
PLAN_KEY = "auv/*/path_planner/plan"
SERVICE = "path_planner"
ALIVE_PREFIX = "auv/@alive"
DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
REQUEST_TYPE = "path.request"
REPLY_TYPE = "path.reply"
ERROR_TYPE = "error"
VERSIONS = {REQUEST_TYPE: 2, REPLY_TYPE: 2, ERROR_TYPE: 1}
"""The message versions (``common/messages.py`` TYPES; ``path.request`` 2 carries the ``limits``
angles in radians, version 1 carried degrees and is refused, as the project refuses it)."""
MAX_SPACING_M = 10.0
"""The reply's points are at most this far apart."""
MAX_LEG_M = 1_000_000.0
"""A longer leg is refused (an error reply naming the goal): its samples would not fit a reply."""
MAX_WORK = 50_000_000
"""Samples times (obstacles + vortices) above this is refused: an answer must not hang the service."""
ARRAY_TAG = "__ndarray__"
SLOW_FACTOR = 0.1
"""A piece the current makes impossible costs its length at this fraction of the water speed."""
TINY_R2 = 1e-200
"""Squared distances below this (m^2) are taken as this: eq. 5 stays finite at a vortex centre."""

TERMS = ("depth", "surge", "sway", "pitch", "yaw_rate", "current", "land", "obstacle")
"""The violation terms of the project's path cost (eq. 14), each a mean over samples or pieces."""
WEIGHTS = (1e3, 1e4, 1e4, 1e4, 1e5, 1e6, 1e6, 1e6)
"""The project's weights Q of eq. 14 (seconds per unit of violation): ``violation`` is their sum."""
SAFETY_TERMS = ("depth", "current", "land", "obstacle")
"""A path is safe when these terms are all zero (the others are limits the vehicle may stretch)."""

# dtype code -> struct format of one item (numeric and boolean arrays only, as the project)
_STRUCT = {
    "b1": "?",
    "i1": "b",
    "i2": "h",
    "i4": "i",
    "i8": "q",
    "u1": "B",
    "u2": "H",
    "u4": "I",
    "u8": "Q",
    "f4": "f",
    "f8": "d",
}
MAX_ARRAY_BYTES = 256 * 2**20

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


class FieldError(ValueError):
    """A request that cannot be used: ``field`` is the dotted path, ``value`` what was given."""

    def __init__(self, field_name: str, value: object, problem: str) -> None:
        shown = repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        super().__init__(f"{field_name} = {shown}: {problem}")
        self.field = field_name
        self.value = value
        self.problem = problem


# -- the envelope ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Request:
    """A decoded ``path.request``: its ``id``, ``time_s`` and body (a map, not yet validated)."""

    id: str
    time_s: float | None
    body: dict[str, Any]


def _array_from_tag(tagged: object) -> object:
    """An ``__ndarray__`` value as nested lists (``[dtype, shape, bytes]``, little-endian)."""
    if not (isinstance(tagged, list) and len(tagged) == 3):
        raise FieldError(ARRAY_TAG, tagged, "an array is [dtype, shape, bytes]")
    code, shape, data = tagged
    if code not in _STRUCT:
        raise FieldError(f"{ARRAY_TAG}.dtype", code, f"must be one of {sorted(_STRUCT)}")
    if not (isinstance(shape, list) and all(type(n) is int and n >= 0 for n in shape)):
        raise FieldError(f"{ARRAY_TAG}.shape", shape, "must be a list of sizes >= 0")
    count = math.prod(shape)
    size = struct.calcsize("<" + _STRUCT[code])
    if not isinstance(data, bytes) or len(data) != count * size or len(data) > MAX_ARRAY_BYTES:
        got = len(data) if isinstance(data, bytes) else type(data).__name__
        raise FieldError(f"{ARRAY_TAG}.data", got, f"must be {count * size} bytes for {code}{shape}")
    flat = list(struct.unpack(f"<{count}{_STRUCT[code]}", data))
    return flat[0] if not shape else _nested(flat, shape)


def _nested(flat: list[Any], shape: Sequence[int]) -> list[Any]:
    """The row-major ``flat`` items as nested lists of ``shape``."""
    if len(shape) == 1:
        return flat
    step = math.prod(shape[1:])
    return [_nested(flat[i * step : (i + 1) * step], shape[1:]) for i in range(shape[0])]


def _hook(obj: dict[Any, Any]) -> object:
    if len(obj) == 1 and ARRAY_TAG in obj:
        return _array_from_tag(obj[ARRAY_TAG])
    return obj


def read_request(payload: bytes) -> Request:
    """The envelope of a ``path.request`` payload, checked; raises :class:`FieldError`."""
    try:
        data = msgpack.unpackb(payload, object_hook=_hook, raw=False, strict_map_key=False)
    except FieldError:
        raise
    except Exception as exc:  # msgpack raises several unrelated types on garbage
        raise FieldError("payload", payload[:16], f"not a msgpack message ({exc})") from None
    if not isinstance(data, dict):
        raise FieldError("payload", data, "a message is a map with type, version and body")
    kind = data.get("type")
    if kind != REQUEST_TYPE:
        raise FieldError("type", kind, f"expected {REQUEST_TYPE}")
    version = data.get("version")
    if type(version) is not int or version != VERSIONS[REQUEST_TYPE]:
        raise FieldError("version", version, f"{REQUEST_TYPE} is at version {VERSIONS[REQUEST_TYPE]}")
    time_s = data.get("time_s")
    if time_s is not None and not _is_finite_number(time_s):
        raise FieldError("time_s", time_s, "must be a finite number or nil")
    ident = data.get("id", "")
    if not isinstance(ident, str):
        raise FieldError("id", ident, "must be a string")
    body = data.get("body")
    if not isinstance(body, dict):
        raise FieldError("body", body, "must be a map")
    return Request(ident, None if time_s is None else float(time_s), body)


BODY_KINDS: dict[str, tuple[type, str]] = {
    "problem": (dict, "map"),
    "planner": (str, "str"),
    "seed": (int, "int"),
    "config": (dict, "map"),
    "alternatives": (int, "int"),
}
"""The ``path.request`` body fields and their kinds (``problem`` required, the others optional,
nil meaning missing); other body fields are ignored."""


def check_body(body: Mapping[str, Any]) -> None:
    """Every body field of its kind, ``seed`` and ``alternatives`` >= 0 (docs/contracts.md)."""
    if body.get("problem") is None:
        raise FieldError("body.problem", None, f"missing (map required by {REQUEST_TYPE})")
    for name, (kind, kind_name) in BODY_KINDS.items():
        value = body.get(name)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, kind):
            raise FieldError(f"body.{name}", value, f"must be a {kind_name}")
        if isinstance(value, int) and value < 0:
            raise FieldError(f"body.{name}", value, "must be an integer >= 0")


# -- the path problem -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Vortex:
    """A Lamb vortex of eq. 5: centre (m), radius (m), strength (circulation, m^2/s)."""

    center_m: Vec2
    radius_m: float
    strength_m2ps: float


@dataclass(frozen=True)
class Currents:
    vortices: tuple[Vortex, ...] = ()
    uniform_mps: Vec2 = (0.0, 0.0)


@dataclass(frozen=True)
class Obstacle:
    center_m: Vec3
    radius_m: float


@dataclass(frozen=True)
class BlockedMap:
    """The ``map`` raster: ``blocked[row][col]``, row 0 at the south, cells ``cell_m`` wide."""

    origin_m: Vec2
    cell_m: float
    blocked: tuple[tuple[bool, ...], ...]

    def blocked_at(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` lies in a blocked cell (outside the raster: not)."""
        col = math.floor((x - self.origin_m[0]) / self.cell_m)
        row = math.floor((y - self.origin_m[1]) / self.cell_m)
        if 0 <= row < len(self.blocked) and 0 <= col < len(self.blocked[row]):
            return self.blocked[row][col]
        return False


@dataclass(frozen=True)
class Seabed:
    """The ``seabed`` raster: depths (m, positive down) ``depth_m[row][col]``, row 0 at the south,
    cells ``cell_m`` wide; a path keeps ``clearance_m`` above it (outside the raster: no bound)."""

    origin_m: Vec2
    cell_m: float
    depth_m: tuple[tuple[float, ...], ...]
    clearance_m: float

    def deepest_m(self, x: float, y: float, z_max_m: float) -> float:
        """The deepest a point at ``(x, y)`` may be: ``z_max_m``, or less over the seabed."""
        col = math.floor((x - self.origin_m[0]) / self.cell_m)
        row = math.floor((y - self.origin_m[1]) / self.cell_m)
        if 0 <= row < len(self.depth_m) and 0 <= col < len(self.depth_m[row]):
            return min(z_max_m, self.depth_m[row][col] - self.clearance_m)
        return z_max_m


@dataclass(frozen=True)
class Limits:
    """The vehicle limits of section 3.3 in SI units (defaults: the paper's)."""

    z_min_m: float = 0.0
    z_max_m: float = 100.0
    u_max_mps: float = 2.7
    v_min_mps: float = -0.5
    v_max_mps: float = 0.5
    theta_max_rad: float = math.radians(20.0)
    yaw_rate_max_rps: float = math.radians(17.0)


Interval = tuple[float, float]


@dataclass(frozen=True)
class Problem:
    """A path problem (docs/contracts.md); ``cell_m``, the land raster's cell, is read but unused:
    this planner tests the land polygons exactly."""

    start_m: Vec3
    goal_m: Vec3
    speed_mps: float
    bounds_m: tuple[Interval, Interval, Interval]
    """``[low, high]`` of x, y and z."""
    currents: Currents = field(default_factory=Currents)
    obstacles: tuple[Obstacle, ...] = ()
    land: tuple[tuple[Vec2, ...], ...] = ()
    cell_m: float = 25.0
    limits: Limits = field(default_factory=Limits)
    map: BlockedMap | None = None
    seabed: Seabed | None = None
    depart_s: float = 0.0
    """When the vehicle sets off: this planner's current (Lamb vortices) is steady, so it does not
    matter here (a gridded current that changes in time is refused: :func:`_currents`)."""

    def deepest_m(self, x: float, y: float) -> float:
        return (
            self.limits.z_max_m if self.seabed is None else self.seabed.deepest_m(x, y, self.limits.z_max_m)
        )


def _is_finite_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _number(
    name: str,
    value: object,
    *,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
) -> float:
    """A finite number (not a bool) within the bounds given."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise FieldError(name, value, "must be a number")
    if not math.isfinite(value):
        raise FieldError(name, value, "must be finite")
    if gt is not None and not value > gt:
        raise FieldError(name, value, f"must be > {gt:g}")
    if ge is not None and not value >= ge:
        raise FieldError(name, value, f"must be >= {ge:g}")
    if le is not None and not value <= le:
        raise FieldError(name, value, f"must be <= {le:g}")
    return float(value)


def _vector(name: str, value: object, length: int) -> tuple[float, ...]:
    if not isinstance(value, list | tuple) or len(value) != length:
        raise FieldError(name, value, f"must be a list of {length} numbers")
    return tuple(_number(f"{name}[{i}]", v) for i, v in enumerate(value))


def _vec2(name: str, value: object) -> Vec2:
    x, y = _vector(name, value, 2)
    return x, y


def _vec3(name: str, value: object) -> Vec3:
    x, y, z = _vector(name, value, 3)
    return x, y, z


_MISSING = object()


class Table:
    """One map of the problem, read field by field; a field never read is an error (:meth:`done`).

    ``name`` is its dotted path in the request (``body.problem.bounds``), so every error names the
    field as the project's planner does.
    """

    def __init__(self, name: str, value: object) -> None:
        if not isinstance(value, Mapping):
            raise FieldError(name, value, "must be a map")
        self.name = name
        self.table: Mapping[Any, Any] = value
        self.seen: set[str] = set()

    def path(self, key: str) -> str:
        return f"{self.name}.{key}"

    def raw(self, key: str, default: object = _MISSING) -> Any:
        """The value as given; missing (or nil): ``default``, an error without one."""
        self.seen.add(key)
        value = self.table.get(key)
        if value is None:
            if default is _MISSING:
                raise FieldError(self.path(key), None, "is required")
            return default
        return value

    def number(self, key: str, default: float | None = None, **bounds: float) -> float:
        return _number(self.path(key), self.raw(key, _MISSING if default is None else default), **bounds)

    def vec2(self, key: str, default: Vec2 | None = None) -> Vec2:
        return _vec2(self.path(key), self.raw(key, _MISSING if default is None else list(default)))

    def vec3(self, key: str) -> Vec3:
        return _vec3(self.path(key), self.raw(key))

    def table_of(self, key: str) -> Table:
        """A nested map (missing: empty)."""
        return Table(self.path(key), self.raw(key, {}))

    def tables(self, key: str) -> list[Table]:
        """A list of nested maps (missing: none)."""
        value = self.raw(key, [])
        if not isinstance(value, list):
            raise FieldError(self.path(key), value, "must be a list of maps")
        return [Table(f"{self.path(key)}[{i}]", item) for i, item in enumerate(value)]

    def interval(self, key: str, *, strict: bool) -> Interval:
        """``[low, high]`` (a number means ``[x, x]``; missing ``[0, 0]``), low < high if ``strict``."""
        value = self.raw(key, [0.0, 0.0])
        if isinstance(value, int | float) and not isinstance(value, bool):
            value = [value, value]
        low, high = _vec2(self.path(key), value)
        if (low >= high) if strict else (low > high):
            relation = "<" if strict else "<="
            raise FieldError(self.path(key), [low, high], f"must be [low, high] with low {relation} high")
        return low, high

    def done(self) -> None:
        """Every field given was read: an unknown one is an error naming it."""
        unknown = sorted(str(k) for k in self.table if str(k) not in self.seen)
        if unknown:
            key = unknown[0]
            raise FieldError(self.path(key), self.table.get(key), "is not a known field")


def _currents(t: Table) -> Currents:
    if t.raw("grid", None) is not None:
        raise FieldError(t.path("grid"), "a gridded current", "this planner knows Lamb vortices only")
    vortices = []
    for v in t.tables("lamb_vortices"):
        vortices.append(Vortex(v.vec2("center"), v.number("radius_m", gt=0.0), v.number("strength")))
        v.done()
    uniform = t.vec2("uniform_mps", (0.0, 0.0))
    t.done()
    return Currents(tuple(vortices), uniform)


def _land(t: Table) -> tuple[tuple[Vec2, ...], ...]:
    value = t.raw("land", [])
    name = t.path("land")
    if not isinstance(value, list):
        raise FieldError(name, value, "must be a list of polygons")
    rings = []
    for i, ring in enumerate(value):
        if not isinstance(ring, list) or len(ring) < 3:
            raise FieldError(f"{name}[{i}]", ring, "must be a polygon of at least 3 [x, y] points")
        rings.append(tuple(_vec2(f"{name}[{i}][{j}]", p) for j, p in enumerate(ring)))
    return tuple(rings)


def _raster(t: Table, name: str) -> tuple[Table, tuple[float, float], float] | None:
    """The optional raster map ``name`` (``map``, ``seabed``): its table, ``origin_m`` and ``cell_m``."""
    if t.raw(name, None) is None:
        return None
    r = t.table_of(name)
    return r, r.vec2("origin_m"), r.number("cell_m", gt=0.0)


def _rows(path: str, raw: object, what: str) -> list[list[object]]:
    """``raw`` as a non-empty list of non-empty rows, or a :class:`FieldError` naming ``path``."""
    if not (isinstance(raw, list) and raw and all(isinstance(r, list) and r for r in raw)):
        raise FieldError(path, raw, f"must be a non-empty list of rows of {what}")
    return raw


def _blocked_map(t: Table) -> BlockedMap | None:
    found = _raster(t, "map")
    if found is None:
        return None
    m, origin, cell = found
    raw = m.raw("blocked")
    m.done()
    rows = []
    for i, r in enumerate(_rows(m.path("blocked"), raw, "0/1")):
        if len(r) != len(raw[0]):
            raise FieldError(
                f"{m.path('blocked')}[{i}]", len(r), f"has a different length than row 0 ({len(raw[0])})"
            )
        if not all(type(v) in (int, bool) and v in (0, 1) for v in r):
            raise FieldError(f"{m.path('blocked')}[{i}]", r[:8], "must hold only 0 and 1 (or false/true)")
        rows.append(tuple(bool(v) for v in r))
    return BlockedMap(origin, cell, tuple(rows))


def _seabed(t: Table) -> Seabed | None:
    found = _raster(t, "seabed")
    if found is None:
        return None
    b, origin, cell = found
    clearance = b.number("clearance_m", 0.0, ge=0.0)
    raw = b.raw("depth_m")
    b.done()
    rows = tuple(
        tuple(_number(f"{b.path('depth_m')}[{i}][{j}]", v) for j, v in enumerate(r))
        for i, r in enumerate(_rows(b.path("depth_m"), raw, "depths"))
    )
    return Seabed(origin, cell, rows, clearance)


def _limits(t: Table) -> Limits:
    """The optional ``limits`` map, SI units and radians; every field defaults to the paper's."""
    d = Limits()
    out = Limits(
        z_min_m=t.number("z_min_m", d.z_min_m, ge=0.0),
        z_max_m=t.number("z_max_m", d.z_max_m, gt=0.0),
        u_max_mps=t.number("u_max_mps", d.u_max_mps, gt=0.0),
        v_min_mps=t.number("v_min_mps", d.v_min_mps, le=0.0),
        v_max_mps=t.number("v_max_mps", d.v_max_mps, ge=0.0),
        theta_max_rad=t.number("theta_max_rad", d.theta_max_rad, gt=0.0, le=math.pi / 2),
        yaw_rate_max_rps=t.number("yaw_rate_max_rps", d.yaw_rate_max_rps, gt=0.0),
    )
    if out.z_min_m >= out.z_max_m:
        raise FieldError(t.path("z_max_m"), out.z_max_m, f"must be > z_min_m ({out.z_min_m:g})")
    t.done()
    return out


def read_problem(data: object, name: str = "body.problem") -> Problem:
    """The path problem of a ``path.request``, by docs/contracts.md's rules.

    Raises :class:`FieldError` naming the field under ``name``: a missing or bad field, a field
    that is not in the contract (at any level), a start or goal outside the bounds, in a blocked
    map cell, strictly inside an obstacle or on land, or a problem too large to answer quickly.
    """
    root = Table(name, data)
    start = root.vec3("start")
    goal = root.vec3("goal")
    speed = root.number("speed_mps", gt=0.0)
    b = root.table_of("bounds")
    bounds = (b.interval("x_m", strict=True), b.interval("y_m", strict=True), b.interval("z_m", strict=False))
    b.done()
    currents = _currents(root.table_of("currents"))
    obstacles = []
    for o in root.tables("obstacles"):
        obstacles.append(Obstacle(o.vec3("center"), o.number("radius_m", gt=0.0)))
        o.done()
    land = _land(root)
    cell = root.number("cell_m", 25.0, gt=0.0)
    limits = _limits(root.table_of("limits"))
    blocked = _blocked_map(root)
    seabed = _seabed(root)
    depart = root.number("depart_s", 0.0)
    root.done()
    problem = Problem(
        start, goal, speed, bounds, currents, tuple(obstacles), land, cell, limits, blocked, seabed, depart
    )
    _check_ends(problem, name)
    _check_size(name, start, goal, len(obstacles) + len(currents.vortices))
    return problem


def _check_ends(p: Problem, name: str) -> None:
    """The start and the goal inside the bounds (all three axes), out of blocked map cells, not
    strictly inside an obstacle, not on land (here: inside a land polygon, exactly)."""
    for end, point in (("start", p.start_m), ("goal", p.goal_m)):
        field_name, shown = f"{name}.{end}", list(point)
        if p.map is not None and p.map.blocked_at(point[0], point[1]):
            raise FieldError(field_name, shown, "is in a blocked cell of the map")
        if any(not lo <= x <= hi for x, (lo, hi) in zip(point, p.bounds_m, strict=True)):
            raise FieldError(field_name, shown, "must lie within the bounds")
        for k, o in enumerate(p.obstacles):
            if _norm(_sub(point, o.center_m)) < o.radius_m:
                raise FieldError(field_name, shown, f"is inside obstacles[{k}]")
        if any(in_polygon(point[0], point[1], ring) for ring in p.land):
            raise FieldError(field_name, shown, "is on land")


def _check_size(name: str, start: Vec3, goal: Vec3, things: int) -> None:
    """Refuse a leg that would take too long to answer (:data:`MAX_LEG_M`, :data:`MAX_WORK`)."""
    length = _norm(_sub(goal, start))
    if length > MAX_LEG_M:
        raise FieldError(f"{name}.goal", list(goal), f"is {length:.6g} m from the start (> {MAX_LEG_M:g})")
    samples = math.ceil(length / MAX_SPACING_M) + 1
    if samples * things > MAX_WORK:
        raise FieldError(name, f"{samples} samples x {things} obstacles and vortices", "too large a problem")


# -- the leg and the current ------------------------------------------------------------------------
def _sub(a: Sequence[float], b: Sequence[float]) -> Vec3:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _norm(v: Sequence[float]) -> float:
    return math.sqrt(sum(x * x for x in v))


def straight_leg(start_m: Vec3, goal_m: Vec3, max_spacing_m: float = MAX_SPACING_M) -> list[Vec3]:
    """The straight track line sampled evenly at most ``max_spacing_m`` apart, ends exact.

    ``N = ceil(length / max_spacing) + 1`` points (2 for a leg of zero length).
    """
    d = _sub(goal_m, start_m)
    steps = max(math.ceil(_norm(d) / max_spacing_m), 1)
    points = [
        (start_m[0] + d[0] * i / steps, start_m[1] + d[1] * i / steps, start_m[2] + d[2] * i / steps)
        for i in range(steps)
    ]
    points.append(goal_m)
    return points


def current_at(currents: Currents, x_m: float, y_m: float) -> Vec2:
    """``(u_c, v_c)`` (m/s, east and north) at ``(x, y)``: the sum of eq. 5's Lamb vortices.

    ``u_c = -Im (y - y0) / (2 pi r^2) (1 - exp(-r^2 / l^2))``, ``v_c = Im (x - x0) / (...)``, plus
    the uniform stream; horizontal and the same at every depth.
    """
    u, v = currents.uniform_mps
    for vortex in currents.vortices:
        dx = x_m - vortex.center_m[0]
        dy = y_m - vortex.center_m[1]
        r2 = max(dx * dx + dy * dy, TINY_R2)
        # (1 - exp(-r^2/l^2)) / r^2 through expm1: exact near the centre, where it tends to 1/l^2.
        scale = -math.expm1(-r2 / (vortex.radius_m * vortex.radius_m)) / r2
        scale *= vortex.strength_m2ps / (2.0 * math.pi)
        u -= scale * dy
        v += scale * dx
    return u, v


def ground_speed_mps(along_mps: float, current_sq: float, speed_mps: float) -> float | None:
    """``s = c.T + sqrt((c.T)^2 - |c|^2 + V^2)``; ``None`` where no positive ``s`` exists."""
    disc = along_mps * along_mps - current_sq + speed_mps * speed_mps
    if disc < 0.0:
        return None
    s = along_mps + math.sqrt(disc)
    return s if s > 0.0 else None


@dataclass(frozen=True)
class Piece:
    """The vehicle on one straight piece between two samples (current at the piece's midpoint).

    ``time_s`` is what the piece costs: ``length / s``, or ``length / (0.1 V)`` where the current
    makes it impossible (``feasible`` false). The vehicle points along its water-relative
    velocity ``w = s T - c``: ``yaw`` from north towards east, ``pitch`` nose up; ``surge`` and
    ``sway`` are the body components of the ground velocity.
    """

    length_m: float
    feasible: bool
    time_s: float
    surge_mps: float
    sway_mps: float
    pitch_rad: float
    yaw_rad: float


def fly_pieces(points_m: Sequence[Vec3], currents: Currents, speed_mps: float) -> list[Piece]:
    """Each piece of the sampled path through the current (the project's kinematics, per piece)."""
    out = []
    for a, b in itertools.pairwise(points_m):
        d = _sub(b, a)
        length = _norm(d)
        tx, ty, tz = (x / length for x in d) if length > 0.0 else (0.0, 0.0, 0.0)
        cu, cv = current_at(currents, 0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]))
        s = ground_speed_mps(cu * tx + cv * ty, cu * cu + cv * cv, speed_mps)
        feasible = s is not None or length == 0.0
        s_or_v = speed_mps if s is None else s
        wx, wy, wz = s_or_v * tx - cu, s_or_v * ty - cv, s_or_v * tz
        yaw = math.atan2(wx, wy)
        pitch = -math.asin(min(max(wz / speed_mps, -1.0), 1.0))  # z is down
        cy, sy, cp = math.cos(yaw), math.sin(yaw), math.cos(pitch)
        if length == 0.0:
            time_s = 0.0
        elif s is not None:
            time_s = length / s
        else:
            time_s = length / (SLOW_FACTOR * speed_mps)
        out.append(
            Piece(
                length_m=length,
                feasible=feasible,
                time_s=time_s,
                surge_mps=speed_mps + cu * sy * cp + cv * cy * cp,
                sway_mps=cu * cy - cv * sy,
                pitch_rad=pitch,
                yaw_rad=yaw,
            )
        )
    return out


def travel_time_s(pieces: Sequence[Piece]) -> float:
    """The time through the current: the sum of the pieces' (impossible ones at a tenth of V)."""
    return math.fsum(p.time_s for p in pieces)


def yaw_rates_rps(pieces: Sequence[Piece]) -> list[float]:
    """The change of yaw between consecutive pieces over the time between their midpoints.

    As the project: an impossible piece takes forever here (so no yaw rate across it) and a turn
    over no time counts as no rate.
    """
    rates = []
    for p, q in itertools.pairwise(pieces):
        turn = (q.yaw_rad - p.yaw_rad + math.pi) % (2.0 * math.pi) - math.pi
        between = 0.5 * ((p.time_s if p.feasible else math.inf) + (q.time_s if q.feasible else math.inf))
        rate = turn / between if between > 0.0 else 0.0
        rates.append(rate if math.isfinite(rate) else 0.0)
    return rates


# -- safety ----------------------------------------------------------------------------------------------
def in_polygon(x: float, y: float, ring: Sequence[Vec2]) -> bool:
    """Even-odd rule: whether ``(x, y)`` is inside the polygon ``ring`` (closed implicitly)."""
    inside = False
    x1, y1 = ring[-1]
    for x2, y2 in ring:
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
        x1, y1 = x2, y2
    return inside


class PolygonIndex:
    """A polygon's edges binned by height, so an even-odd test reads only the edges at its ``y``.

    The same test as :func:`in_polygon` (a coastline ring has thousands of vertices; a leg has
    hundreds of samples).
    """

    def __init__(self, ring: Sequence[Vec2], bands: int = 64) -> None:
        ys = [p[1] for p in ring]
        xs = [p[0] for p in ring]
        self.x_lo, self.x_hi = min(xs), max(xs)
        self.y_lo, self.y_hi = min(ys), max(ys)
        self.band_h = max((self.y_hi - self.y_lo) / bands, 1e-9)
        self.bands: list[list[tuple[float, float, float, float]]] = [[] for _ in range(bands + 1)]
        for (x1, y1), (x2, y2) in zip([ring[-1], *ring[:-1]], ring, strict=True):
            if y1 == y2:
                continue  # a horizontal edge never satisfies (y1 > y) != (y2 > y)
            for b in range(self._band(min(y1, y2)), self._band(max(y1, y2)) + 1):
                self.bands[b].append((x1, y1, x2, y2))

    def _band(self, y: float) -> int:
        return min(max(int((y - self.y_lo) / self.band_h), 0), len(self.bands) - 1)

    def contains(self, x: float, y: float) -> bool:
        if not (self.x_lo <= x <= self.x_hi and self.y_lo <= y <= self.y_hi):
            return False
        inside = False
        for x1, y1, x2, y2 in self.bands[self._band(y)]:
            if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
                inside = not inside
        return inside


def segment_distance_m(a: Vec3, b: Vec3, c: Vec3) -> float:
    """The distance from ``c`` to the segment ``a``-``b``."""
    d = _sub(b, a)
    dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    t = 0.0 if dd == 0.0 else min(max(sum(x * y for x, y in zip(_sub(c, a), d, strict=True)) / dd, 0.0), 1.0)
    return _norm(_sub((a[0] + t * d[0], a[1] + t * d[1], a[2] + t * d[2]), c))


@dataclass(frozen=True)
class Verdict:
    """The violation terms of a sampled path (:data:`TERMS`), whether it is safe, and why not.

    ``details`` say what broke a safety term (``crosses obstacles[2]``, ``crosses land[0]``,
    ``crosses the map's blocked cells``, ``leaves the bounds``, ...).
    """

    violations: dict[str, float]
    details: list[str]

    @property
    def violation(self) -> float:
        """The weighted sum of eq. 14 (the project's ``violation``)."""
        return math.fsum(w * self.violations[t] for t, w in zip(TERMS, WEIGHTS, strict=True))

    @property
    def safe(self) -> bool:
        return all(self.violations[t] <= 0.0 for t in SAFETY_TERMS)

    @property
    def reason(self) -> str:
        """``""``, or ``violates TERM, ...`` (docs/contracts.md) and the details after a colon:
        ``violates obstacle: crosses obstacles[2]``."""
        broken = [t for t in TERMS if self.violations[t] > 0.0]
        if not broken:
            return ""
        return "violates " + ", ".join(broken) + (": " + "; ".join(self.details) if self.details else "")


def _mean(values: Sequence[float]) -> float:
    return math.fsum(values) / len(values) if values else 0.0


def _outside_bounds(problem: Problem, x: float, y: float) -> bool:
    """Outside the horizontal bounds (depth is the ``depth`` term's business, as in the project)."""
    (x0, x1), (y0, y1) = problem.bounds_m[0], problem.bounds_m[1]
    return not (x0 <= x <= x1 and y0 <= y <= y1)


def _obstacle_term(problem: Problem, points: Sequence[Vec3], details: list[str]) -> float:
    """Mean over samples of the deepest relative penetration ``max(0, (r + h - d) / r)``.

    ``h`` is half the longest step between samples (the project's measure: a sample that keeps
    ``r + h`` from a centre keeps the whole step to its neighbour outside ``r``). So the term is
    positive whenever a sample is inside a sphere (``d < r``), and also when the track could slip
    through one between two samples.
    """
    if not problem.obstacles:
        return 0.0
    h = 0.5 * max((_norm(_sub(b, a)) for a, b in itertools.pairwise(points)), default=0.0)
    depth = [0.0] * len(points)
    for k, o in enumerate(problem.obstacles):
        hit = False
        for i, p in enumerate(points):
            pen = (o.radius_m + h - _norm(_sub(p, o.center_m))) / o.radius_m
            if pen > 0.0:
                hit = True
                depth[i] = max(depth[i], pen)
        if hit:
            if segment_distance_m(points[0], points[-1], o.center_m) < o.radius_m:
                details.append(f"crosses obstacles[{k}]")
            else:
                details.append(f"passes within half a sample step ({h:.1f} m) of obstacles[{k}]")
    return _mean(depth)


def _land_term(problem: Problem, points: Sequence[Vec3], details: list[str]) -> float:
    """Share of the inner samples on land, in a blocked map cell or outside the bounds.

    The ends are the waypoints, checked on input (:func:`_check_ends`), so only the samples
    between them count, as docs/contracts.md says. Land is the polygons, tested exactly (even-odd
    rule); the project's planner fills them on a ``cell_m`` grid instead, and counts a grid cell
    that touches a blocked map cell as land: its share can come out a little larger.
    """
    return _mean([1.0 if hit else 0.0 for hit in land_samples(problem, points, details)])


def land_samples(problem: Problem, points: Sequence[Vec3], details: list[str]) -> list[bool]:
    """Per inner sample (:func:`_land_term`): on land, in a blocked map cell or out of bounds."""
    inner = points[1:-1]
    indexes = [PolygonIndex(ring) for ring in problem.land]
    on_land = [False] * len(inner)
    crossed: set[int] = set()
    blocked = out = False
    for i, (x, y, _) in enumerate(inner):
        for j, index in enumerate(indexes):
            if index.contains(x, y):
                on_land[i] = True
                crossed.add(j)
        if problem.map is not None and problem.map.blocked_at(x, y):
            on_land[i] = blocked = True
        if _outside_bounds(problem, x, y):
            on_land[i] = out = True
    details.extend(f"crosses land[{j}]" for j in sorted(crossed))
    if blocked:
        details.append("crosses the map's blocked cells")
    if out:
        details.append("leaves the bounds")
    return on_land


def judge(problem: Problem, points: Sequence[Vec3], pieces: Sequence[Piece]) -> Verdict:
    """The eight violation terms of the project's path cost, each a mean over samples or pieces.

    Natural units as the project's: ``depth`` metres outside [z_min, z_max] (samples), ``surge``
    m/s over u_max, ``sway`` m/s outside [v_min, v_max], ``pitch`` radians over theta_max (feasible
    pieces; an impossible piece counts 0 there), ``yaw_rate`` rad/s over the limit (between
    pieces), ``current`` the share of impossible pieces, ``land`` and ``obstacle`` (see
    :func:`_land_term`, :func:`_obstacle_term`). All are computed, none is left at 0.0 by default;
    on a straight leg the attitude terms are usually 0 (a level leg does not pitch, it does not
    turn but for the current's crab angle changing along it).
    """
    lim = problem.limits
    details: list[str] = []
    v = dict.fromkeys(TERMS, 0.0)
    deepest = [problem.deepest_m(x, y) for x, y, _ in points]  # the depth limit, or over the seabed
    v["depth"] = _mean(
        [max(lim.z_min_m - z, 0.0) + max(z - d, 0.0) for (_, _, z), d in zip(points, deepest, strict=True)]
    )
    if v["depth"] > 0.0:
        details.append(
            f"leaves the depth limits [{lim.z_min_m:g}, {lim.z_max_m:g}] m or the seabed's clearance"
        )
    ok = [p for p in pieces if p.feasible]
    n = len(pieces)
    v["surge"] = math.fsum(max(p.surge_mps - lim.u_max_mps, 0.0) for p in ok) / n if n else 0.0
    sway = (max(lim.v_min_mps - p.sway_mps, 0.0) + max(p.sway_mps - lim.v_max_mps, 0.0) for p in ok)
    v["sway"] = math.fsum(sway) / n if n else 0.0
    v["pitch"] = math.fsum(max(abs(p.pitch_rad) - lim.theta_max_rad, 0.0) for p in ok) / n if n else 0.0
    v["yaw_rate"] = _mean([max(abs(r) - lim.yaw_rate_max_rps, 0.0) for r in yaw_rates_rps(pieces)])
    impossible = n - len(ok)
    v["current"] = impossible / n if n else 0.0
    if impossible:
        details.append(f"the current beats the vehicle on {impossible} of {n} pieces")
    v["land"] = _land_term(problem, points, details)
    v["obstacle"] = _obstacle_term(problem, points, details)
    return Verdict(v, details)


def binding(
    problem: Problem, points: Sequence[Vec3], pieces: Sequence[Piece], verdict: Verdict
) -> list[dict[str, Any]]:
    """Per broken term of ``verdict``: ``{"limit", "at_m", "value", "bound", "broken"}`` at its
    worst place (``broken`` always true: the example names no limit that only binds).

    Values and bounds as docs/contracts.md's ``binding``: piece terms (surge, sway, pitch, and
    the current's speed against the vehicle's) at the piece's midpoint, the yaw rate at the sample
    between its two pieces, depth at the sample, ``land`` (the count of inner samples on land,
    bound 0) at the first one, ``obstacle`` (the distance to the centre against the radius plus
    half the longest step) at the sample deepest inside.
    """
    lim = problem.limits
    mid = [tuple(0.5 * (a[i] + b[i]) for i in range(3)) for a, b in itertools.pairwise(points)]
    out: list[dict[str, Any]] = []

    def add(limit: str, at: Sequence[float], value: float, bound: float) -> None:
        at_m = [float(x) for x in at]
        out.append(
            {"limit": limit, "at_m": at_m, "value": float(value), "bound": float(bound), "broken": True}
        )

    broken = {t for t in TERMS if verdict.violations[t] > 0.0}
    ok = [i for i, p in enumerate(pieces) if p.feasible]
    if "depth" in broken:
        deepest = [problem.deepest_m(x, y) for x, y, _ in points]
        i = max(range(len(points)), key=lambda k: max(lim.z_min_m - points[k][2], points[k][2] - deepest[k]))
        z = points[i][2]
        add("depth", points[i], z, lim.z_min_m if z < lim.z_min_m else deepest[i])
    if "surge" in broken and ok:
        i = max(ok, key=lambda k: pieces[k].surge_mps)
        add("surge", mid[i], pieces[i].surge_mps, lim.u_max_mps)
    if "sway" in broken and ok:
        i = max(ok, key=lambda k: max(lim.v_min_mps - pieces[k].sway_mps, pieces[k].sway_mps - lim.v_max_mps))
        v = pieces[i].sway_mps
        add("sway", mid[i], v, lim.v_min_mps if v < lim.v_min_mps else lim.v_max_mps)
    if "pitch" in broken and ok:
        i = max(ok, key=lambda k: abs(pieces[k].pitch_rad))
        add("pitch", mid[i], abs(pieces[i].pitch_rad), lim.theta_max_rad)
    rates = yaw_rates_rps(pieces)
    if "yaw_rate" in broken and rates:
        i = max(range(len(rates)), key=lambda k: abs(rates[k]))
        add("yaw_rate", points[i + 1], abs(rates[i]), lim.yaw_rate_max_rps)
    if "current" in broken:
        i = next(k for k, p in enumerate(pieces) if not p.feasible)
        add(
            "current",
            mid[i],
            math.hypot(*current_at(problem.currents, mid[i][0], mid[i][1])),
            problem.speed_mps,
        )
    if "land" in broken:
        on_land = land_samples(problem, points, [])
        add("land", points[1 + on_land.index(True)], sum(on_land), 0.0)
    if "obstacle" in broken:
        h = 0.5 * max((_norm(_sub(b, a)) for a, b in itertools.pairwise(points)), default=0.0)
        i, o = max(
            ((i, o) for i in range(len(points)) for o in problem.obstacles),
            key=lambda io: (io[1].radius_m + h - _norm(_sub(points[io[0]], io[1].center_m))) / io[1].radius_m,
        )
        add("obstacle", points[i], _norm(_sub(points[i], o.center_m)), o.radius_m + h)
    return out


# -- the answer --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Plan:
    """The straight leg and what it costs (the ``path.reply`` body but for ``cpu_s``)."""

    points_m: list[Vec3]
    time_s: float
    length_m: float
    verdict: Verdict
    binding: list[dict[str, Any]]


def plan(problem: Problem) -> Plan:
    """The straight leg of ``problem``, flown through its current and judged."""
    points = straight_leg(problem.start_m, problem.goal_m)
    pieces = fly_pieces(points, problem.currents, problem.speed_mps)
    length = math.fsum(p.length_m for p in pieces)
    verdict = judge(problem, points, pieces)
    return Plan(points, travel_time_s(pieces), length, verdict, binding(problem, points, pieces, verdict))


def encode_points(points_m: Sequence[Vec3]) -> dict[str, list[Any]]:
    """``(N, 3)`` float64 as ``{"__ndarray__": ["f8", [N, 3], little-endian bytes]}``."""
    flat = [float(x) for p in points_m for x in p]
    return {ARRAY_TAG: ["f8", [len(points_m), 3], struct.pack(f"<{len(flat)}d", *flat)]}


def _pack(kind: str, time_s: float | None, ident: str, body: dict[str, Any]) -> bytes:
    envelope = {"type": kind, "version": VERSIONS[kind], "time_s": time_s, "id": ident, "body": body}
    return bytes(msgpack.packb(envelope, use_bin_type=True))


def encode_reply(request: Request, result: Plan, cpu_s: float) -> bytes:
    """The ``path.reply`` to ``request`` (its ``id`` and ``time_s``)."""
    body = {
        "points": encode_points(result.points_m),
        "time_s": float(result.time_s),
        "length_m": float(result.length_m),
        "violation": float(result.verdict.violation),
        "violations": {t: float(x) for t, x in result.verdict.violations.items()},
        "safe": bool(result.verdict.safe),
        "feasible": not any(x > 0.0 for x in result.verdict.violations.values()),
        "binding": result.binding,
        "cpu_s": float(cpu_s),
        "reason": result.verdict.reason,
        "alternatives": [],
    }
    return _pack(REPLY_TYPE, request.time_s, request.id, body)


def _plain(value: object) -> object:
    """A value msgpack can carry (reprs for anything else), as the project's error replies."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value][:20]
    return repr(value)[:200]


def encode_error(request_id: str, problem: str, field_name: str | None = None, value: object = None) -> bytes:
    """An ``error`` reply ``{"error", "field", "value"}`` (``time_s`` nil, as the project's)."""
    body: dict[str, Any] = {"error": problem}
    if field_name is not None:
        body["field"] = field_name
        body["value"] = _plain(value)
    return _pack(ERROR_TYPE, None, request_id, body)


def answer(payload: bytes) -> bytes:
    """The reply bytes to one request payload: a ``path.reply`` or an ``error``; never raises."""
    started = time.process_time()
    request_id = ""
    try:
        request = read_request(payload)
        request_id = request.id
        check_body(request.body)  # after the envelope: an error about the body carries the id
        problem = read_problem(request.body["problem"])
        result = plan(problem)
        return encode_reply(request, result, time.process_time() - started)
    except FieldError as exc:
        return encode_error(request_id, str(exc), exc.field, exc.value)
    except Exception as exc:  # one bad message never takes the service down
        traceback.print_exc(file=sys.stderr)
        return encode_error(request_id, f"internal error: {type(exc).__name__}: {exc}")


# -- the Zenoh binding --------------------------------------------------------------------------------
def zenoh_config(connect: Sequence[str], config_file: str | None = None) -> zenoh.Config:
    """A client session to ``connect``: multicast scouting off, patient connect, no shared memory.
    ``config_file``: start from that Zenoh config (under security, the path planner's
    credentials: ``path_planner.json5`` of ``auv-mission security init``); ``connect`` then
    replaces its endpoints only if given."""
    if config_file:
        cfg = zenoh.Config.from_file(config_file)
        cfg.insert_json5("scouting/gossip/enabled", "false")
    else:
        cfg = zenoh.Config()
        cfg.insert_json5("mode", json.dumps("client"))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/delay", "0")
    cfg.insert_json5("transport/shared_memory/enabled", "false")
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    cfg.insert_json5("connect/timeout_ms", "-1")
    cfg.insert_json5("connect/exit_on_failure", "false")
    return cfg


def alive_key(pid: int | None = None) -> str:
    """The liveliness token of this process: ``auv/@alive/path_planner/straight-<pid>``."""
    return f"{ALIVE_PREFIX}/{SERVICE}/straight-{os.getpid() if pid is None else pid}"


class StraightPlannerNode:
    """The queryable, the copies of requests and replies, and the liveliness token on a session."""

    def __init__(self, session: Any) -> None:
        self.session = session
        self._publishers: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._queryable = session.declare_queryable(PLAN_KEY, self._on_query)
        self._token = session.liveliness().declare_token(alive_key())

    def _publish(self, key_expr: str, payload: bytes) -> None:
        try:
            with self._lock:
                publisher = self._publishers.get(key_expr)
                if publisher is None:
                    publisher = self.session.declare_publisher(
                        key_expr, congestion_control=zenoh.CongestionControl.BLOCK
                    )
                    self._publishers[key_expr] = publisher
            publisher.put(payload)
        except Exception:  # a copy for the recorder must not stop the answer
            traceback.print_exc(file=sys.stderr)

    def _on_query(self, query: Any) -> None:
        request = query.payload.to_bytes() if query.payload is not None else b""
        concrete = str(query.key_expr)
        self._publish(f"{concrete}/request", request)
        reply = answer(request)
        try:
            query.reply(query.key_expr, reply)
        except Exception:
            traceback.print_exc(file=sys.stderr)
        self._publish(f"{concrete}/reply", reply)

    def close(self) -> None:
        """Undeclare the token, the queryable and every publisher."""
        for entity in (self._token, self._queryable, *self._publishers.values()):
            try:
                entity.undeclare()
            except Exception:
                traceback.print_exc(file=sys.stderr)
        self._publishers.clear()


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="A straight-leg path planner on the auv-mission bus (auv/*/path_planner/plan)."
    )
    parser.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"Zenoh endpoint to connect to (repeatable; default $AUV_ZENOH_CONNECT or {DEFAULT_ROUTER})",
    )
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="a Zenoh config to start from (under security: the path_planner.json5 of security init)",
    )
    return parser.parse_args(argv)


def endpoints(args: argparse.Namespace) -> list[str]:
    """``--connect``, else $AUV_ZENOH_CONNECT, else (without ``--config``) the default router."""
    fallback = "" if args.config else DEFAULT_ROUTER
    given = args.connect or os.environ.get("AUV_ZENOH_CONNECT", fallback).split(",")
    return [e.strip() for e in given if e.strip()]


def main(argv: Sequence[str] | None = None) -> int:
    """Serve until SIGINT or SIGTERM; then undeclare everything, close the session, exit 0."""
    args = parse_args(argv)
    connect = endpoints(args)
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    # zenoh.open waits for the router (patient connect) in native code, where no signal handler
    # runs: open it in a thread so that a signal while waiting still ends the program.
    opened: list[Any] = []
    failed: list[BaseException] = []

    def open_session() -> None:
        try:
            opened.append(zenoh.open(zenoh_config(connect, args.config)))
        except BaseException as exc:
            failed.append(exc)
        finally:
            if not opened:
                stop.set()

    threading.Thread(target=open_session, name="zenoh-open", daemon=True).start()
    while not stop.is_set() and not opened:
        stop.wait(0.1)
    if failed:
        print(f"straight_planner: cannot open a Zenoh session: {failed[0]}", file=sys.stderr)
        return 1
    if not opened:
        return 0  # stopped before the router answered: nothing was declared
    session = opened[0]
    try:
        node = StraightPlannerNode(session)
        where = ", ".join(connect) or args.config
        print(f"straight_planner: serving {PLAN_KEY} via {where}", file=sys.stderr, flush=True)
        try:
            while not stop.wait(0.5):
                pass
        finally:
            node.close()
    finally:
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
