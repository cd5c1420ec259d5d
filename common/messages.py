"""Every message on the bus: msgpack maps with a type, a version and a body, validated on decode.

A message is ``{"type": str, "version": int, "time_s": float | None, "id": str, "body": {...}}``:
``time_s`` is the mission's simulated time when it was sent (``None`` outside a mission) and ``id``
pairs a query with its reply. numpy arrays travel as ``{"__ndarray__": [dtype, shape, bytes]}``
(numeric and boolean dtypes only, little-endian). :func:`decode` checks the envelope, that the type
is known and of a supported version, and that the body has every required field with the right
kind of value; it raises :class:`MessageError` naming the field and the value, never anything else.
Deeper checks (a route or path problem) are the domain decoders'
(``auv_mission.common.route_problem``, ``auv_mission.common.path_problem``), which raise
:class:`auv_mission.common.validation.InputError` the same way.

:data:`TYPES` is the schema table: one entry per message type with its version, the fields of its
body and what each holds. The recorder writes it into each MCAP file as the schema of the channels.
"""

from __future__ import annotations

import json
import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np
from numpy.typing import NDArray

ARRAY_TAG = "__ndarray__"
_DTYPES = {"b1", "i1", "i2", "i4", "i8", "u1", "u2", "u4", "u8", "f4", "f8"}
MAX_ARRAY_BYTES = 256 * 2**20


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


# Field kinds of the schema table: what a body field must hold.
KINDS: dict[str, tuple[type, ...]] = {
    "str": (str,),
    "int": (int,),
    "number": (int, float),
    "bool": (bool,),
    "map": (dict,),
    "list": (list,),
    "array": (np.ndarray,),
    "any": (object,),
}


@dataclass(frozen=True)
class MessageType:
    """One message type: its version, and its body fields as ``name -> kind`` (``"kind?"``: optional)."""

    name: str
    version: int
    fields: Mapping[str, str]
    doc: str

    def json_schema(self) -> dict[str, Any]:
        """A JSON schema of the message (for the MCAP channel schemas; arrays shown as maps)."""
        as_json = {"str": "string", "int": "integer", "number": "number", "bool": "boolean"}
        props: dict[str, Any] = {}
        for name, kind in self.fields.items():
            base = kind.rstrip("?")
            props[name] = {"type": as_json[base]} if base in as_json else {"description": base}
        required = [n for n, k in self.fields.items() if not k.endswith("?")]
        return {
            "title": self.name,
            "description": self.doc,
            "type": "object",
            "properties": {
                "type": {"const": self.name},
                "version": {"const": self.version},
                "time_s": {"type": ["number", "null"]},
                "id": {"type": "string"},
                "body": {"type": "object", "properties": props, "required": required},
            },
            "required": ["type", "version", "body"],
        }


def _types(*entries: MessageType) -> dict[str, MessageType]:
    return {t.name: t for t in entries}


