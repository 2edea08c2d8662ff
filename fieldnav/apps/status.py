"""``fieldnav status``: every process on the bus, whether it is alive, what it publishes and how fast.

Who is alive comes from the liveliness tokens every session declares (fieldnav/core/bus.py);
restarts and last errors from the launchers' ``up/<host>/status`` topic; which keys a
process publishes from that status (the topology's topics) or, for a process no
launcher supervises, from the topic table's rows for its role. Rates are measured here:
every key is heard for ``--window`` seconds and its samples counted.
"""
from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections import Counter

import msgspec
import zenoh

from fieldnav.core.bus import Bus, BusOptions, alive_fields
from fieldnav.core.keys import ALIVE
from fieldnav.core.keys import check_namespace
from fieldnav.core.messages import LauncherStatus, decoder
from fieldnav.core.topics import BY_NAME, OBSERVER, published_by, subscribed_by

DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
WINDOW_S = 2.0              # long enough to hear the launchers' 1 Hz status at least once
LIVELINESS_TIMEOUT_S = 1.0


def _relative(key: str, namespace: str) -> str:
    return key[len(namespace) + 1:] if namespace and key.startswith(namespace + "/") else key


def survey(bus: Bus, window_s: float = WINDOW_S) -> list[dict]:
    """One row per process heard of: alive, host, pid, restarts, last error, rate per key."""
    namespace = bus.keys.namespace
    counts: Counter[str] = Counter()
    first: dict[str, float] = {}
    last: dict[str, float] = {}
    launchers: dict[str, LauncherStatus] = {}
    status_topic = BY_NAME["up_status"]
    decode_status = decoder(LauncherStatus).decode
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        now = time.monotonic()
        with lock:
            counts[key] += 1
            first.setdefault(key, now)
            last[key] = now
        if status_topic.matches(_relative(key, namespace)):
            try:
                launchers[key] = decode_status(sample.payload.to_bytes())
            except (msgspec.DecodeError, msgspec.ValidationError):
                pass

    # One subscriber per stream an observer may hear (the topic table): on a secured bus the
    # access rules allow exactly these, and nothing wider such as `**`.
    subscribers = [bus.session.declare_subscriber(topic.key(namespace), on_sample)
                   for topic in subscribed_by(OBSERVER) if topic.reply is None]
    started = time.monotonic()
    tokens = []
    for reply in bus.session.liveliness().get(f"{namespace}/{ALIVE}/**" if namespace else f"{ALIVE}/**",
                                              timeout=LIVELINESS_TIMEOUT_S):
        if reply.ok is not None and str(reply.ok.key_expr) != bus.alive_key:
            fields = alive_fields(str(reply.ok.key_expr), namespace)
            if fields is not None:
                tokens.append(fields)
    time.sleep(max(0.0, window_s - (time.monotonic() - started)))
    elapsed_s = time.monotonic() - started
    for subscriber in subscribers:
        subscriber.undeclare()
    with lock:
        # Intervals between the samples heard, not samples per window: a 1 Hz key heard
        # twice in 1.5 s is 1 Hz, not 1.3.
        rates = {key: ((n - 1) / (last[key] - first[key]) if n > 1 and last[key] > first[key] else n / elapsed_s)
                 for key, n in counts.items()}

    rows: dict[tuple[str, str], dict] = {}
    for status in launchers.values():
        for p in status.processes:
            rows[(p.label, p.host)] = {
                "label": p.label, "role": p.role, "host": p.host, "pid": p.pid, "alive": False,
                "running": p.running, "restarts": p.restarts, "last_exit_code": p.last_exit_code,
                "last_error": p.last_error, "keys": list(p.keys), "launcher": status.host}
    supervised = {(r["host"], r["pid"]): r for r in list(rows.values())}
    for token in tokens:
        row = rows.get((token["label"], token["host"]))
        if row is None:
            keys = [t.key(namespace) for t in published_by(token["role"])]
            if token["role"] == "launcher":
                keys = [status_topic.key(namespace, host=token["host"])]
            row = rows[(token["label"], token["host"])] = {
                "label": token["label"], "role": token["role"], "host": token["host"], "pid": token["pid"],
                "alive": False, "running": None, "restarts": None, "last_exit_code": None, "last_error": "",
                "keys": keys, "launcher": None}
            # A second session of a supervised process (vision inline in field-emu): its launcher's word.
            host_process = supervised.get((token["host"], token["pid"]))
            if host_process is not None:
                row.update({k: host_process[k] for k in ("running", "restarts", "last_exit_code", "launcher")})
        if row["pid"] in (token["pid"], 0) or not row["alive"]:
            row["alive"] = True
            row["pid"] = token["pid"]
    for row in rows.values():
        row["rates_hz"] = {}
        for pattern in row.pop("keys"):
            heard = [k for k in rates if zenoh.KeyExpr(pattern).intersects(zenoh.KeyExpr(k))]
            for key in heard or [pattern]:
                row["rates_hz"][_relative(key, namespace)] = round(rates.get(key, 0.0), 1)
    return sorted(rows.values(), key=lambda r: (r["host"], r["role"] == "launcher", r["label"]))


def format_rows(rows: list[dict]) -> str:
    lines = [f"{'process':<18} {'host':<8} {'alive':<6} {'pid':>7} {'restarts':>8}  {'publishes':<36} last error"]
    for r in rows:
        rates = [f"{k} {hz:g} Hz" for k, hz in r["rates_hz"].items()] or ["-"]
        restarts = "-" if r["restarts"] is None else str(r["restarts"])
        alive = "yes" if r["alive"] else "NO"
        for i, rate in enumerate(rates):
            if i == 0:
                lines.append(f"{r['label']:<18} {r['host']:<8} {alive:<6} {r['pid']:>7} {restarts:>8}  "
                             f"{rate:<36} {r['last_error'] or '-'}")
            else:
                lines.append(f"{'':<18} {'':<8} {'':<6} {'':>7} {'':>8}  {rate}")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav status", description=__doc__.splitlines()[0])
    parser.add_argument("--connect", default=DEFAULT_CONNECT, metavar="ENDPOINT",
                        help=f"the router to ask (default {DEFAULT_CONNECT})")
    parser.add_argument("--ns", default="", metavar="NAME", help="the namespace of the system to list")
    parser.add_argument("--credentials", metavar="DIR",
                        help="on a secured bus: the topology's keys folder (status listens as the observer role)")
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    parser.add_argument("--window", type=float, default=WINDOW_S, metavar="S",
                        help=f"seconds to count each key's samples (default {WINDOW_S:g})")
    args = parser.parse_args(argv)
    try:
        namespace = check_namespace(args.ns)
    except ValueError as exc:
        print(f"fieldnav status: --ns: {exc}", file=sys.stderr)
        return 2
    try:
        options = BusOptions(connect=[args.connect], mode="client", namespace=namespace,
                             role=OBSERVER if args.credentials else None, keys_dir=args.credentials)
        with Bus("status", options) as bus:
            rows = survey(bus, max(0.2, args.window))
    except RuntimeError:
        print(f"fieldnav status: nothing answers at {args.connect} (no router there?)", file=sys.stderr)
        return 1
    if not rows:
        print(f"fieldnav status: nothing answers at {args.connect} (namespace {namespace or '(none)'})",
              file=sys.stderr)
        return 1
    print(json.dumps(rows, indent=2) if args.json else format_rows(rows))
    return 0
