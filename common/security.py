"""Who may talk on the bus: the roles, their Zenoh access-control rules, and the session configs.

A deployment under security has one router that authenticates every session (Zenoh ``usrpwd``:
a user and password per role; with TLS also a client certificate whose common name is the role)
and checks every message against an ``access_control`` block whose default is ``deny``. Zenoh
checks a message where it crosses a transport, in (``ingress``, from the sender) and out
(``egress``, to each receiver), so every flow is granted both ways: a put in from its publisher
and out to its subscribers, a query in from the asker and out to the server, a reply the other
way. What a session may not do is dropped at the router: the sender is not told.

The roles (docs/security.md):

- ``world``, ``route_planner``, ``path_planner``, ``fleet``: serve their own queryables (and nobody
  else may declare them); the world alone publishes sonar contacts; the fleet asks the route
  planner.
- ``vehicle-<name>``, one per vehicle: serves its own ``start``, publishes its own state, events
  and summary, asks the world (the truth included: it is the simulator), the planners and the
  fleet for its own vehicle only.
- ``recorder``: reads everything, the truth included (a recording replays the mission), and
  publishes its storage faults on ``auv/<vehicle>/recorder/events`` (which the readers read).
- ``operator``: starts missions, asks a fleet's summary and the world's map, currents and graph,
  reads everything but the truth.
- ``observer`` (and ``foxglove``, the live view): reads everything but the truth.
- ``replay`` (only when asked for): publishes anything on ``auv/**``, as ``replay --publish``
  does; for a bus of viewers, never a live one.

Every role may learn what is declared (who serves, who subscribes, who is alive) and read the
services' loads and statuses: none of that is the mission's data. This module is pure: it builds
the dictionaries that :mod:`auv_mission.security` writes as JSON5 files.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from auv_mission.common.bus import PREFIX, PUBLICATIONS, QUERIES

SERVICE_ROLES = ("world", "route_planner", "path_planner", "fleet")
READERS = ("recorder", "foxglove", "operator", "observer")
REPLAY = "replay"
ROUTER = "router"
"""The router's own config file (``router.json5``): not a role a client may take."""
VEHICLE_ROLE = "vehicle-"

TRUTH = (f"{PREFIX}/*/world/truth", f"{PREFIX}/*/world/truth/**")
"""The world's truth, and the copies of its requests and replies: the simulator's alone."""
DECLARATIONS = (f"{PREFIX}/**", *(f"{PREFIX}/@{plane}/**" for plane in ("alive", "fleet", "load", "status")))
"""What every role may learn is declared (``**`` never covers a verbatim ``@`` chunk: one rule each)."""


def vehicle_role(vehicle: str) -> str:
    """The role of the process flying ``vehicle``."""
    return f"{VEHICLE_ROLE}{vehicle}"


def role_of(service: str, vehicle: str) -> str:
    """The role ``auv-mission serve SERVICE --vehicle VEHICLE`` takes."""
    return vehicle_role(vehicle) if service == "vehicle" else service


def roles(vehicles: Iterable[str], replay: bool = False) -> list[str]:
    """Every role of a deployment flying ``vehicles``."""
    return [*SERVICE_ROLES, *(vehicle_role(v) for v in vehicles), *READERS, *([REPLAY] if replay else [])]


@dataclass(frozen=True)
class Grant:
    """One rule: ``permission`` of ``messages`` crossing the router in ``flow`` on ``keys``."""

    flow: str
    messages: tuple[str, ...]
    keys: tuple[str, ...]
    permission: str = "allow"


def publish(*keys: str) -> list[Grant]:
    return [Grant("ingress", ("put",), keys)]


def subscribe(*keys: str) -> list[Grant]:
    return [Grant("ingress", ("declare_subscriber",), keys), Grant("egress", ("put",), keys)]


def ask(*keys: str) -> list[Grant]:
    """Query ``keys``: the query in, the reply out."""
    return [Grant("ingress", ("query",), keys), Grant("egress", ("reply",), keys)]