TYPES: dict[str, MessageType] = _types(
    MessageType("error", 1, {"error": "str", "field": "str?", "value": "any?"}, "A request that failed."),
    MessageType("empty", 1, {}, "A request with nothing to say (map, currents, graph, truth)."),
    MessageType(
        "world.load",
        1,
        {"scenario_toml": "str", "seed": "int?"},
        "Build the world of a scenario (TOML text) for this vehicle.",
    ),
    MessageType("world.loaded", 1, {"scenario": "str", "seed": "int", "summary": "map"}, "The world built."),
    MessageType(
        "world.map",
        1,
        {
            "width_m": "number",
            "height_m": "number",
            "cell_m": "number",
            "land": "list",
            "values": "array",
            "navigable": "array?",
        },
        "The map: land polygons (local metres), the raster (0 land, 1 water, between: coast) and"
        " which cells are navigable (open water, not the uncertain coastal band).",
    ),
    MessageType("world.currents", 1, {"currents": "map"}, "The current field as the vehicle knows it."),
    MessageType(
        "world.graph",
        1,
        {"problem": "map", "task_edges": "list"},
        "The waypoint graph with its tasks: the route problem of the whole mission.",
    ),
    MessageType(
        "world.truth",
        1,
        {
            "currents": "map",
            "navigable": "array",
            "cell_m": "number",
            "obstacle_centers_m": "array",
            "obstacle_radii_m": "array",
            "obstacle_appear_s": "array",
        },
        "The true world, for the vehicle simulator only (planners never see it).",
    ),
    MessageType("sonar.ping", 1, {"position_m": "list"}, "The vehicle's sonar fires at time_s."),
    MessageType(
        "sonar.contacts",
        1,
        {"ids": "array", "centers_m": "array", "radii_m": "array"},
        "What the sonar saw: noisy obstacle centres and radii.",
    ),
    MessageType(
        "route.request",
        1,
        {"problem": "map", "planner": "str?", "seed": "int?", "config": "map?", "time_limit_s": "number?"},
        "Plan a route (docs/contracts.md route problem).",
    ),
    MessageType(
        "route.reply",
        2,
        {
            "nodes": "list",
            "weight": "number",
            "time_s": "number",
            "tasks": "int",
            "feasible": "bool",
            "optimal": "bool",
            "cpu_s": "number",
            "planner": "str",
            "message": "str",
            "edge_times_s": "list",
        },
        "A route (the route result of docs/contracts.md) and the expected time of each of its edges.",
    ),
    MessageType(
        "path.request",
        2,
        {"problem": "map", "planner": "str?", "seed": "int?", "config": "map?", "alternatives": "int?"},
        "Plan a path (docs/contracts.md path problem).",
    ),
    MessageType(
        "path.reply",
        1,
        {
            "points": "array",
            "time_s": "number",
            "length_m": "number",
            "violation": "number",
            "violations": "map",
            "safe": "bool",
            "cpu_s": "number",
            "reason": "str",
            "alternatives": "list",
        },
        "A path: samples at most 10 m apart, its time through the current and its violations.",
    ),
    MessageType(
        "mission.start",
        1,
        {"scenario_toml": "str", "seed": "int?", "mission": "str?"},
        "Start a mission of a scenario.",
    ),
    MessageType("mission.started", 1, {"mission": "str"}, "The vehicle took the mission."),
    MessageType(
        "vehicle.state",
        1,
        {"position_m": "list", "edge": "list", "remaining_s": "number", "mission": "str"},
        "Where the vehicle is (published as it flies).",
    ),
    MessageType(
        "mission.event",
        1,
        {"kind": "str", "mission": "str", "detail": "map"},
        "Something happened: route, path, edge done, re-route, fault, end.",
    ),
    MessageType("mission.summary", 2, {"mission": "str", "summary": "map"}, "The mission's outcome."),
)


@dataclass(frozen=True)
class Message:
    type: str
    body: dict[str, Any]
    time_s: float | None = None
    id: str = field(default_factory=lambda: uuid.uuid4().hex[:16])

    @property
    def version(self) -> int:
        return TYPES[self.type].version

    def reply(self, type_name: str, body: dict[str, Any]) -> Message:
        """A message answering this one (same ``id`` and ``time_s``)."""
        return Message(type_name, body, self.time_s, self.id)


def error_reply(
    request_id: str, problem: str, field_name: str | None = None, value: object = None
) -> Message:
    """An ``error`` reply to the request ``request_id``, naming the field and value if known."""
    body: dict[str, Any] = {"error": problem}
    if field_name is not None:
        body["field"] = field_name
        body["value"] = _plain(value)
    return Message("error", body, None, request_id)


