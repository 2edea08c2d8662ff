"""``fieldnav bench console``: the loop's capture->serial latency with the console streaming vs without.

Runs the demo topology twice on free ports: once without its console entry, once with
the console and a page's worth of streaming (a WebSocket client that reads every frame
and state message, as an open page does). Latency is the radio's own measure on every
command's first transmission: ``sent_ns - stamp_ns`` of ``radio/<link>/tx`` (camera
capture to bytes on the serial port; the radio's repeats of a command against loss,
half-way to the next, are not the loop's latency). The two runs share the machine with whatever else runs on it, so
compare them within one invocation.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import socket
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stream(url: str, stop: threading.Event, counts: dict) -> None:
    from websockets.sync.client import connect

    with connect(url.replace("http://", "ws://") + "ws", max_size=None) as ws:
        while not stop.is_set():
            try:
                message = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            counts["frames" if isinstance(message, bytes) else "states"] += 1


def run_once(topology_path: Path, with_console: bool, warmup_s: float, seconds: float) -> dict:
    from fieldnav.apps.launcher import Launcher
    from fieldnav.core.bus import Bus, BusOptions
    from fieldnav.core.messages import RadioTx
    from fieldnav.core.topology import load_topology

    topology = load_topology(topology_path)
    processes = tuple(p for p in topology.processes if with_console or p.service != "console")
    topology = dataclasses.replace(topology, router=f"tcp/127.0.0.1:{_free_port()}", processes=processes)
    latencies: list[float] = []
    counts = {"frames": 0, "states": 0}
    measuring = threading.Event()

    sent_before: set[int] = set()   # stamps of the frames whose commands went out already

    def on_tx(key: str, tx: RadioTx) -> None:
        if tx.stamp_ns in sent_before:
            return
        sent_before.add(tx.stamp_ns)
        if measuring.is_set() and tx.sent_ns and tx.stamp_ns:
            latencies.append((tx.sent_ns - tx.stamp_ns) / 1e6)

    with tempfile.TemporaryDirectory(prefix="bench-console-") as run_dir, \
            Launcher(topology, Path(run_dir), echo=False) as launcher, \
            Bus("bench-console", BusOptions(connect=[topology.router], mode="client")) as bus:
        bus.subscribe(bus.keys.radio_tx("*"), on_tx)
        stop = threading.Event()
        streamer = None
        if with_console:
            url_file = Path(run_dir) / "console" / "console.url"
            deadline = time.monotonic() + 30
            while not url_file.exists() and time.monotonic() < deadline:
                time.sleep(0.1)
            if not url_file.exists():
                raise RuntimeError("the console never wrote its URL")
            streamer = threading.Thread(target=_stream, args=(url_file.read_text().strip(), stop, counts), daemon=True)
            streamer.start()
        time.sleep(warmup_s)
        measuring.set()
        time.sleep(seconds)
        measuring.clear()
        stop.set()
        if streamer is not None:
            streamer.join(timeout=2)
        failures = list(launcher.failures)
    lat = np.array(latencies) if latencies else np.array([np.nan])
    return {"benchmark": "console", "console": "streaming" if with_console else "none",
            "packets": len(latencies), "median_ms": round(float(np.median(lat)), 2),
            "p99_ms": round(float(np.percentile(lat, 99)), 2), "frames_streamed": counts["frames"],
            "failures": failures}


def main(argv: list[str]) -> int:
    from fieldnav.apps.demo import default_topology_path

    parser = argparse.ArgumentParser(prog="fieldnav bench console", description=__doc__.splitlines()[0])
    parser.add_argument("--topology", help="topology file with a console entry (default: the packaged demo)")
    parser.add_argument("--warmup", type=float, default=4.0, help="seconds before measuring (default 4)")
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds measured per run (default 10)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    path = Path(args.topology) if args.topology else default_topology_path()
    rows = [run_once(path, with_console, args.warmup, args.seconds) for with_console in (False, True)]
    for row in rows:
        if args.json:
            print(json.dumps(row))
        else:
            print(f"capture->serial, console {row['console']:<9}: median {row['median_ms']} ms, p99 {row['p99_ms']} ms "
                  f"over {row['packets']} commands" + (f" ({row['frames_streamed']} frames streamed)"
                                                      if row["console"] != "none" else ""))
        if row["failures"]:
            print(f"fieldnav bench console: {'; '.join(row['failures'])}", file=sys.stderr)
    return 1 if any(r["failures"] for r in rows) else 0
