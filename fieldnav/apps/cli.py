"""The one command-line program, ``fieldnav``: each subcommand lives in its own module.

The services' subcommands come from the process table (fieldnav/core/processes.py);
the tools' are listed here. Modules are imported only when their subcommand runs, so
``fieldnav --help`` is fast and a service does not pay for the others' imports.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import os
import re
import sys

from fieldnav.core.processes import PROCESS_KINDS

# Subcommands beyond the services: name -> (module:function taking argv and returning an exit code, help)
TOOLS = {
    "demo": ("fieldnav.apps.demo:main", "run the whole loop in emulation and write a run folder"),
    "up": ("fieldnav.apps.launcher:main", "start the processes of a topology file (deploy/*.toml)"),
    "status": ("fieldnav.apps.status:main", "list the processes on the bus: alive, topic rates, restarts"),
    "firmware": ("fieldnav.services.robot_emu.feed_cli:main", "`firmware feed FILE|-`: run bytes through the parser"),
    "detect": ("fieldnav.services.vision.tools.detect:main", "detect robots, goal and obstacles in one image"),
    "scenario": ("fieldnav.apps.scenario:main", "run thesis experiments in the lockstep runner; report"),
    "bench": ("fieldnav.apps.bench:main", "benchmarks (vision, lockstep, render, planner, emulator)"),
    "keys": ("fieldnav.apps.keys:main", "`keys init DIR`: CA, per-role certificates and passwords for a secured bus"),
    "record": ("fieldnav.apps.record:main", "record the bus to an MCAP file"),
    "replay": ("fieldnav.apps.replay:main", "put an MCAP recording back on the bus"),
    "foxglove": ("fieldnav.apps.foxglove_bridge:main", "show the live bus in Foxglove (WebSocket)"),
    "runfolder": ("fieldnav.apps.runfolder_cli:main", "make a run folder (movie, plots, summary) from a recording"),
}

# What a service's subcommand does besides running the service.
_SERVICE_EXTRAS = {
    "vision": ", or `vision calibrate` (geometry and colours)",
    "planner": ", or `planner set KEY=VALUE` to tune it live",
    "radio": ", or `radio encode` to print a frame",
}

SUBCOMMANDS = {
    **{k.name: (k.entry, k.summary + _SERVICE_EXTRAS.get(k.name, "")) for k in PROCESS_KINDS},
    **TOOLS,
}


def usage() -> str:
    lines = ["usage: fieldnav <command> [options]   (fieldnav <command> --help for each)", "", "commands:"]
    lines += [f"  {name:<10} {help_text}" for name, (_, help_text) in SUBCOMMANDS.items()]
    return "\n".join(lines)


def version() -> str:
    from importlib.metadata import PackageNotFoundError, version as package_version
    try:
        return package_version("fieldnav")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _one_line_error(parser: argparse.ArgumentParser, message: str) -> None:
    """argparse's errors as one line naming the program and the problem (no usage block)."""
    parser.exit(2, f"{parser.prog}: error: {message} (see {parser.prog} --help)\n")


def _run(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0
    if argv[0] == "--version":
        print(f"fieldnav {version()}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        print(f"fieldnav: unknown command {name!r} (fieldnav --help lists them)", file=sys.stderr)
        return 2
    argparse.ArgumentParser.error = _one_line_error
    module_name, function_name = SUBCOMMANDS[name][0].split(":")
    function = getattr(importlib.import_module(module_name), function_name)
    try:
        return int(function(rest) or 0)
    except RuntimeError as exc:   # e.g. no Zenoh session (BusError): an unreachable router, refused credentials
        print(f"fieldnav {name}: {_plain(str(exc), name)}", file=sys.stderr)
        return 1


def _plain(message: str, name: str) -> str:
    """One line for a person: without zenoh's Rust source location or a repeated service name."""
    message = re.sub(r"\s+at /\S+\.rs:\d+\.?", "", message).strip()
    message = message.split("\n")[0]
    return re.sub(rf"^{re.escape(name)}(:[\w.-]+)?:\s*", "", message)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        code = _run(argv)
        sys.stdout.flush()
    except KeyboardInterrupt:
        code = 130
    except BrokenPipeError:
        # The reader went away (`fieldnav -h | head -1`): not an error of ours. Point stdout
        # at /dev/null so the interpreter's own flush at exit does not complain again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = 0
    bus = sys.modules.get("fieldnav.core.bus")
    if bus is not None and bus.sessions_left_open():   # a stalled Zenoh close: do not wait on it at exit
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
