"""``fieldnav planner``: the planner service, or ``fieldnav planner set KEY=VALUE ...`` to tune it live."""
from __future__ import annotations

import argparse
import sys
import time
import tomllib

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments, resolve_mode
from fieldnav.core.messages import ParamsChange

SUBSCRIBER_SETTLE_S = 0.5  # time for the new session's route to reach the planner before publishing


def parse_assignment(text: str) -> tuple[str, object]:
    """``max_speed_mm_s=100`` -> ('max_speed_mm_s', 100); values are TOML, bare words are strings."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise ValueError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return name.strip(), parsed


def set_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav planner set",
                                     description="Change planner parameters live (the thesis's control dialog).")
    parser.add_argument("assignments", nargs="+", metavar="KEY=VALUE",
                        help="e.g. obstacle_model=circles max_speed_mm_s=100 navigator=classical")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    try:
        change = dict(parse_assignment(a) for a in args.assignments)
    except ValueError as exc:
        print(f"fieldnav planner set: {exc}", file=sys.stderr)
        return 2
    with Bus("planner-set", BusOptions.from_args(args)) as bus:
        publisher = bus.publisher(bus.keys.params())
        time.sleep(SUBSCRIBER_SETTLE_S)
        publisher.put(ParamsChange(seq=publisher.next_seq(), stamp_ns=time.time_ns(), values=change))
    print(f"sent {change} on {bus.keys.params()}")
    return 0


SUBCOMMAND_HELP = ("also: fieldnav planner set KEY=VALUE ...: change parameters of a running planner live "
                   "(fieldnav planner set --help)")


def main(argv: list[str]) -> int:
    if argv and argv[0] == "set":
        return set_main(argv[1:])
    if "-h" in argv or "--help" in argv:   # the service's own help follows; it knows nothing of `set`
        print(SUBCOMMAND_HELP + "\n")
    from fieldnav.services.planner.service import main as service_main
    return service_main(argv)