def _plain(value: object) -> object:
    """A value msgpack can carry (reprs for anything else)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value][:20]
    return repr(value)[:200]


def _default(value: object) -> object:
    if isinstance(value, np.ndarray):
        array = np.ascontiguousarray(value)
        code = array.dtype.newbyteorder("<").str[1:] if array.dtype != bool else "b1"
        if code not in _DTYPES:
            raise TypeError(f"arrays of dtype {array.dtype} cannot travel on the bus")
        return {ARRAY_TAG: [code, list(array.shape), array.astype(array.dtype.newbyteorder("<")).tobytes()]}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"cannot encode {type(value).__name__} in a message")


def _array(tagged: object) -> NDArray[Any]:
    if not (isinstance(tagged, list) and len(tagged) == 3):
        raise MessageError(ARRAY_TAG, tagged, "an array is [dtype, shape, bytes]")
    code, shape, data = tagged
    if code not in _DTYPES:
        raise MessageError(f"{ARRAY_TAG}.dtype", code, f"must be one of {sorted(_DTYPES)}")
    if not (isinstance(shape, list) and all(isinstance(n, int) and n >= 0 for n in shape)):
        raise MessageError(f"{ARRAY_TAG}.shape", shape, "must be a list of sizes >= 0")
    dtype = np.dtype(bool) if code == "b1" else np.dtype("<" + code)
    expected = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if not isinstance(data, bytes) or len(data) != expected or expected > MAX_ARRAY_BYTES:
        size = len(data) if isinstance(data, bytes) else type(data).__name__
        raise MessageError(f"{ARRAY_TAG}.data", size, f"must be {expected} bytes for {code}{shape}")
    return np.frombuffer(data, dtype=dtype).reshape(shape).astype(dtype.newbyteorder("="))


def _hook(obj: dict[Any, Any]) -> object:
    if len(obj) == 1 and ARRAY_TAG in obj:
        return _array(obj[ARRAY_TAG])
    return obj


def encode(message: Message) -> bytes:
    """The msgpack bytes of ``message`` (its type must be in :data:`TYPES`)."""
    kind = TYPES.get(message.type)
    if kind is None:
        raise MessageError("type", message.type, "unknown message type")
    envelope = {
        "type": message.type,
        "version": kind.version,
        "time_s": message.time_s,
        "id": message.id,
        "body": message.body,
    }
    return bytes(msgpack.packb(envelope, default=_default, use_bin_type=True))


def decode(payload: bytes | bytearray | memoryview, expect: tuple[str, ...] = ()) -> Message:
    """The message in ``payload``, validated (module docstring); ``expect``: the types accepted."""
    try:
        data = msgpack.unpackb(bytes(payload), object_hook=_hook, raw=False, strict_map_key=False)
    except MessageError:
        raise
    except Exception as exc:  # msgpack raises several unrelated types on garbage
        raise MessageError("payload", bytes(payload[:16]), f"not a msgpack message ({exc})") from None
    if not isinstance(data, dict):
        raise MessageError("payload", data, "a message is a map with type, version and body")
    name = data.get("type")
    kind = TYPES.get(name) if isinstance(name, str) else None
    if kind is None:
        raise MessageError("type", name, f"unknown message type (known: {', '.join(sorted(TYPES))})")
    if expect and name not in expect:
        raise MessageError("type", name, f"expected {' or '.join(expect)}")
    version = data.get("version")
    if version != kind.version:
        raise MessageError("version", version, f"{name} is at version {kind.version}")
    time_s = data.get("time_s")
    if time_s is not None and (
        isinstance(time_s, bool) or not isinstance(time_s, (int, float)) or not np.isfinite(time_s)
    ):
        raise MessageError("time_s", time_s, "must be a finite number or nil")
    ident = data.get("id", "")
    if not isinstance(ident, str):
        raise MessageError("id", ident, "must be a string")
    body = data.get("body")
    if not isinstance(body, dict):
        raise MessageError("body", body, "must be a map")
    _check_body(kind, body)
    return Message(kind.name, body, None if time_s is None else float(time_s), ident)


def _check_body(kind: MessageType, body: dict[str, Any]) -> None:
    """Every required field present, every field of its kind (module docstring)."""
    for field_name, spec in kind.fields.items():
        optional = spec.endswith("?")
        base = spec.rstrip("?")
        if field_name not in body or (optional and body[field_name] is None):
            if not optional:
                raise MessageError(f"body.{field_name}", None, f"missing ({base} required by {kind.name})")
            continue
        value = body[field_name]
        wrong_bool = isinstance(value, bool) and base in ("int", "number")
        if wrong_bool or not isinstance(value, KINDS[base]):
            raise MessageError(f"body.{field_name}", value, f"must be a {base}")
        if base == "number" and not np.isfinite(float(body[field_name])):
            raise MessageError(f"body.{field_name}", value, "must be finite")


def schema_json(name: str) -> bytes:
    """The JSON schema of message type ``name`` as bytes (MCAP schema data)."""
    return json.dumps(TYPES[name].json_schema(), sort_keys=True).encode()
