"""How every fieldnav process starts and stops: logging, and SIGINT/SIGTERM as a stop request.

A service's main loop waits on the returned event instead of sleeping, so a stop
request ends it within one loop period and its Zenoh session is closed on the way out.
A process that does not stop can be asked where it is: SIGUSR1 writes every thread's
stack to its log (``faulthandler``, which answers even while Python code cannot run).
"""
from __future__ import annotations

import argparse
import faulthandler
import logging
import signal
import sys
import threading


def setup_logging(service: str, verbose: bool = False) -> logging.Logger:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format=f"%(asctime)s.%(msecs)03d {service} %(levelname)s %(message)s",
        datefmt="%H:%M:%S",
        stream=sys.stderr,
    )
    faulthandler.register(signal.SIGUSR1, file=sys.stderr, all_threads=True)
    return logging.getLogger(f"fieldnav.{service}")


def stop_event_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM (the launcher stops children with SIGTERM)."""
    stop = threading.Event()

    def request_stop(signum, _frame):
        stop.set()

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    return stop


def robot_id_list(text: str) -> list[int]:
    """argparse type of ``--robots``: ``1,2,3`` -> [1, 2, 3]; ``1-4,7`` -> [1, 2, 3, 4, 7]."""
    ids = []
    try:
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            first, _, last = part.partition("-")
            ids += list(range(int(first), int(last) + 1)) if last else [int(first)]
    except ValueError:
        ids = []
    if not ids or any(not 0 <= i <= 250 for i in ids) or len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"expected comma-separated robot ids 0-250 (or ranges) such as 1,2,3 or 1-11; "
                                         f"got {text!r}")
    return ids


def add_robots_argument(parser: argparse.ArgumentParser, help_text: str) -> None:
    parser.add_argument("--robots", type=robot_id_list, default=[1], metavar="ID,ID,...", help=help_text)
