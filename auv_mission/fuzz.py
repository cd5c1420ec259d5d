"""Fuzzing the services on the bus: payloads that a faulty or hostile sender could put there.

:func:`payloads` makes them for one queryable from one seeded generator: random bytes; random
msgpack (nested values of every kind, non-finite floats, tagged arrays that lie, deep nesting),
bare or in a right envelope; and a good request of the queryable (:data:`GOOD`) with one field
mutated (wrong type, NaN, infinity, negative, huge, empty, missing, deeply nested).
:func:`ask` sends one and times its reply; :func:`fuzz` sends many to one queryable and tallies
the replies. ``tests/system/test_fuzz.py`` sends 1,000 per queryable, ``benchmarks/fuzz.py`` 10,000.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np

from auv_mission.common.bus import QUERIES, Bus, key
from auv_mission.common.messages import ARRAY_TAG, Message, decode, encode, unchecked

SMALL = """
name = "fuzz"
[graph]
waypoints = 15
min_start_goal_m = 3000.0
[tasks]
count = 5
[obstacles]
count = 2
sudden = 1
[mission]
time_budget_s = 3600.0
"""
"""A quick scenario (scenarios/small.toml's world): what the good world and mission requests load."""
ROUTE = {
    "nodes": [[500.0, 500.0, 10.0], [1500.0, 500.0, 10.0], [1500.0, 1500.0, 10.0]],
    "edges": [{"u": 0, "v": 1, "task": None}, {"u": 1, "v": 2, "task": None}, {"u": 0, "v": 2}],
    "start": 0,
    "goal": 2,
    "time_budget_s": 5000.0,
    "speed_mps": 2.0,
}
FLEET = '[[fleet.vehicles]]\nname = "fuzz"\n[[fleet.vehicles]]\nname = "probe"\n'
"""A fleet of the fuzzing and the probing test vehicles: what the good fleet requests join."""
PATH = {
    "start": [200.0, 200.0, 10.0],
    "goal": [1200.0, 1000.0, 20.0],
    "speed_mps": 2.0,
    "bounds": {"x_m": [0.0, 1500.0], "y_m": [0.0, 1500.0], "z_m": [0.0, 100.0]},
}


def wire(array: np.ndarray) -> dict[str, Any]:
    """``array`` as it travels (``{"__ndarray__": [dtype, shape, bytes]}``, float64 little-endian):
    the fuzzer mutates plain msgpack values."""
    return {ARRAY_TAG: ["f8", list(array.shape), np.ascontiguousarray(array, dtype="<f8").tobytes()]}


GOOD: dict[tuple[str, str], dict[str, Any]] = {
    ("world", "load"): {"scenario_toml": SMALL, "seed": 3},
    ("world", "map"): {},
    ("world", "currents"): {},
    ("world", "graph"): {},
    ("world", "truth"): {},
    ("world", "sonar"): {"position_m": [1000.0, 1000.0, 10.0]},
    ("route_planner", "plan"): {"problem": ROUTE, "seed": 1, "config": {"population": 8, "generations": 5}},
    ("path_planner", "plan"): {"problem": PATH, "seed": 1, "config": {"population": 8, "iterations": 3}},
    ("vehicle", "start"): {"scenario_toml": SMALL, "seed": 7, "mission": "fuzz-good"},
    ("fleet", "join"): {"mission": "fuzz-fleet", "scenario_toml": FLEET, "problem": ROUTE},
    ("fleet", "route"): {"problem": ROUTE, "seed": 1},
    ("fleet", "report"): {"kind": "begin"},
    ("fleet", "clearance"): {
        "edge": [0, 1],
        "ready_s": 0.0,
        "points_m": wire(np.array([[500.0, 500.0, 10.0], [1500.0, 500.0, 10.0]])),
        "offsets_s": wire(np.array([0.0, 500.0])),
    },
    ("fleet", "summary"): {"mission": "fuzz-fleet"},
}
"""A good request body of every queryable (cheap to answer)."""


def nested(depth: int) -> object:
    value: object = 0
    for _ in range(depth):
        value = [value]
    return value


MUTATIONS: list[Callable[[Any], Any]] = [
    lambda v: "a string",
    lambda v: [1, 2],
    lambda v: {"x": 1},
    lambda v: True,
    lambda v: float("nan"),
    lambda v: float("inf"),
    lambda v: -1,
    lambda v: -1e300,
    lambda v: 1e300,
    lambda v: 2**63,
    lambda v: "",
    lambda v: [],
    lambda v: {},
    lambda v: None,
    lambda v: nested(200),
    lambda v: "x" * 100_000,
]


def paths(body: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every field path of a body, nested maps and lists included (two levels into lists)."""
    if isinstance(body, dict):
        for name, value in body.items():
            yield (*prefix, name)
            yield from paths(value, (*prefix, name))
    elif isinstance(body, list) and len(prefix) < 6:
        for i, value in enumerate(body[:2]):
            yield (*prefix, i)
            yield from paths(value, (*prefix, i))


def mutated(body: dict[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """``body`` with one field changed, or removed (a deep copy)."""
    copy: dict[str, Any] = msgpack.unpackb(msgpack.packb(body), strict_map_key=False)
    choices = list(paths(copy))
    if not choices:
        return {"unexpected": nested(50)}
    path = choices[int(rng.integers(len(choices)))]
    holder: Any = copy
    for step in path[:-1]:
        holder = holder[step]
    if isinstance(holder, dict) and rng.random() < 0.1:
        del holder[path[-1]]
    else:
        holder[path[-1]] = MUTATIONS[int(rng.integers(len(MUTATIONS)))](holder[path[-1]])
    return copy


def random_value(rng: np.random.Generator, depth: int = 0) -> object:
    kind = int(rng.integers(9 if depth < 4 else 6))
    if kind == 0:
        return int(rng.integers(-(2**62), 2**62))
    if kind == 1:
        return float(rng.choice([np.nan, np.inf, -np.inf, rng.normal() * 1e6]))
    if kind == 2:
        return "".join(chr(int(c)) for c in rng.integers(32, 0x2FF, int(rng.integers(0, 20))))
    if kind == 3:
        return rng.bytes(int(rng.integers(0, 40)))
    if kind == 4:
        return bool(rng.integers(2))
    if kind == 5:
        return None
    if kind == 6:
        return [random_value(rng, depth + 1) for _ in range(int(rng.integers(0, 5)))]
    if kind == 7:
        return {
            str(random_value(rng, 4)): random_value(rng, depth + 1) for _ in range(int(rng.integers(0, 5)))
        }
    return {"__ndarray__": [str(rng.choice(["f8", "i4", "x9"])), [int(rng.integers(-2, 5))], rng.bytes(8)]}


def payloads(service: str, topic: str, count: int, seed: int) -> Iterator[bytes]:
    """``count`` fuzzed payloads for one queryable (module docstring), reproducibly."""
    rng = np.random.default_rng(seed)
    request_type = QUERIES[(service, topic)][0]
    good = GOOD[(service, topic)]
    for i in range(count):
        kind = i % 4
        if kind == 0:
            yield rng.bytes(int(rng.integers(0, 80)))
        elif kind == 1:
            value = random_value(rng)
            yield msgpack.packb(value) if rng.random() < 0.5 else unchecked(request_type, {"x": value})
        else:
            yield unchecked(request_type, mutated(good, rng), 100.0, f"fuzz-{i}")


ASK_S = 60.0
"""How long one fuzzed payload may take to be answered (a valid one is a real plan)."""


def ask(bus: Bus, key_expr: str, payload: bytes) -> tuple[Message, float]:
    """The one reply to ``payload`` and how long it took (no answer within :data:`ASK_S` is a
    failure). Asked again only when the get came back empty before its timeout: right after a
    (re)start nobody may serve yet; a slow answer is waited for, never asked twice."""
    started = time.monotonic()
    while (left := ASK_S - (time.monotonic() - started)) > 0.0:
        replies = [r for r in bus.session.get(key_expr, payload=payload, timeout=left) if r.ok is not None]
        if replies:
            assert len(replies) == 1, f"{len(replies)} replies"
            return decode(replies[0].ok.payload.to_bytes()), time.monotonic() - started
        time.sleep(0.05)
    raise AssertionError(f"no reply on {key_expr} within {ASK_S:g} s")


@dataclass
class Tally:
    """What the fuzzed payloads of one queryable got back."""

    payloads: int = 0
    errors: int = 0
    valid: int = 0
    slowest_s: float = 0.0
    slowest_error_s: float = 0.0
    """The slowest error reply: bad input is answered at once; a valid payload is real work."""
    wrong: list[str] = field(default_factory=list)
    """Replies of neither the error type nor the queryable's reply type (none expected)."""


def prepare(bus: Bus, vehicle: str, service: str) -> None:
    """What the good requests of ``service`` need: the world loaded for ``vehicle`` and, for the
    fleet service, ``vehicle`` joined to the fleet mission of :data:`FLEET`."""
    ask(bus, key(vehicle, "world", "load"), encode(Message("world.load", GOOD[("world", "load")])))
    if service == "fleet":
        ask(bus, key(vehicle, "fleet", "join"), encode(Message("fleet.join", GOOD[("fleet", "join")])))


def fuzz(bus: Bus, vehicle: str, service: str, topic: str, count: int) -> Tally:
    """Send ``count`` payloads (:func:`payloads`, seeded by the queryable's name) to the vehicle
    ``vehicle``'s ``service/topic`` and tally the replies; first :func:`prepare`."""
    prepare(bus, vehicle, service)
    reply_type = QUERIES[(service, topic)][1]
    tally = Tally()
    for payload in payloads(service, topic, count, zlib.crc32(f"{service}/{topic}".encode())):
        reply, took_s = ask(bus, key(vehicle, service, topic), payload)
        tally.payloads += 1
        tally.errors += reply.type == "error"
        tally.valid += reply.type == reply_type
        if reply.type not in ("error", reply_type):
            tally.wrong.append(reply.type)
        tally.slowest_s = max(tally.slowest_s, took_s)
        if reply.type == "error":
            tally.slowest_error_s = max(tally.slowest_error_s, took_s)
    return tally
