"""Every message on the bus: a typed, versioned body in a msgpack envelope, validated on decode.

A message is ``{"type": str, "version": int, "time_s": float | None, "id": str, "body": {...}}``:
``time_s`` is the mission's simulated time when it was sent (``None`` outside a mission) and ``id``
pairs a query with its reply. Each body is declared once, as a :class:`Body` subclass (a
``msgspec.Struct`` with its type name, version and a docstring): the fields, their types, bounds
and defaults. Senders build that type, :func:`decode` checks the envelope and decodes the body
straight into it, and :data:`TYPES` (name -> body type) gives the recorder each type's JSON schema
(:func:`schema_json`). numpy arrays travel as ``{"__ndarray__": [dtype, shape, bytes]}`` (numeric
and boolean dtypes only, little-endian, at most :data:`MAX_ARRAY_BYTES`), so the msgpack on the
wire reads in any tool.

:func:`decode` raises :class:`MessageError` naming the field (``body.problem``, ``body.seed``,
``time_s``) and the value, never anything else. Deeper checks of a route or path problem (a map
inside a request) are the domain readers' (``auv_mission.common.route_problem``,
``auv_mission.common.path_problem``), which raise :class:`auv_mission.common.validation.InputError`
the same way.
"""

from __future__ import annotations

import json
import math
import uuid
from builtins import type as builtins_type
from collections.abc import Mapping
from typing import Annotated, Any, ClassVar, Literal, TypeVar

import msgpack
import msgspec
import numpy as np
from numpy.typing import NDArray

from auv_mission.common.validation import msgspec_problem

ARRAY_TAG = "__ndarray__"
_DTYPES = {"b1", "i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8", "f4", "f8"}
MAX_ARRAY_BYTES = 256 * 2**20

Seed = Annotated[int, msgspec.Meta(ge=0, description="an integer >= 0")]
Position = Annotated[list[float], msgspec.Meta(min_length=3, max_length=3, description="[x, y, z] m")]
Edge = Annotated[list[int], msgspec.Meta(min_length=2, max_length=2, description="[u, v] node indices")]


class MessageError(ValueError):
    """A message that cannot be used: names the field (dotted path) and the offending value."""

    def __init__(self, field_name: str, value: object, problem: str) -> None:
        shown = repr(value)
        if len(shown) > 80:
            shown = shown[:77] + "..."
        super().__init__(f"{field_name} = {shown}: {problem}")
        self.field = field_name
        self.value = value
        self.problem = problem


