"""``fieldnav router``: a Zenoh session in router mode that the other processes connect to.

No router binary is installable here; a Python session in router mode routes for
its clients, and peers that cannot reach each other connect through it.
"""
from __future__ import annotations

import argparse
import sys

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments
from fieldnav.core.lifecycle import setup_logging, stop_event_on_signals


# Zenoh's link protocols that a router can listen on (zenoh 1.x features built into eclipse-zenoh).
LISTEN_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "unixpipe", "vsock")


def endpoint_problem(endpoint: str) -> str | None:
    """Why ``endpoint`` cannot be listened on, or None: e.g. 'tcpp/...' names no protocol."""
    proto, sep, address = endpoint.partition("/")
    if not sep or not address:
        return "expected PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447"
    if proto not in LISTEN_PROTOCOLS:
        return f"unknown protocol {proto!r} (one of {', '.join(LISTEN_PROTOCOLS)})"
    if proto in ("tcp", "udp", "tls", "quic", "ws"):
        host, colon, port = address.split("#")[0].rpartition(":")
        if not colon or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            return "expected HOST:PORT after the protocol, e.g. tcp/127.0.0.1:7447"
    return None


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav router", description=__doc__.splitlines()[0])
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    args.mode = "router"
    if not args.listen:
        args.listen = ["tcp/127.0.0.1:7447"]
    for endpoint in args.listen:
        problem = endpoint_problem(endpoint)
        if problem:
            print(f"fieldnav router: --listen {endpoint!r}: {problem}", file=sys.stderr)
            return 2
    log = setup_logging("router")
    stop = stop_event_on_signals()
    with Bus("router", BusOptions.from_args(args)):
        log.info("routing on %s", ", ".join(args.listen))
        stop.wait()
    log.info("stopped")
    return 0
