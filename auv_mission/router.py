"""The router process (``auv-mission serve router``): a Zenoh router in a process of its own.

The supervisor starts it as a child like the services and starts it again if it dies; every
other session is its client and comes back by itself once it listens again
(:mod:`auv_mission.common.link`). Under ``--security`` it loads the folder's ``router.json5``
(credentials and access rules, docs/security.md). ``--connect`` links it to other routers
(docs/deployment.md). It announces itself as ``router`` (``auv/@alive/router/<instance>``), so
whoever waits for it waits for this process.
"""

from __future__ import annotations

import threading

from auv_mission.common.bus import Bus, BusOptions


def options(listen: tuple[str, ...], connect: tuple[str, ...], security: str = "") -> BusOptions:
    """A router's session: listening on ``listen``, linked to the routers at ``connect``."""
    return BusOptions(mode="router", connect=connect, listen=listen, security=security, role="router")


def main(options: BusOptions, stop: threading.Event) -> int:
    """Route until ``stop``; the token goes first, then the session."""
    with Bus(options) as bus, bus.announce("router"):
        stop.wait()
    return 0
