"""``fieldnav router``: a Zenoh session in router mode that the other processes connect to.

No router binary is installable here; a Python session in router mode routes for
its clients, and peers that cannot reach each other connect through it. With
``--role router --keys DIR`` it checks every client's certificate and password and
enforces the access rules generated from the topic table (fieldnav/core/access.py).
"""
from __future__ import annotations

import argparse

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments
from fieldnav.core.lifecycle import setup_logging, stop_event_on_signals


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav router", description=__doc__.splitlines()[0])
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    args.mode = "router"
    if not args.listen:   # a secured router (--role/--keys) listens on TLS only
        args.listen = ["tls/127.0.0.1:7447" if args.keys else "tcp/127.0.0.1:7447"]
    log = setup_logging("router")
    stop = stop_event_on_signals()
    with Bus("router", BusOptions.from_args(args)):
        log.info("routing on %s", ", ".join(args.listen))
        stop.wait()
    log.info("stopped")
    return 0
