"""The one command-line program, ``fieldnav``: each subcommand lives in its own module.

Modules are imported only when their subcommand runs, so ``fieldnav --help`` is fast
and a service does not pay for the others' imports.
"""
from __future__ import annotations

import importlib
import sys

# subcommand -> (module:function taking argv and returning an exit code, one-line help)
SUBCOMMANDS = {
    "demo": ("fieldnav.apps.demo:main", "run the whole loop in emulation and write a run folder"),
    "up": ("fieldnav.apps.launcher:main", "start the processes of a topology file (deploy/*.toml)"),
    "router": ("fieldnav.services.router:main", "a Zenoh router for the other processes"),
    "field-emu": ("fieldnav.services.field_emu.service:main", "emulated field and overhead camera"),
    "camera": ("fieldnav.services.camera.service:main", "a real camera through OpenCV"),
    "robot-emu": ("fieldnav.services.robot_emu.service:main", "emulated robots (firmware C code in the loop)"),
    "vision": ("fieldnav.services.vision.main:main", "vision service, or `vision calibrate` (geometry and colours)"),
    "planner": ("fieldnav.services.planner.main:main", "planner service, or `planner set KEY=VALUE` to tune it live"),
    "radio": ("fieldnav.services.radio.main:main", "radio service, or `radio encode` to print a frame"),
    "firmware": ("fieldnav.services.robot_emu.feed_cli:main", "`firmware feed FILE|-`: run bytes through the parser"),
    "detect": ("fieldnav.services.vision.tools.detect:main", "detect robots, goal and obstacles in one image"),
    "scenario": ("fieldnav.apps.scenario:main", "run thesis experiments in the lockstep runner; report"),
    "bench": ("fieldnav.apps.bench:main", "benchmarks (vision, lockstep runner)"),
}


def usage() -> str:
    lines = ["usage: fieldnav <command> [options]   (fieldnav <command> --help for each)", "", "commands:"]
    lines += [f"  {name:<10} {help_text}" for name, (_, help_text) in SUBCOMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        print(f"fieldnav: unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    module_name, function_name = SUBCOMMANDS[name][0].split(":")
    function = getattr(importlib.import_module(module_name), function_name)
    try:
        return int(function(rest) or 0)
    except KeyboardInterrupt:
        return 130
