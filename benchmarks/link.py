"""What the router watch costs (common/link.py): publications through a client's :class:`Link`
(the router asked each time, each one kept 2 s for sending again) against straight Zenoh puts,
and a subscriber that drops copies (:class:`Seen`) against one that does not, in one process.

    .venv/bin/python benchmarks/link.py [--puts 50000] [--repeats 3]

Prints each figure's best of ``--repeats`` and the ratios (each against the line above it).
"""

from __future__ import annotations

import argparse
import threading
import time

from auv_mission.common.bus import Bus, BusOptions
from auv_mission.supervisor import free_endpoint

KEY = "auv/bench/vehicle/state"
PAYLOAD = bytes(200)  # about a vehicle state's size


def puts_per_s(client: Bus, receiver: Bus, puts: int, through_link: bool, seen: bool = True) -> float:
    """Puts per second from ``client`` until ``receiver`` has them all (``seen``: through
    ``Bus.subscribe``, which drops copies; else a plain Zenoh subscriber)."""
    got = threading.Semaphore(0)
    if seen:
        subscriber = receiver.subscribe(KEY, lambda k, p: got.release())
    else:
        subscriber = receiver.session.declare_subscriber(KEY, lambda sample: got.release())
    with subscriber:
        assert client.subscribed(KEY, 60.0)
        payloads = [PAYLOAD[:-8] + n.to_bytes(8, "big") for n in range(puts)]  # each its own
        started = time.perf_counter()
        send = client.publish_bytes if through_link else client._put
        for payload in payloads:
            send(KEY, payload)
        for _ in range(puts):
            got.acquire()
        return puts / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--puts", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    endpoint = free_endpoint()
    with (
        Bus(BusOptions(mode="router", connect=(), listen=(endpoint,))),
        Bus(BusOptions(connect=(endpoint,))) as client,
        Bus(BusOptions(connect=(endpoint,))) as receiver,
    ):
        assert client.link is not None
        raw = max(puts_per_s(client, receiver, args.puts, False, seen=False) for _ in range(args.repeats))
        plain = max(puts_per_s(client, receiver, args.puts, False) for _ in range(args.repeats))
        linked = max(puts_per_s(client, receiver, args.puts, True) for _ in range(args.repeats))
    print(f"{args.puts} puts of {len(PAYLOAD)} bytes, best of {args.repeats}:")
    print(f"  straight puts, plain Zenoh subscriber:       {raw:10,.0f} /s")
    print(f"  straight puts, subscriber that drops copies: {plain:10,.0f} /s   ({plain / raw:.2f}x)")
    print(f"  through the link, the same subscriber:       {linked:10,.0f} /s   ({linked / plain:.2f}x)")


if __name__ == "__main__":
    main()