def topic_keys(vehicle: str, service: str, topic: str) -> tuple[str, str]:
    """A queryable's shared key and (one chunk more) every instance's own key."""
    shared = f"{PREFIX}/{vehicle}/{service}/{topic}"
    return shared, f"{shared}/*"


def serve(vehicle: str, service: str, topics: Iterable[str]) -> list[Grant]:
    """Declare and answer ``service``'s ``topics`` (shared and own keys); the copies of each
    request and reply that the recorder sees are :func:`copies`."""
    keys = tuple(k for t in topics for k in topic_keys(vehicle, service, t))
    return [
        Grant("ingress", ("declare_queryable", "reply"), keys),
        Grant("egress", ("query",), keys),
    ]


def asks(vehicle: str, service: str, topics: Iterable[str]) -> list[Grant]:
    return ask(*(k for t in topics for k in topic_keys(vehicle, service, t)))


def topics_of(service: str) -> list[str]:
    return [t for (s, t) in QUERIES if s == service]


def basics() -> list[Grant]:
    """What every role may: learn what is declared, watch who is alive, read loads and statuses."""
    planes = (f"{PREFIX}/@alive/**", f"{PREFIX}/@fleet/**")
    return [
        Grant("egress", ("declare_subscriber", "declare_queryable", "liveliness_token"), DECLARATIONS),
        Grant("ingress", ("declare_liveliness_subscriber", "liveliness_query"), planes),
        *subscribe(f"{PREFIX}/@load/**"),
        *ask(f"{PREFIX}/@status/**"),
    ]


def announce(process: str) -> Grant:
    """Declare the liveliness token of ``process`` (``auv/@alive/<process>/<instance>``)."""
    return Grant("ingress", ("liveliness_token",), (f"{PREFIX}/@alive/{process}/*",))


def a_service(service: str) -> list[Grant]:
    """What every service process does: announce itself, answer its status, put its load."""
    return [
        announce(service),
        Grant("ingress", ("declare_queryable",), (f"{PREFIX}/@status/{service}/*",)),
        Grant("ingress", ("reply",), (f"{PREFIX}/@status/**",)),
        Grant("egress", ("query",), (f"{PREFIX}/@status/**",)),
        *publish(f"{PREFIX}/@load/{service}/*"),
    ]


def copies(vehicle: str, service: str) -> list[Grant]:
    """The request and reply copies a server publishes on ``<key>/request`` and ``<key>/reply``."""
    return publish(f"{PREFIX}/{vehicle}/{service}/*/request", f"{PREFIX}/{vehicle}/{service}/*/reply")


def reads_but_truth() -> list[Grant]:
    """Subscribe to the whole mission's data, with the world's truth held back."""
    return [
        *subscribe(f"{PREFIX}/**"),
        Grant("ingress", ("query", "declare_subscriber"), TRUTH, "deny"),
        Grant("egress", ("put", "reply"), TRUTH, "deny"),
    ]


def grants(role: str) -> list[Grant]:
    """Everything ``role`` may do (module docstring); ``KeyError`` for a role there is none of."""
    own: list[Grant]
    if role.startswith(VEHICLE_ROLE) and len(role) > len(VEHICLE_ROLE):
        v = role[len(VEHICLE_ROLE) :]
        own = [
            *a_service("vehicle"),
            Grant("ingress", ("liveliness_token",), (f"{PREFIX}/@fleet/{v}/*",)),
            *serve(v, "vehicle", ["start"]),
            *copies(v, "vehicle"),
            *publish(*(f"{PREFIX}/{v}/vehicle/{t}" for (s, t) in PUBLICATIONS if s == "vehicle")),
            *(
                g
                for s in ("world", "route_planner", "path_planner", "fleet")
                for g in asks(v, s, topics_of(s))
            ),
        ]
    elif role in ("world", "route_planner", "path_planner", "fleet"):
        own = [*a_service(role), *serve("*", role, topics_of(role)), *copies("*", role)]
        if role == "world":
            own += publish(f"{PREFIX}/*/world/contacts")
        if role == "fleet":
            own += asks("*", "route_planner", ["plan"])
    elif role == "recorder":
        own = [
            announce("recorder"),
            *subscribe(f"{PREFIX}/**"),
            *publish(*(f"{PREFIX}/*/recorder/{t}" for (s, t) in PUBLICATIONS if s == "recorder")),
        ]
    elif role == "foxglove":
        own = [announce("foxglove"), *reads_but_truth()]
    elif role in ("operator", "observer"):
        own = [
            *reads_but_truth(),
            *asks("*", "world", ["map", "currents", "graph"]),
            *asks("*", "fleet", ["summary"]),
        ]
        if role == "operator":
            own += asks("*", "vehicle", ["start"])
    elif role == REPLAY:
        own = publish(f"{PREFIX}/**")
    else:
        raise KeyError(role)
    return [*basics(), *own]


