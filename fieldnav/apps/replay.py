"""``fieldnav replay``: a recording's messages back on the bus, as they were recorded.

The exact msgpack bytes (the recorded ``seq`` and stamps) at the recorded pace, scaled by
``--speed``; ``--restamp`` shifts every stamp so the first message reads as now (the
services drop stale inputs by their stamp). Frames recorded as JPEG go out as the raw
BGR the services expect. Exits 0 at the end of the recording (``--loop``: never).
"""
from __future__ import annotations

import argparse
import sys
import time

import msgspec

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments, resolve_mode
from fieldnav.core.lifecycle import setup_logging, stop_event_on_signals
from fieldnav.core.messages import CameraFrame, encode
from fieldnav.core.topics import topic_of
from fieldnav.records.mcapfile import Recorded, RecordingError, read
from fieldnav.records.views import as_bgr8_frame

PROGRESS_PERIOD_S = 1.0
TIME_FIELDS = ("stamp_ns", "sent_ns")     # the wall-clock fields a restamp moves together


def outgoing(message: Recorded, shift_ns: int | None) -> bytes:
    """The bytes to put on the bus: the recorded ones, unless they must change."""
    decoded = None
    if topic_of(message.key).message is CameraFrame:
        frame = message.decode()
        if frame.encoding != "bgr8":
            decoded = as_bgr8_frame(frame)
    if shift_ns is not None:
        decoded = decoded or message.decode()
        changes = {f: getattr(decoded, f) + shift_ns for f in TIME_FIELDS
                   if getattr(decoded, f, 0)}
        decoded = msgspec.structs.replace(decoded, **changes)
    return message.data if decoded is None else encode(decoded)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav replay", description=__doc__.splitlines()[0])
    parser.add_argument("recording", metavar="FILE.mcap")
    parser.add_argument("--speed", type=float, default=1.0, help="time scale (2: twice as fast; 0: as fast as possible)")
    parser.add_argument("--keys", nargs="+", metavar="PATTERN",
                        help="only these topic names (poses, cmd, ...), keys or globs (robot/*/cmd)")
    parser.add_argument("--loop", action="store_true", help="start again at the end, until stopped")
    parser.add_argument("--restamp", action="store_true", help="rewrite stamps so the recording starts now")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging("replay")
    if args.speed < 0:
        log.error("--speed: expected a number >= 0, got %g", args.speed)
        return 2
    try:
        recording = read(args.recording, args.keys)
    except RecordingError as exc:
        log.error("%s", exc)
        return 2
    messages = recording.messages
    if not messages:
        log.error("%s: no messages%s", args.recording, " matching --keys" if args.keys else "")
        return 2
    if not recording.complete:
        log.warning("%s has no index (its recorder was killed): replaying the %d messages before the torn end",
                    args.recording, len(messages))
    stop = stop_event_on_signals()
    prefix = f"{args.ns}/" if args.ns else ""
    first_ns, last_ns = messages[0].log_time_ns, messages[-1].log_time_ns
    sent = 0
    with Bus("replay", BusOptions.from_args(args)) as bus:
        publishers = {key: bus.session.declare_publisher(prefix + key) for key in recording.keys()}
        time.sleep(0.5)    # let the router learn of the publishers before the first sample
        rounds = 0
        while not stop.is_set():
            start_wall = time.monotonic()
            shift = time.time_ns() - first_ns if args.restamp else None
            next_progress = start_wall
            for message in messages:
                if stop.is_set():
                    break
                if args.speed > 0:
                    due = start_wall + (message.log_time_ns - first_ns) / 1e9 / args.speed
                    wait = due - time.monotonic()
                    if wait > 0 and stop.wait(wait):
                        break
                publishers[message.key].put(outgoing(message, shift))
                sent += 1
                now = time.monotonic()
                if now >= next_progress:
                    print(f"replay: {(message.log_time_ns - first_ns) / 1e9:6.1f} / {(last_ns - first_ns) / 1e9:.1f} s, "
                          f"{sent} messages", file=sys.stderr, flush=True)
                    next_progress = now + PROGRESS_PERIOD_S
            rounds += 1
            if not args.loop:
                break
        time.sleep(0.2)    # the last samples leave the session before it closes
        for publisher in publishers.values():
            publisher.undeclare()
    print(f"replay: {args.recording}: {sent} messages in {rounds} round(s)", file=sys.stderr)
    return 0
