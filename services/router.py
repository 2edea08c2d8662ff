"""``fieldnav router``: a Zenoh session in router mode that the other processes connect to.

No router binary is installable here; a Python session in router mode routes for
its clients, and peers that cannot reach each other connect through it.

Stopping is bounded (issue #10 saw 2 of 10 simultaneous stops take over 8 s). The main
thread waits for the stop request in short slices, not in one untimed wait: Zenoh runs
its own threads, and a SIGTERM the kernel hands to one of them only sets Python's
flag, which the main thread reads when its wait returns; an untimed wait may never
return. Closing a router session waits on its clients' transports, so it runs on a
thread given CLOSE_TIMEOUT_S; if it is not done by then the process exits without it
(a router keeps no state worth a wait), and a second SIGTERM or SIGINT exits at once.

With ``--role router --credentials DIR`` it checks every client's certificate and password and
enforces the access rules generated from the topic table (fieldnav/core/access.py).
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments
from fieldnav.core.lifecycle import setup_logging, stop_event_on_signals

CLOSE_TIMEOUT_S = 1.0   # longest a stop waits for the session to close
STOP_POLL_S = 0.1       # the main thread looks at the stop request this often


def _exit_now(signum, _frame) -> None:
    os._exit(128 + signum)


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
    if not args.listen:   # a secured router (--role/--credentials) listens on TLS only
        args.listen = ["tls/127.0.0.1:7447" if args.credentials else "tcp/127.0.0.1:7447"]
    for endpoint in args.listen:
        problem = endpoint_problem(endpoint)
        if problem:
            print(f"fieldnav router: --listen {endpoint!r}: {problem}", file=sys.stderr)
            return 2
    log = setup_logging("router")
    stop = stop_event_on_signals()
    try:
        bus = Bus("router", BusOptions.from_args(args)).__enter__()
    except RuntimeError as exc:
        print(f"fieldnav router: {exc}", file=sys.stderr)
        return 1
    log.info("routing on %s", ", ".join(args.listen))
    while not stop.wait(STOP_POLL_S):
        pass
    signal.signal(signal.SIGTERM, _exit_now)
    signal.signal(signal.SIGINT, _exit_now)
    started = time.monotonic()
    closer = threading.Thread(target=bus.close, name="router-close", daemon=True)
    closer.start()
    closer.join(CLOSE_TIMEOUT_S)
    if closer.is_alive():
        log.warning("session still closing after %g s; exiting without waiting for it", CLOSE_TIMEOUT_S)
        sys.stderr.flush()
        os._exit(0)
    log.info("stopped (session closed in %.0f ms)", (time.monotonic() - started) * 1e3)
    return 0

