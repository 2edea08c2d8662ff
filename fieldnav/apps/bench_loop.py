"""``fieldnav bench loop``: where the loop's time goes, per hop, frame capture to serial bytes.

Runs the demo topology (router, robot emulator, field emulator with vision inline,
planner, radio, console) with the launcher on a free port, once per configuration,
and listens from its own session. Every hop is measured from stamps the messages
carry (docs/latency.md), all wall clock on one machine:

    capture_to_vision   FieldPoses.vision_in_ns - stamp_ns: the frame in vision's hands
                        (inline: rendered; separate: also over the bus and decoded)
    vision              FieldPoses.published_ns - vision_in_ns: detection
    poses_to_planner    WheelCommand.poses_in_ns - FieldPoses.published_ns: poses over the bus
    planner             WheelCommand.published_ns - poses_in_ns: wake-up and decision
    cmd_to_radio        RadioTx.received_ns - WheelCommand.published_ns: command over the bus
    radio               RadioTx.sent_ns - received_ns: wake-up, framing, write()
    capture_to_serial   RadioTx.sent_ns - stamp_ns, first transmission of each command

The configurations run one after the other in the same invocation, so they compare
on the same (possibly busy) machine: ``plain`` is the loop as it was before the
latency work (vision a process of its own, no real-time priorities, and
FIELDNAV_LOOP=plain in every child's environment), ``fast`` the topology as it is.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from fieldnav.core.bus import ENV_LOOP, Bus, BusOptions
from fieldnav.core.messages import FieldPoses, RadioTx, WheelCommand
from fieldnav.core.processes import inline_vision
from fieldnav.core.topology import Process, Topology, TopologyError, load_topology

# Robots -> packaged topology; the scene and the vision configuration come with it.
TOPOLOGIES = {1: "demo.toml", 3: "three-robots.toml"}
CONFIGURATIONS = ("plain", "fast")
WARMUP_S = 3.0                # the first seconds (sessions, routes, first frames) are not measured
# A window with no command sent (a loaded machine's loop slower than the radio's stale
# limit for a while) goes on, up to this many times as long: a hop with no sample says nothing.
EXTEND_UP_TO = 3
STARTUP_TIMEOUT_S = 30.0
HOPS = ("capture_to_vision", "vision", "poses_to_planner", "planner", "cmd_to_radio", "radio", "capture_to_serial")


def topology_path(robots: int) -> Path:
    from importlib import resources
    return Path(str(resources.files("fieldnav.deploy").joinpath(TOPOLOGIES[robots])))


def configuration_env(name: str) -> dict:
    """The environment that selects a configuration in every child (fieldnav/core/bus.py)."""
    return {ENV_LOOP: name}


def plain_topology(topology: Topology) -> Topology:
    """The loop before docs/latency.md's work: vision separate, ordinary scheduling, idle cores halting."""
    topology = separate_vision(topology)
    return dataclasses.replace(topology, keep_cores_awake=False,
                               processes=tuple(dataclasses.replace(p, realtime_priority=0) for p in topology.processes))


def separate_vision(topology: Topology) -> Topology:
    """The same topology with vision a process of its own beside each capture process
    that ran it inline (the loop before docs/latency.md's work)."""
    processes: list[Process] = []
    for p in topology.processes:
        if not inline_vision(p):
            processes.append(p)
            continue
        processes.append(dataclasses.replace(p, options={**p.options, "inline_vision": False}))
        vision_options = {k: p.options[k] for k in ("cam", "config") if k in p.options}
        processes.append(Process("vision", p.host, vision_options, f"{p.where} (vision, separate)"))
    return dataclasses.replace(topology, processes=tuple(processes))


