"""``fieldnav console``: the operator console, a web page on the bus (thesis 3.6.1.2).

    fieldnav console --connect tcp/127.0.0.1:7447 --http 127.0.0.1:8080

Serves the page on loopback by default; binding any other address needs ``--token``
(the page is then opened with ``?token=...``). Camera view with the controller's
overlay, the field map, each robot's panel and plots, Stop/Resume, goals by clicking
the map, the navigator, the planner's and vision's parameters, captures to files; the
cameras' start, stop and source and each radio's serial port and baud (queries the
devices answer); which processes are alive, from their liveliness tokens.
"""
from __future__ import annotations

import argparse
import ipaddress
import socket
import sys
from pathlib import Path

from fieldnav.core.bus import BusOptions, add_bus_arguments, resolve_mode
from fieldnav.core.lifecycle import setup_logging

DEFAULT_HTTP = "127.0.0.1:8080"


def parse_http(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    try:
        if not sep or not host:
            raise ValueError
        number = int(port)
        if not 0 <= number <= 65535:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT such as {DEFAULT_HTTP}, got {text!r}") from None
    return host.strip("[]"), number


def parse_link(text: str) -> tuple[str, dict]:
    """``radio0=/dev/ttyUSB0@9600`` -> ("radio0", {"port": "/dev/ttyUSB0", "baud": 9600})."""
    name, _, rest = text.partition("=")
    port, _, baud = rest.rpartition("@")
    try:
        if not name or not port:
            raise ValueError
        return name, {"port": port, "baud": int(baud)}
    except ValueError:
        raise argparse.ArgumentTypeError(f"--link: expected NAME=PORT@BAUD, got {text!r}") from None


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav console", description=__doc__.splitlines()[0])
    parser.add_argument("--http", type=parse_http, default=parse_http(DEFAULT_HTTP), metavar="HOST:PORT",
                        help=f"where the page is served (default {DEFAULT_HTTP}; port 0 picks a free one)")
    parser.add_argument("--token", help="required on every request; needed to bind other than loopback")
    parser.add_argument("--run-dir", default="console-run", help="capture files go here (default ./console-run)")
    parser.add_argument("--link", type=parse_link, action="append", default=[], metavar="NAME=PORT@BAUD",
                        help="a radio link's serial options, shown until its radio answers "
                             "(repeatable; the launcher passes them)")
    parser.add_argument("--fps", type=float, default=10.0, help="the camera's rate, for movies (default 10)")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging("console")
    host, port = args.http
    if not is_loopback(host) and not args.token:
        print(f"fieldnav console: binding {host} (not loopback) needs --token (or token = \"...\" in the "
              f"topology's console entry)", file=sys.stderr)
        return 2
    try:
        sock = socket.create_server((host, port), family=socket.AF_INET6 if ":" in host else socket.AF_INET)
    except OSError as exc:
        print(f"fieldnav console: cannot serve on {host}:{port}: {exc.strerror or exc}", file=sys.stderr)
        return 2

    import uvicorn

    from fieldnav.services.console.app import Settings, build_app
    from fieldnav.services.console.capture import Capture
    from fieldnav.services.console.core import ConsoleCore
    from fieldnav.services.planner.params import load_params

    defaults = load_params()
    core = ConsoleCore(BusOptions.from_args(args), sensor_range_mm=defaults.sensor_range_mm,
                       sensor_half_angle_rad=defaults.sensor_half_angle_rad)
    capture = Capture(Path(args.run_dir), args.fps)
    try:
        core.open()
    except RuntimeError as exc:
        sock.close()
        print(f"fieldnav console: {exc}", file=sys.stderr)
        return 2
    try:
        app = build_app(core, capture, Settings(links=dict(args.link), token=args.token, fps=args.fps))
        bound = sock.getsockname()
        url = f"http://{host if ':' not in host else f'[{host}]'}:{bound[1]}/"
        log.info("console at %s%s (capture files in %s)", url, "?token=..." if args.token else "", args.run_dir)
        Path(args.run_dir).mkdir(parents=True, exist_ok=True)
        (Path(args.run_dir) / "console.url").write_text(url + "\n")
        # uvicorn turns SIGINT/SIGTERM into a shutdown; open pages get 1 s to close.
        config = uvicorn.Config(app, log_level="warning", lifespan="on", ws="websockets-sansio",
                                timeout_graceful_shutdown=1)
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        capture.close()
        core.close()
        sock.close()
    log.info("stopped")
    return 0
