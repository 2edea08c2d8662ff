"""``fieldnav planner``: the planner service, or ``fieldnav planner set KEY=VALUE ...`` to tune it live."""
from __future__ import annotations

from fieldnav.core.control import parse_assignment, set_command

__all__ = ["main", "parse_assignment", "set_main"]


def set_main(argv: list[str]) -> int:
    """Ask the planner for a change on ``params/planner`` and print its answer."""
    return set_command(argv, service="planner", topic="params",
                       example="obstacle_model=circles max_speed_mm_s=100 navigator=classical")


SUBCOMMAND_HELP = ("also: fieldnav planner set KEY=VALUE ...: change parameters of a running planner live "
                   "(fieldnav planner set --help)")


def main(argv: list[str]) -> int:
    if argv and argv[0] == "set":
        return set_main(argv[1:])
    if "-h" in argv or "--help" in argv:   # the service's own help follows; it knows nothing of `set`
        print(SUBCOMMAND_HELP + "\n")
    from fieldnav.services.planner.service import main as service_main
    return service_main(argv)