class Body(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """A message body: one subclass per message type (``TYPE``, ``VERSION``; docstring = meaning).

    Every float field (and float in a list field) must be finite. ``body[name]``, ``body.get(name)``
    and ``body.keys()`` read the fields as a mapping would, for code that handles bodies of any
    type alike (the replay's comparison, the exports, tests).
    """

    TYPE: ClassVar[str]
    VERSION: ClassVar[int]
    READS: ClassVar[frozenset[int]] = frozenset()
    """Older versions whose bodies this one reads as they are (a version that only added
    optional fields): recordings made before it still decode and replay."""

    def __post_init__(self) -> None:
        for name in self.__struct_fields__:
            value = getattr(self, name)
            items = enumerate(value) if isinstance(value, list) else ()
            for where, number in [(name, value), *((f"{name}[{i}]", v) for i, v in items)]:
                if isinstance(number, float) and not math.isfinite(number):
                    raise ValueError(f"{where} = {number!r}: must be finite")

    def __getitem__(self, name: str) -> Any:
        if name not in self.__struct_fields__:
            raise KeyError(name)
        return getattr(self, name)

    def get(self, name: str, default: Any = None) -> Any:
        """The field ``name``, or ``default`` when the type has none or it is unset (``None``)."""
        value = getattr(self, name, None) if name in self.__struct_fields__ else None
        return default if value is None else value

    def keys(self) -> tuple[str, ...]:
        """The field names (with ``body[name]``: a read-only mapping view, ``dict(body)``)."""
        return self.__struct_fields__

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain mapping (values as they are: arrays stay arrays)."""
        return {name: getattr(self, name) for name in self.__struct_fields__}


class Error(Body):
    """A request that failed: what went wrong, and the field and value when one is to blame
    (``value`` as it came, or its repr: it need not be a finite number)."""

    TYPE = "error"
    VERSION = 1
    error: str
    field: str | None = None
    value: Any = None

    def __post_init__(self) -> None:  # the value is shown as it came, finite or not
        return


class Empty(Body):
    """A request with nothing to say (map, currents, graph, truth)."""

    TYPE = "empty"
    VERSION = 1


class WorldLoad(Body):
    """Build the world of a scenario (TOML text; empty: the paper's setting) for this vehicle."""

    TYPE = "world.load"
    VERSION = 1
    scenario_toml: str
    seed: Seed | None = None


class WorldLoaded(Body):
    """The world built: the scenario's name and seed and ``auv-mission world info --json``."""

    TYPE = "world.loaded"
    VERSION = 1
    scenario: str
    seed: int
    summary: dict[str, Any]


class WorldMap(Body):
    """The map: land polygons (local metres), the raster (0 land, 1 water, between: coast) and
    which cells are navigable (open water, not the uncertain coastal band); row 0 at the south.
    Version 2: the seabed's depth per cell (m, positive down; 0 where it counts as land), with
    ``map.bathymetry``."""

    TYPE = "world.map"
    VERSION = 2
    READS = frozenset({1})
    width_m: float
    height_m: float
    cell_m: float
    land: list[np.ndarray]
    values: np.ndarray
    navigable: np.ndarray | None = None
    seabed_m: np.ndarray | None = None


class WorldCurrents(Body):
    """The current field as the vehicle knows it (the path problem's ``currents`` object)."""

    TYPE = "world.currents"
    VERSION = 1
    currents: dict[str, Any]


class WorldGraph(Body):
    """The waypoint graph with its tasks: the route problem of the whole mission."""

    TYPE = "world.graph"
    VERSION = 1
    problem: dict[str, Any]
    task_edges: list[Edge]


class WorldTruth(Body):
    """The true world, for the vehicle simulator only (planners never see it). Version 2: the
    seabed per cell (as ``world.map``'s), which a vehicle deeper than it hits."""

    TYPE = "world.truth"
    VERSION = 2
    READS = frozenset({1})
    currents: dict[str, Any]
    navigable: np.ndarray
    cell_m: float
    obstacle_centers_m: np.ndarray
    obstacle_radii_m: np.ndarray
    obstacle_appear_s: np.ndarray
    seabed_m: np.ndarray | None = None


class SonarPing(Body):
    """The vehicle's sonar fires at the message's ``time_s`` from ``position_m``."""

    TYPE = "sonar.ping"
    VERSION = 1
    position_m: Position


class SonarContacts(Body):
    """What the sonar saw: obstacle ids and their noisy centres and radii."""

    TYPE = "sonar.contacts"
    VERSION = 1
    ids: np.ndarray
    centers_m: np.ndarray
    radii_m: np.ndarray


class PlanRequest(Body):
    """What both planners are asked with: a problem (checked by the planner's domain reader), a
    seed of its random draws (default 0) and its config table (missing fields: the defaults)."""

    problem: dict[str, Any]
    seed: Seed | None = None
    config: dict[str, Any] | None = None


class RouteRequest(PlanRequest):
    """Plan a route: the route problem of docs/contracts.md, the planner, a seed, a
    ``[route_planner]`` config table and the exact planner's time limit."""

    TYPE = "route.request"
    VERSION = 1
    planner: Literal["de", "exact"] | None = None
    time_limit_s: Annotated[float, msgspec.Meta(gt=0)] | None = None


class VehicleRouteBody(msgspec.Struct, forbid_unknown_fields=True):
    """One vehicle's route in the reply to a team problem (docs/contracts.md)."""

    vehicle: str
    nodes: list[int]
    weight: float
    time_s: float
    tasks: int
    feasible: bool
    edge_times_s: list[float]


class RouteReply(Body):
    """A route (the route result of docs/contracts.md) and the expected time of each of its edges;
    for a team problem (``vehicles``) the team's totals and one route per vehicle in ``routes``
    (version 3: ``routes`` is new)."""

    TYPE = "route.reply"
    VERSION = 3
    nodes: list[int]
    weight: float
    time_s: float
    tasks: int
    feasible: bool
    optimal: bool
    cpu_s: float
    planner: str
    message: str
    edge_times_s: list[float]
    routes: list[VehicleRouteBody] = []


class PathRequest(PlanRequest):
    """Plan a path: the path problem of docs/contracts.md, the planner, a seed, a
    ``[path_planner]`` config table and how many next-best alternatives to return."""

    TYPE = "path.request"
    VERSION = 2
    planner: Literal["firefly", "grid"] | None = None
    alternatives: Annotated[int, msgspec.Meta(ge=0)] | None = None


class LimitBinding(msgspec.Struct, forbid_unknown_fields=True):
    """Where a limit of section 3.3 binds on a path: the limit (a ``violations`` term), the place
    (m) that comes closest to it or breaks it most, the value there, the bound, and whether it is
    broken (``False``: the path runs at the limit). Units per limit in docs/contracts.md."""

    limit: str
    at_m: Position
    value: float
    bound: float
    broken: bool

    def __post_init__(self) -> None:
        for where, number in [
            ("value", self.value),
            ("bound", self.bound),
            *((f"at_m[{i}]", x) for i, x in enumerate(self.at_m)),
        ]:
            if not math.isfinite(number):
                raise ValueError(f"{where} = {number!r}: must be finite")


class PathReply(Body):
    """A path: samples at most 10 m apart, its time through the current and its violations.

    ``feasible``: within every limit (every ``violations`` term zero); when it is not, the path
    is the least bad the planner found. ``binding`` says which limits bind or break where
    (version 2: ``feasible`` and ``binding`` are new)."""

    TYPE = "path.reply"
    VERSION = 2
    points: np.ndarray
    time_s: float
    length_m: float
    violation: float
    violations: dict[str, float]
    safe: bool
    feasible: bool
    binding: list[LimitBinding]
    cpu_s: float
    reason: str
    alternatives: list[np.ndarray]


class MissionStart(Body):
    """Start a mission of a scenario (TOML text; empty: the paper's setting); ``vehicles`` sets
    ``[fleet] count`` (``run --vehicles N``; version 2: new). A vehicle of a fleet flies its part
    of the mission with the fleet service (``fleet/*``), the mission id shared by the fleet."""

    TYPE = "mission.start"
    VERSION = 2
    scenario_toml: str
    seed: Seed | None = None
    mission: str | None = None
    vehicles: Annotated[int, msgspec.Meta(ge=1, le=64)] | None = None


class MissionStarted(Body):
    """The vehicle took the mission."""

    TYPE = "mission.started"
    VERSION = 1
    mission: str


class VehicleState(Body):
    """Where the vehicle is (published as it flies, at the message's ``time_s``)."""

    TYPE = "vehicle.state"
    VERSION = 1
    position_m: Position
    edge: Edge
    remaining_s: float
    mission: str


class MissionEvent(Body):
    """Something happened: route, path, edge done, re-route, fault, end (docs/contracts.md)."""

    TYPE = "mission.event"
    VERSION = 1
    kind: str
    mission: str
    detail: dict[str, Any]


class MissionSummary(Body):
    """The mission's outcome: ``summary.json`` (docs/contracts.md)."""

    TYPE = "mission.summary"
    VERSION = 2
    mission: str
    summary: dict[str, Any]


class FleetJoin(Body):
    """A vehicle joins its fleet's mission (``auv/<vehicle>/fleet/join``): the scenario as it
    started it and the mission's route problem (docs/contracts.md), from which the first to join
    sets up the fleet's coordinator, and which process it is."""

    TYPE = "fleet.join"
    VERSION = 1
    mission: str
    scenario_toml: str
    problem: dict[str, Any]
    seed: Seed | None = None
    vehicles: Annotated[int, msgspec.Meta(ge=1, le=64)] | None = None
    instance: str = ""
    """The joining process (its liveliness token ``auv/@fleet/<vehicle>/<instance>``)."""


class FleetJoined(Body):
    """The fleet of the mission, by name."""

    TYPE = "fleet.joined"
    VERSION = 1
    mission: str
    vehicles: list[str]


class FleetReport(Body):
    """What a vehicle tells the coordinator (``auv/<vehicle>/fleet/report``): ``begin`` (may it
    begin its mission: the fleet's starts go one at a time, asked again until ``go``), ``waypoint`` (it is
    at ``node`` with ``time_left_s`` to plan and means to fly ``route``), ``flying`` (it sets off
    on ``edge``, expected to take ``edge_time_s``), ``edge-done`` (it has flown ``edge``) or
    ``finished`` (its mission is over)."""

    TYPE = "fleet.report"
    VERSION = 1
    kind: Literal["begin", "waypoint", "flying", "edge-done", "finished"]
    node: Annotated[int, msgspec.Meta(ge=0)] | None = None
    time_left_s: float | None = None
    route: list[int] = []
    edge: Edge | None = None
    edge_time_s: Annotated[float, msgspec.Meta(ge=0)] | None = None


class FleetAnswer(Body):
    """The coordinator's answer to a report: at a waypoint the route to fly on (a re-allocation
    may hand out another), on setting off whether the vehicle does the edge's task (``false``:
    it flies through)."""

    TYPE = "fleet.answer"
    VERSION = 1
    route: list[int] = []
    does_task: bool = False
    go: bool = False
    """``begin``: the vehicle may begin its mission."""


class ClearanceRequest(Body):
    """When may the vehicle, ready at the path's first point at ``ready_s``, fly it (its points
    ``(N, 3)`` and their planned times after setting off ``(N,)``) clear of the others; with its
    track flown since it last set off, and the latest departure it would take
    (:mod:`auv_mission.services.fleet.deconflict`). Asked again until ``decided``."""

    TYPE = "clearance.request"
    VERSION = 1
    edge: Edge
    ready_s: Annotated[float, msgspec.Meta(ge=0)]
    points_m: np.ndarray
    offsets_s: np.ndarray
    flown_points_m: np.ndarray | None = None
    flown_times_s: np.ndarray | None = None
    latest_s: float | None = None


class ClearanceReply(Body):
    """``decided`` false: not its turn yet, ask again. Else the departure time, and the
    vehicles whose hold it passes without waiting (a cycle of waits broken), or ``blocked``.
    Version 2: where it steps aside while it holds, to let another pass (``aside_points_m``
    from its waypoint, passed at the mission times ``aside_times_s``; it comes back the same
    way by ``depart_s``)."""

    TYPE = "clearance.reply"
    VERSION = 2
    READS = frozenset({1})
    decided: bool
    depart_s: float = 0.0
    ignored: list[str] = []
    blocked: bool = False
    """The path is blocked by vehicles that wait for this one (``ignored``): try another way."""
    aside_points_m: np.ndarray | None = None
    aside_times_s: np.ndarray | None = None


class FleetQuery(Body):
    """Ask the fleet service for a mission's fleet record (``auv/<vehicle>/fleet/summary``)."""

    TYPE = "fleet.query"
    VERSION = 1
    mission: str


class ServiceLoad(Body):
    """How many requests a service instance holds, queued and under way (put on
    ``auv/@load/<service>/<instance>`` whenever it changes; :mod:`auv_mission.common.replicas`)."""

    TYPE = "service.load"
    VERSION = 1
    requests: Annotated[int, msgspec.Meta(ge=0)]


class ServiceStatus(Body):
    """One service instance (``auv/@status/<service>/<instance>``; ``auv-mission status``): what
    it is, since when it runs, what it has served, and its configuration (its bus options and,
    for a planner, its default settings)."""

    TYPE = "service.status"
    VERSION = 1
    service: str
    instance: str
    version: str
    host: str
    pid: int
    uptime_s: float
    requests: int
    """Requests answered (error replies included)."""
    errors: int
    """Of them, answered with an ``error`` reply."""
    in_flight: int
    """Held now: queued and under way."""
    cpu_s_mean: float
    """Mean CPU time per answered request (the answering thread's, seconds)."""
    config: dict[str, Any]


B = TypeVar("B", bound=Body)

TYPES: dict[str, type[Body]] = {
    t.TYPE: t
    for t in (
        Error,
        Empty,
        WorldLoad,
        WorldLoaded,
        WorldMap,
        WorldCurrents,
        WorldGraph,
        WorldTruth,
        SonarPing,
        SonarContacts,
        RouteRequest,
        RouteReply,
        PathRequest,
        PathReply,
        MissionStart,
        MissionStarted,
        VehicleState,
        MissionEvent,
        MissionSummary,
        FleetJoin,
        FleetJoined,
        FleetReport,
        FleetAnswer,
        ClearanceRequest,
        ClearanceReply,
        FleetQuery,
        ServiceLoad,
        ServiceStatus,
    )
}
"""Every message type by name."""


class Message:
    """One message: its type, body, simulated time and id (the envelope of the module docstring).

    ``Message(type, body)`` takes the body as the type's :class:`Body` class, or as a mapping that
    is converted to it (validated: a wrong field raises :class:`MessageError`).
    """

    __slots__ = ("body", "id", "time_s", "type")

    def __init__(
        self,
        type: str,
        body: Body | Mapping[str, Any],
        time_s: float | None = None,
        id: str | None = None,
    ) -> None:
        kind = TYPES.get(type)
        if kind is None:
            raise MessageError("type", type, "unknown message type")
        if isinstance(body, Mapping):
            body = _converted(kind, dict(body))
        elif not isinstance(body, kind):
            raise MessageError("body", builtins_type(body).__name__, f"a {type} body is a {kind.__name__}")
        self.type: str = type
        self.body: Body = body
        self.time_s = time_s
        self.id: str = uuid.uuid4().hex[:16] if id is None else id

    @property
    def version(self) -> int:
        return TYPES[self.type].VERSION

    def reply(self, type_name: str, body: Body | Mapping[str, Any]) -> Message:
        """A message answering this one (same ``id`` and ``time_s``)."""
        return Message(type_name, body, self.time_s, self.id)

    def answer(self, body: Body) -> Message:
        """A message answering this one with ``body`` (its type named by the body)."""
        return Message(body.TYPE, body, self.time_s, self.id)

    def of(self, kind: type[B]) -> B:
        """The body as its type ``kind``; a :class:`MessageError` if the message is of another type."""
        if not isinstance(self.body, kind):
            raise MessageError("type", self.type, f"expected {kind.TYPE}")
        return self.body

    def __repr__(self) -> str:
        return f"Message({self.type!r}, {self.body!r}, time_s={self.time_s!r}, id={self.id!r})"


def message(body: Body, time_s: float | None = None) -> Message:
    """A new message carrying ``body``."""
    return Message(body.TYPE, body, time_s)


def error_reply(
    request: Message | None, problem: str, field_name: str | None = None, value: object = None
) -> Message:
    """An ``error`` reply to ``request`` (``None``: it did not decode), naming the field and value
    if known; it carries the request's id and time (empty and ``None`` when there is none)."""
    body = Error(error=problem, field=field_name, value=_plain(value) if field_name is not None else None)
    if request is None:
        return Message("error", body, None, "")
    return request.reply("error", body)


def _plain(value: object) -> object:
    """A value msgpack can carry (reprs for anything else)."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value][:20]
    return repr(value)[:200]


def _enc_hook(value: object) -> object:
    if isinstance(value, np.ndarray):
        array = np.ascontiguousarray(value)
        code = array.dtype.newbyteorder("<").str[1:] if array.dtype != bool else "b1"
        if code not in _DTYPES:
            raise TypeError(f"arrays of dtype {array.dtype} cannot travel on the bus")
        if array.nbytes > MAX_ARRAY_BYTES:
            raise TypeError(
                f"an array of {array.nbytes} bytes is over the {MAX_ARRAY_BYTES} a message may carry"
            )
        return {ARRAY_TAG: [code, list(array.shape), array.astype(array.dtype.newbyteorder("<")).tobytes()]}
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot encode {type(value).__name__} in a message")


def _array(tagged: object) -> NDArray[Any]:
    if not (isinstance(tagged, list) and len(tagged) == 3):
        raise ValueError("an array is [dtype, shape, bytes]")
    code, shape, data = tagged
    if code not in _DTYPES:
        raise ValueError(f"dtype {code!r}: must be one of {sorted(_DTYPES)}")
    if not (isinstance(shape, list) and all(isinstance(n, int) and n >= 0 for n in shape)):
        raise ValueError(f"shape {shape!r}: must be a list of sizes >= 0")
    dtype = np.dtype(bool) if code == "b1" else np.dtype("<" + code)
    expected = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if not isinstance(data, bytes) or len(data) != expected or expected > MAX_ARRAY_BYTES:
        size = len(data) if isinstance(data, bytes) else type(data).__name__
        raise ValueError(f"data of {size} bytes: must be {expected} bytes for {code}{shape}")
    return np.frombuffer(data, dtype=dtype).reshape(shape).astype(dtype.newbyteorder("="))


def _dec_hook(kind: type, value: object) -> object:
    """Arrays: a tagged map from the wire, or an array already (a body built in this process)."""
    if kind is np.ndarray:
        if isinstance(value, np.ndarray):
            return value
        if isinstance(value, dict) and set(value) == {ARRAY_TAG}:
            return _array(value[ARRAY_TAG])
        raise ValueError(f"an array is {{{ARRAY_TAG!r}: [dtype, shape, bytes]}}")
    raise NotImplementedError(f"no decoder for {kind}")


_ENCODER = msgspec.msgpack.Encoder(enc_hook=_enc_hook)
_DECODERS = {name: msgspec.msgpack.Decoder(kind, dec_hook=_dec_hook) for name, kind in TYPES.items()}


class _Envelope(msgspec.Struct):
    type: Any = None
    version: Any = None
    time_s: Any = None
    id: Any = ""
    body: msgspec.Raw = msgspec.Raw(b"")


_ENVELOPE = msgspec.msgpack.Decoder(_Envelope)


def _validation_error(exc: msgspec.ValidationError, plain: object, prefix: str) -> MessageError:
    """:class:`MessageError` naming the field below ``prefix`` and its value in ``plain`` (the same
    body decoded without types): :func:`auv_mission.common.validation.msgspec_problem`."""
    where, value, problem = msgspec_problem(exc, plain)
    return MessageError(f"{prefix}.{where}".rstrip(".").replace(".[", "["), value, problem)


def _builtin_scalars(value: Any) -> Any:
    """``value`` with numpy scalars as Python numbers, in maps and lists (arrays are kept)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _builtin_scalars(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_builtin_scalars(v) for v in value]
    return value


def _converted(kind: type[Body], body: dict[str, Any]) -> Body:
    try:
        return msgspec.convert(_builtin_scalars(body), kind, dec_hook=_dec_hook)
    except msgspec.ValidationError as exc:
        raise _validation_error(exc, body, "body") from None


def encode(message: Message) -> bytes:
    """The msgpack bytes of ``message``."""
    envelope = {
        "type": message.type,
        "version": message.version,
        "time_s": message.time_s,
        "id": message.id,
        "body": message.body,
    }
    return _ENCODER.encode(envelope)


def unchecked(type_name: str, body: Mapping[str, Any], time_s: float | None = None, id: str = "") -> bytes:
    """An envelope of ``type_name`` at its version with ``body`` packed as given, unchecked: what a
    faulty or hostile sender could put on the bus (tests and fuzzing of the services)."""
    kind = TYPES.get(type_name)
    version = kind.VERSION if kind is not None else 1
    envelope = {"type": type_name, "version": version, "time_s": time_s, "id": id, "body": dict(body)}
    return _ENCODER.encode(envelope)


def decode(payload: bytes | bytearray | memoryview, expect: tuple[str, ...] = ()) -> Message:
    """The message in ``payload``, validated (module docstring); ``expect``: the types accepted."""
    data = bytes(payload)
    try:
        envelope = _ENVELOPE.decode(data)
    except (msgspec.DecodeError, ValueError) as exc:
        raise MessageError(
            "payload", data[:16], f"not a msgpack message with type, version and body ({exc})"
        ) from None
    name = envelope.type
    kind = TYPES.get(name) if isinstance(name, str) else None
    if kind is None:
        raise MessageError("type", name, f"unknown message type (known: {', '.join(sorted(TYPES))})")
    if expect and name not in expect:
        raise MessageError("type", name, f"expected {' or '.join(expect)}")
    if isinstance(envelope.version, bool) or envelope.version not in {kind.VERSION, *kind.READS}:
        older = f" (and reads {', '.join(map(str, sorted(kind.READS)))})" if kind.READS else ""
        raise MessageError("version", envelope.version, f"{name} is at version {kind.VERSION}{older}")
    time_s = envelope.time_s
    if time_s is not None and (
        isinstance(time_s, bool) or not isinstance(time_s, (int, float)) or not math.isfinite(time_s)
    ):
        raise MessageError("time_s", time_s, "must be a finite number or nil")
    if not isinstance(envelope.id, str):
        raise MessageError("id", envelope.id, "must be a string")
    raw = bytes(envelope.body)
    if not raw:
        raise MessageError("body", None, "missing (a message has a body)")
    try:
        body = _DECODERS[name].decode(raw)
    except msgspec.ValidationError as exc:
        raise _validation_error(exc, _plain_body(raw), "body") from None
    except (msgspec.DecodeError, ValueError) as exc:
        raise MessageError("body", raw[:16], f"not a msgpack map ({exc})") from None
    return Message(name, body, None if time_s is None else float(time_s), envelope.id)


def _plain_body(raw: bytes) -> object:
    try:
        return msgpack.unpackb(raw, raw=False, strict_map_key=False)
    except Exception:  # only to show the value next to the error: anything goes
        return None


def _schema_hook(kind: type) -> dict[str, Any]:
    if kind is np.ndarray:
        return {
            "type": "object",
            "description": f"a numpy array: {{{ARRAY_TAG!r}: [dtype, shape, little-endian bytes]}}",
        }
    raise NotImplementedError


def json_schema(name: str) -> dict[str, Any]:
    """The JSON schema of a whole message of type ``name`` (envelope and body; arrays as maps)."""
    kind = TYPES[name]
    (body,), components = msgspec.json.schema_components(
        [kind], schema_hook=_schema_hook, ref_template="#/$defs/{name}"
    )
    return {
        "title": name,
        "description": (kind.__doc__ or "").strip(),
        "type": "object",
        "properties": {
            "type": {"const": name},
            "version": {"enum": sorted({kind.VERSION, *kind.READS})}
            if kind.READS
            else {"const": kind.VERSION},
            "time_s": {"type": ["number", "null"]},
            "id": {"type": "string"},
            "body": body,
        },
        "required": ["type", "version", "body"],
        "$defs": components,
    }


def schema_json(name: str) -> bytes:
    """The JSON schema of message type ``name`` as bytes (MCAP schema data)."""
    return json.dumps(json_schema(name), sort_keys=True).encode()
