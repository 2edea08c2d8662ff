"""``fieldnav record``: every stream of the topic table (or those given) to an MCAP file.

Stops at Ctrl-C, SIGTERM or ``--duration``, leaving an indexed file; a SIGKILL leaves one
readable up to its last complete chunk (fieldnav/records/mcapfile.py). Camera frames
are kept as JPEG (``--exact-frames`` keeps the raw pixels, ~0.9 MB a frame).
"""
from __future__ import annotations

import argparse
import queue
import sys
import time
from pathlib import Path

import zenoh

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments, resolve_mode
from fieldnav.core.lifecycle import setup_logging, stop_event_on_signals
from fieldnav.core.topics import UnknownTopic
from fieldnav.records.mcapfile import CHUNK_BYTES, RecordingWriter, resolve_keys

QUEUE_LIMIT = 2000        # samples waiting for the writer; past this they are counted as lost
PROGRESS_PERIOD_S = 5.0


def parse_meta(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--meta: expected NAME=VALUE, got {item!r}")
        out[name] = value
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav record", description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, metavar="FILE.mcap", help="the recording to write")
    parser.add_argument("--keys", nargs="+", metavar="PATTERN",
                        help="topic names (poses, cmd, ...) or keys (robot/1/cmd, robot/*/trace); default: every stream")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after this many seconds")
    parser.add_argument("--exact-frames", action="store_true", help="keep camera frames' raw pixels, not a JPEG")
    parser.add_argument("--no-views", action="store_true",
                        help="only the exact msgpack channels, no Foxglove JSON/image/scene views")
    parser.add_argument("--chunk-kb", type=int, default=CHUNK_BYTES // 1024,
                        help=f"MCAP chunk size in KiB (default {CHUNK_BYTES // 1024}): what a SIGKILL can lose")
    parser.add_argument("--meta", action="append", default=[], metavar="NAME=VALUE",
                        help="a metadata entry for the file (repeatable), e.g. scene=scenes/demo.toml")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging("record")
    try:
        keys = resolve_keys(args.keys, args.ns)
        meta = parse_meta(args.meta)
    except (UnknownTopic, ValueError) as exc:
        log.error("%s", exc)
        return 2
    stop = stop_event_on_signals()
    samples: queue.Queue[tuple[str, bytes, int]] = queue.Queue(maxsize=QUEUE_LIMIT)
    lost = 0

    def on_sample(sample: zenoh.Sample) -> None:
        nonlocal lost
        try:
            samples.put_nowait((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))
        except queue.Full:
            lost += 1

    try:
        writer = RecordingWriter(Path(args.out), args.ns, foxglove_views=not args.no_views,
                                 exact_frames=args.exact_frames, chunk_bytes=args.chunk_kb * 1024, metadata=meta)
    except OSError as exc:
        log.error("cannot write %s: %s", args.out, exc.strerror or exc)
        return 2
    bad = 0
    started = time.monotonic()
    try:
        with Bus("record", BusOptions.from_args(args)) as bus:
            subscribers = [bus.session.declare_subscriber(k, on_sample) for k in keys]
            log.info("recording %s to %s", ", ".join(keys), args.out)
            next_progress = started + PROGRESS_PERIOD_S
            while not stop.is_set():
                if args.duration is not None and time.monotonic() - started >= args.duration:
                    break
                try:
                    key, data, heard_ns = samples.get(timeout=0.1)
                except queue.Empty:
                    continue
                try:
                    writer.write(key, data, heard_ns)
                except Exception as exc:   # one undecodable sample must not end the recording
                    bad += 1
                    if bad == 1:
                        log.warning("skipped a sample on %s: %s", key, exc)
                if time.monotonic() >= next_progress:
                    log.info("%d messages, %d lost, %.1f MB in", sum(writer.counts.values()), lost, writer.bytes_in / 1e6)
                    next_progress += PROGRESS_PERIOD_S
            for sub in subscribers:
                sub.undeclare()
            while True:      # what was already heard goes in too
                try:
                    key, data, heard_ns = samples.get_nowait()
                except queue.Empty:
                    break
                try:
                    writer.write(key, data, heard_ns)
                except Exception:
                    bad += 1
    except RuntimeError as exc:
        log.error("%s", exc)
        writer.close()
        return 2
    finally:
        writer.close()
    size = Path(args.out).stat().st_size
    elapsed = time.monotonic() - started
    counts = ", ".join(f"{k} {n}" for k, n in sorted(writer.counts.items()))
    print(f"record: {args.out}: {sum(writer.counts.values())} messages in {elapsed:.1f} s, "
          f"{size / 1e6:.2f} MB ({size / 1e6 / max(elapsed, 1e-9) * 60:.1f} MB/min); lost {lost}, "
          f"undecodable {bad}; {counts}", file=sys.stderr)
    return 0