def access_control(role_names: Iterable[str], tls: bool = False) -> dict[str, Any]:
    """The router's ``access_control`` block: default deny, each role's :func:`grants` as rules,
    and its subject: its username (with ``tls``, and its certificate's common name: both must
    match)."""
    rules, subjects, policies = [], [], []
    for role in role_names:
        ids = []
        for n, g in enumerate(grants(role)):
            ids.append(f"{role}/{n}")
            rules.append(
                {
                    "id": ids[-1],
                    "permission": g.permission,
                    "flows": [g.flow],
                    "messages": list(g.messages),
                    "key_exprs": list(g.keys),
                }
            )
        subject: dict[str, Any] = {"id": role, "usernames": [role]}
        if tls:
            subject["cert_common_names"] = [role]
        subjects.append(subject)
        policies.append({"id": role, "rules": ids, "subjects": [role]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _common(mode: str, endpoints_key: str, endpoints: list[str]) -> dict[str, Any]:
    return {
        "mode": mode,
        endpoints_key: {"endpoints": endpoints},
        # Peers that scout each other would talk past the router, and so past its checks.
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"shared_memory": {"enabled": False}},
    }


def _tls(side: str, tls: dict[str, str]) -> dict[str, Any]:
    """The ``transport/link`` block of mutual TLS: the authority, and ``side``'s (``listen`` or
    ``connect``) certificate and key."""
    return {
        "tls": {
            "root_ca_certificate": tls["ca"],
            f"{side}_certificate": tls["certificate"],
            f"{side}_private_key": tls["key"],
            "enable_mtls": True,
        }
    }


def router_config(
    listen: list[str], passwords_file: str, acl: dict[str, Any], tls: dict[str, str] | None = None
) -> dict[str, Any]:
    """The router's session config: where it listens, the password dictionary, the rules, and with
    ``tls`` its certificate, its key and the authority that signs every client's (mutual TLS)."""
    config = _common("router", "listen", listen)
    config["transport"]["auth"] = {"usrpwd": {"dictionary_file": passwords_file}}
    if tls is not None:
        config["transport"]["link"] = _tls("listen", tls)
    config["access_control"] = acl
    return config


def client_config(
    role: str, connect: list[str], password: str, tls: dict[str, str] | None = None
) -> dict[str, Any]:
    """A role's session config (what ``zenoh.Config.from_file`` reads): a client of the router,
    its user and password, and with ``tls`` its certificate and key."""
    config = _common("client", "connect", connect)
    config["transport"]["auth"] = {"usrpwd": {"user": role, "password": password}}
    if tls is not None:
        config["transport"]["link"] = _tls("connect", tls)
    return config


def allows(role: str, flow: str, message: str, key_expr: str) -> bool:
    """Whether the router lets ``message`` (``put``, ``query``, ...) on ``key_expr`` cross in
    ``flow`` for ``role``, as Zenoh decides it: a deny rule that includes the key wins, then an
    allow rule that includes it, else the default (deny). For tests and docs."""
    import zenoh

    asked = zenoh.KeyExpr(key_expr)
    matching = [
        g
        for g in grants(role)
        if g.flow == flow and message in g.messages and any(zenoh.KeyExpr(k).includes(asked) for k in g.keys)
    ]
    return bool(matching) and all(g.permission == "allow" for g in matching)