class Stamps:
    """What this process hears, by frame stamp."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.poses: dict[int, FieldPoses] = {}
        self.commands: dict[tuple[int, int], WheelCommand] = {}   # (stamp_ns, robot id): first heard
        self.sent: dict[int, RadioTx] = {}                         # stamp_ns: first transmission
        self.since_ns = 0

    def on_poses(self, _key: str, poses: FieldPoses) -> None:
        with self._lock:
            if poses.stamp_ns >= self.since_ns:
                self.poses.setdefault(poses.stamp_ns, poses)

    def on_cmd(self, _key: str, command: WheelCommand) -> None:
        with self._lock:
            if command.stamp_ns >= self.since_ns:
                self.commands.setdefault((command.stamp_ns, command.robot_id), command)

    def on_tx(self, _key: str, tx: RadioTx) -> None:
        with self._lock:
            if tx.stamp_ns >= self.since_ns:
                self.sent.setdefault(tx.stamp_ns, tx)

    def clear(self) -> None:
        with self._lock:
            self.poses.clear(), self.commands.clear(), self.sent.clear()

    def _chain(self, stamp: int, tx: RadioTx) -> tuple[FieldPoses, WheelCommand, int] | None:
        """The poses, the command and the radio's hearing of it for one transmission,
        if every stamp on the way is there (the hops then add up to capture_to_serial)."""
        poses = self.poses.get(stamp)
        if poses is None or not poses.vision_in_ns or not poses.published_ns:
            return None
        for i, rid in enumerate(tx.robot_ids):
            command = self.commands.get((stamp, rid))
            received = tx.received_ns[i] if i < len(tx.received_ns) else 0
            if command is not None and command.poses_in_ns and command.published_ns and received:
                return poses, command, received
        return None

    def hops_ms(self) -> dict[str, np.ndarray]:
        with self._lock:
            hops: dict[str, list[float]] = {h: [] for h in HOPS}
            for stamp, tx in self.sent.items():
                hops["capture_to_serial"].append((tx.sent_ns - stamp) / 1e6)
                chain = self._chain(stamp, tx)
                if chain is None:
                    continue
                poses, command, received = chain
                hops["capture_to_vision"].append((poses.vision_in_ns - stamp) / 1e6)
                hops["vision"].append((poses.published_ns - poses.vision_in_ns) / 1e6)
                hops["poses_to_planner"].append((command.poses_in_ns - poses.published_ns) / 1e6)
                hops["planner"].append((command.published_ns - command.poses_in_ns) / 1e6)
                hops["cmd_to_radio"].append((received - command.published_ns) / 1e6)
                hops["radio"].append((tx.sent_ns - received) / 1e6)
        return {h: np.array(v) for h, v in hops.items()}


def summarise(values: np.ndarray) -> dict:
    if not values.size:
        return {"samples": 0, "p50_ms": None, "p99_ms": None, "max_ms": None}
    return {"samples": int(values.size), "p50_ms": round(float(np.percentile(values, 50)), 2),
            "p99_ms": round(float(np.percentile(values, 99)), 2), "max_ms": round(float(values.max()), 2)}


def run_configuration(name: str, robots: int, fps: float, seconds: float, run_dir: Path,
                      baud: int | None = None, radio_max_hz: float | None = None) -> dict:
    from fieldnav.apps.demo import free_tcp_port
    from fieldnav.apps.launcher import Launcher

    topology = load_topology(topology_path(robots))
    if name == "plain":
        topology = plain_topology(topology)
    topology = dataclasses.replace(topology, router=f"tcp/127.0.0.1:{free_tcp_port()}",
                                   rates=dataclasses.replace(topology.rates, camera_fps=fps,
                                                             radio_max_hz=radio_max_hz or topology.rates.radio_max_hz))
    if baud:
        topology = dataclasses.replace(topology, links={k: dataclasses.replace(v, baud=baud)
                                                        for k, v in topology.links.items()})
    stamps = Stamps()
    with Launcher(topology, run_dir, echo=False, extra_env=configuration_env(name)) as launcher, \
            Bus("bench-loop", BusOptions(connect=[topology.router], mode="client",
                                         namespace=topology.namespace)) as bus:
        keys = bus.keys
        bus.subscribe(keys.poses(), stamps.on_poses)
        bus.subscribe(keys.cmd("*"), stamps.on_cmd)
        bus.subscribe(keys.radio_tx("*"), stamps.on_tx)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not stamps.sent:
            if launcher.check() or time.monotonic() > deadline:
                raise RuntimeError(f"{name}: no bytes on the serial port within {STARTUP_TIMEOUT_S:g} s "
                                   f"({'; '.join(launcher.failures) or 'no process failed'}; logs in {run_dir})")
            time.sleep(0.1)
        time.sleep(WARMUP_S)
        stamps.since_ns = time.time_ns()
        stamps.clear()
        start = time.monotonic()
        end, last = start + seconds, start + EXTEND_UP_TO * seconds
        while time.monotonic() < end or (not stamps.sent and time.monotonic() < last):
            if launcher.check():
                raise RuntimeError(f"{name}: {'; '.join(launcher.failures)}")
            time.sleep(0.1)
        measured_s = time.monotonic() - start
        hops = stamps.hops_ms()
    return {"configuration": name, "robots": robots, "fps": fps, "seconds": round(measured_s, 1),
            "load_average": [round(v, 2) for v in os.getloadavg()],
            "baud": next(iter(topology.links.values())).baud, "radio_max_hz": topology.rates.radio_max_hz,
            "processes": len(launcher.children),
            "hops": {h: summarise(v) for h, v in hops.items()}}


def print_table(rows: list[dict]) -> None:
    print(f"{'configuration':<14} {'hop':<20} {'samples':>8} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8}")
    for row in rows:
        for hop in HOPS:
            s = row["hops"][hop]
            cells = [f"{s[k]:>8.2f}" if s[k] is not None else f"{'-':>8}" for k in ("p50_ms", "p99_ms", "max_ms")]
            print(f"{row['configuration']:<14} {hop:<20} {s['samples']:>8} {' '.join(cells)}")
    r = rows[0]
    processes = ", ".join(f"{row['configuration']} {row['processes']}" for row in rows)
    measured = ", ".join(f"{row['configuration']} {row['seconds']:g} s" for row in rows)
    print(f"({r['robots']} robot(s), {r['fps']:g} fps, processes: {processes}; {r['baud']} baud, radio at most "
          f"{r['radio_max_hz']:g} frames/s; measured: {measured}; load average "
          f"after each: {'; '.join(' '.join(f'{v:g}' for v in row['load_average']) for row in rows)})")


def positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav bench loop", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--fps", type=positive, default=10.0, help="camera frames per second")
    parser.add_argument("--robots", type=int, default=1, choices=sorted(TOPOLOGIES),
                        help="robots (deploy/demo.toml for 1, deploy/three-robots.toml for 3)")
    parser.add_argument("--seconds", type=positive, default=20.0,
                        help=f"measured seconds per configuration (up to {EXTEND_UP_TO} times as long while nothing is sent)")
    parser.add_argument("--configurations", default=",".join(CONFIGURATIONS),
                        help=f"which to run, comma separated ({', '.join(CONFIGURATIONS)})")
    parser.add_argument("--baud", type=int, default=None,
                        help="serial speed of the link (default: the topology's, 9600: 16.7 ms per frame on the air)")
    parser.add_argument("--radio-max-hz", type=positive, default=None,
                        help="radio frames per second at most (default: the topology's)")
    parser.add_argument("--json", action="store_true", help="one JSON object per configuration")
    args = parser.parse_args(argv)
    chosen = [c.strip() for c in args.configurations.split(",") if c.strip()]
    unknown = [c for c in chosen if c not in CONFIGURATIONS]
    if unknown or not chosen:
        print(f"fieldnav bench loop: unknown configuration {', '.join(unknown) or '(none)'} "
              f"(known: {', '.join(CONFIGURATIONS)})", file=sys.stderr)
        return 2
    rows = []
    try:
        for name in chosen:
            with tempfile.TemporaryDirectory(prefix=f"fieldnav-bench-loop-{name}-") as run_dir:
                print(f"bench loop: {name} ...", file=sys.stderr, flush=True)
                rows.append(run_configuration(name, args.robots, args.fps, args.seconds, Path(run_dir),
                                              args.baud, args.radio_max_hz))
    except (TopologyError, RuntimeError) as exc:
        print(f"fieldnav bench loop: {exc}", file=sys.stderr)
        return 1
    if args.json:
        for row in rows:
            print(json.dumps(row))
    else:
        print_table(rows)
    return 0
