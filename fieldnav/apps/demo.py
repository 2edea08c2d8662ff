"""``fieldnav demo``: the whole loop, emulated, as separate processes over Zenoh.

Starts the demo topology (router, robot emulator, field/camera emulator with vision
inline, planner, radio, console) on loopback with a free port, watches it from its own Zenoh
session, and records a run folder: motion-history image, annotated movie, trace
CSV, plots and ``summary.json``. Stops when the robot reaches the goal or the time
limit passes; exits 0 only if the goal was reached without a collision.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from datetime import datetime
from importlib import resources
from pathlib import Path

import numpy as np

from fieldnav.core.body import ROBOT_RADIUS_MM
from fieldnav.core.bus import Bus, BusOptions
from fieldnav.apps.launcher import Launcher, _die_with_parent as die_with_parent
from fieldnav.core.messages import CameraFrame, ControllerTrace, FieldPoses, LinkStats, RadioTx, RobotTruth, WheelCommand
from fieldnav.runfolder.mosaic import mosaic
from fieldnav.runfolder.recorder import RunRecorder
from fieldnav.services.planner.params import ControllerParams, load_params
from fieldnav.core.outcomes import RobotJudge
from fieldnav.core.scene import load_scene
from fieldnav.core.topics import OBSERVER, subscribed_by
from fieldnav.core.topology import Topology, TopologyError, load_topology
from fieldnav.core.access import KeysError
from fieldnav.apps.keys import ensure_topology_keys
from fieldnav.apps.launcher import endpoint_host_port, with_overrides
from fieldnav.core.world import clearance_mm

RECORDING = "run.mcap"       # the MCAP beside the run folder's files (fieldnav record)
RECORDER_NICE = 10           # scheduling niceness added to the recorder process
STARTUP_TIMEOUT_S = 30.0    # the first ground truth must arrive within this long
PROGRESS_PERIOD_S = 0.5


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def default_topology_path() -> Path:
    return Path(str(resources.files("fieldnav.deploy").joinpath("demo.toml")))


class Watcher:
    """Collects what the demo's own session hears; the main thread drains it in order."""

    def __init__(self) -> None:
        self.frames: queue.Queue[CameraFrame] = queue.Queue(maxsize=64)
        self.truths: queue.Queue[RobotTruth] = queue.Queue()
        self.traces: queue.Queue[ControllerTrace] = queue.Queue()
        self.tx_first_sent: dict[int, int] = {}   # frame stamp -> first time its command hit the port
        self.poses_seen: dict[int, int] = {}      # frame stamp -> when its poses reached this process
        self.cmd_seen: dict[int, int] = {}        # frame stamp -> when its command reached this process
        self.stats: LinkStats | None = None
        self.frames_dropped = 0
        self._lock = threading.Lock()

    def on_frame(self, _key: str, frame: CameraFrame) -> None:
        try:
            self.frames.put_nowait(frame)
        except queue.Full:  # the recorder fell behind; the movie skips a frame rather than lag
            self.frames_dropped += 1

    def on_truth(self, _key: str, truth: RobotTruth) -> None:
        self.truths.put(truth)

    def on_trace(self, _key: str, trace: ControllerTrace) -> None:
        self.traces.put(trace)

    def on_radio_tx(self, _key: str, tx: RadioTx) -> None:
        with self._lock:
            self.tx_first_sent.setdefault(tx.stamp_ns, tx.sent_ns)

    def on_radio_stats(self, _key: str, stats: LinkStats) -> None:
        self.stats = stats

    def on_poses(self, _key: str, poses: FieldPoses) -> None:
        with self._lock:
            self.poses_seen.setdefault(poses.stamp_ns, time.time_ns())

    def on_cmd(self, _key: str, command: WheelCommand) -> None:
        with self._lock:
            self.cmd_seen.setdefault(command.stamp_ns, time.time_ns())

    def subscribe(self, bus: Bus) -> None:
        """Every topic the table lets an observer hear, each instance, to its handler here."""
        for topic in subscribed_by(OBSERVER):
            handler = getattr(self, f"on_{topic.name}", None)
            if handler is not None:
                bus.subscribe(topic.key(bus.keys.namespace), handler)

    def latencies_ms(self, stage: str = "serial") -> np.ndarray:
        """Frame capture to: poses published ("poses"), command published ("cmd"), bytes on the port."""
        table = {"poses": self.poses_seen, "cmd": self.cmd_seen, "serial": self.tx_first_sent}[stage]
        with self._lock:
            return np.array([(seen - stamp) / 1e6 for stamp, seen in table.items()])


def percentiles(values: np.ndarray) -> dict:
    if not values.size:
        return {"median": None, "p99": None, "samples": 0}
    return {"median": round(float(np.median(values)), 2), "p99": round(float(np.percentile(values, 99)), 2),
            "samples": int(values.size)}


def _drain(q: queue.Queue):
    while True:
        try:
            yield q.get_nowait()
        except queue.Empty:
            return


def planner_params(topology) -> ControllerParams:
    """The controller parameters the topology's planner runs with (for the overlay's sensor range)."""
    planner = next((p for p in topology.processes if p.service == "planner"), None)
    return load_params(planner.options.get("params") if planner is not None else None)


def robot_gap_mm(truth: RobotTruth, others: list[RobotTruth]) -> float:
    """Gap between this robot's body and the nearest other robot's (negative: touching)."""
    return min((math.hypot(o.x_mm - truth.x_mm, o.y_mm - truth.y_mm) for o in others),
               default=math.inf) - 2.0 * ROBOT_RADIUS_MM


def command_rate_hz(first: RobotTruth | None, last: RobotTruth | None) -> float | None:
    """Radio frames that reached the robot per second, from its first to its last ground truth."""
    if first is None or last is None or last.stamp_ns <= first.stamp_ns:
        return None
    return round((last.link_frames_ok - first.link_frames_ok) / ((last.stamp_ns - first.stamp_ns) / 1e9), 2)


def _firmware_link(truth: RobotTruth | None) -> dict | None:
    """The firmware parser's counters, as the robot's last ground truth reported them."""
    return None if truth is None else {"frames_ok": truth.link_frames_ok, "rejected": truth.link_rejected}


def last_error_line(log_path: Path) -> str | None:
    """The last ERROR line a service logged (its own one-line reason for exiting), if any."""
    try:
        lines = log_path.read_text(errors="replace").splitlines()
    except OSError:
        return None
    errors = [line.split(" ERROR ", 1)[1].strip() for line in lines if " ERROR " in line]
    return errors[-1] if errors else None


def _with_own_error(failure: str, launcher: Launcher) -> str:
    """A launcher failure with the process's own error, e.g. the planner's unknown navigator."""
    for child in launcher.children:
        if failure.startswith(f"{child.process.label} exited"):
            error = last_error_line(child.log_path)
            if error:
                return f"{failure}: {error}"
    return failure


def collision_failures(per_robot: list[dict]) -> list[str]:
    """A failure line per robot that touched an obstacle: reaching the goal so is no success."""
    return [f"robot {r['id']} collided {r['collisions']} time(s) (min clearance {r['min_clearance_mm']} mm)"
            for r in per_robot if r["collisions"]]


def positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be more than 0 s, got {text}")
    return value


def start_recorder(topology, scene_path: Path, out_dir: Path) -> subprocess.Popen:
    """``fieldnav record`` as a process of its own (its JPEG encoding stays off the demo's core)."""
    log = open(out_dir / "record.log", "w")
    credentials = (["--role", OBSERVER, "--credentials", str(topology.security.keys)] if topology.security else [])
    return subprocess.Popen([sys.executable, "-m", "fieldnav", "record", "--connect", topology.router,
                             "--ns", topology.namespace, "--out", str(out_dir / RECORDING), *credentials,
                             "--meta", f"scene={scene_path}", "--meta", f"camera_fps={topology.rates.camera_fps}"],
                            stderr=log, stdout=log, preexec_fn=_recorder_child)


def _recorder_child() -> None:
    """An observer yields the cores to the loop it records (its JPEG encoding coincides with vision's frame)."""
    die_with_parent()
    os.nice(RECORDER_NICE)


def stop_recorder(recorder: subprocess.Popen | None) -> None:
    if recorder is None:
        return
    recorder.send_signal(signal.SIGTERM)
    try:
        recorder.wait(timeout=20)
    except subprocess.TimeoutExpired:
        recorder.kill()
        recorder.wait()


def demo_topology(topology_path: Path, connect: str | None = None, listen: str | None = None,
                  namespace: str | None = None) -> Topology:
    """The topology as the demo runs it: on a free loopback port (keeping the router's
    tcp/ or tls/ scheme) unless --connect/--listen say where, with --ns applied."""
    topology = load_topology(topology_path)
    if not connect and not listen:
        scheme = topology.router.split("/", 1)[0]
        connect = f"{scheme}/127.0.0.1:{free_tcp_port()}"
        listen = connect
    elif listen and not connect:
        host, port = endpoint_host_port(listen)
        connect = f"{listen.split('/', 1)[0]}/{'127.0.0.1' if host in ('0.0.0.0', '::') else host}:{port}"
    elif connect and not listen:
        listen = connect
    return with_overrides(topology, connect, listen, namespace)


def run_demo(topology_path: Path, out_dir: Path, time_limit_s: float | None, echo: bool,
             connect: str | None = None, listen: str | None = None, namespace: str | None = None,
             record: bool = True) -> dict:
    topology = demo_topology(topology_path, connect, listen, namespace)
    ensure_topology_keys(topology)
    security = topology.security
    scene = load_scene(topology.scene)
    robots = {r.id: RobotJudge(r.id, r.goal_mm or scene.goal, 0.0 if r.goal_mm else scene.goal_radius_mm)
              for r in topology.robots}
    recorded = topology.robots[0].id       # the robot the movie, trace and plots follow
    limit_s = time_limit_s or scene.time_limit_s
    params = planner_params(topology)
    out_dir.mkdir(parents=True, exist_ok=True)
    watcher = Watcher()
    t0_ns = None
    elapsed_s = 0.0
    first_frame_ns = last_frame_ns = None
    frames_seen = 0
    recorder = None
    latest_trace = None
    last_truth: dict[int, RobotTruth] = {}
    newest_of: dict[str, np.ndarray] = {}    # each camera's newest frame, when the scene has several
    # Ctrl-C or SIGTERM ends the run like the time limit does, so the run folder is still
    # complete (summary, plots, a closed movie) and says it was interrupted.
    interrupt = threading.Event()
    previous = ({sig: signal.signal(sig, lambda _signum, _frame: interrupt.set())
                 for sig in (signal.SIGINT, signal.SIGTERM)}
                if threading.current_thread() is threading.main_thread() else {})
    first_commanded: dict[int, RobotTruth] = {}   # each robot's first truth after a radio frame reached it

    with Launcher(topology, out_dir, echo=echo) as launcher, \
            Bus("demo", BusOptions(connect=[topology.router], mode="client", namespace=topology.namespace,
                                   role=OBSERVER if security else None,
                                   keys_dir=str(security.keys) if security else None)) as bus:
        watcher.subscribe(bus)
        mcap_recorder = start_recorder(topology, topology.scene, out_dir) if record else None
        started = time.monotonic()
        next_progress = started
        print(f"demo: {scene.name}: {len(launcher.children)} processes on {topology.router}; "
              f"run folder {out_dir}", file=sys.stderr, flush=True)
        while not interrupt.is_set():
            time.sleep(0.02)
            if launcher.check():
                break
            for truth in _drain(watcher.truths):
                judge = robots.get(truth.robot_id)
                if judge is None:
                    continue
                last_truth[truth.robot_id] = truth
                if truth.link_frames_ok and truth.robot_id not in first_commanded:
                    first_commanded[truth.robot_id] = truth
                t0_ns = t0_ns or truth.stamp_ns
                t_s = (truth.stamp_ns - t0_ns) / 1e9
                clearance = clearance_mm(scene.obstacles_at(t_s), truth.x_mm, truth.y_mm)
                # In a team the others are obstacles too: touching one is a collision (their
                # latest truth, at most one truth period old).
                clearance = min(clearance, robot_gap_mm(truth, [o for i, o in last_truth.items()
                                                                 if i != truth.robot_id]))
                touching = judge.update(t_s, truth.x_mm, truth.y_mm, clearance)
                if recorder is not None:
                    recorder.add_truth(t_s, truth.x_mm, truth.y_mm, truth.theta_rad,
                                       truth.vl_mm_s, truth.vr_mm_s, clearance, touching, robot_id=truth.robot_id)
                elapsed_s = max(elapsed_s, t_s)
            for trace in _drain(watcher.traces):   # every robot's rows in trace.csv; the overlay follows one
                if trace.robot_id not in robots:
                    continue
                if trace.robot_id == recorded:
                    latest_trace = trace
                if recorder is not None and t0_ns is not None:
                    recorder.add_trace((trace.stamp_ns - t0_ns) / 1e9, trace)
            for frame in _drain(watcher.frames):
                image = np.frombuffer(frame.data, np.uint8).reshape(frame.height, frame.width, 3)
                if scene.cameras:   # several cameras: the movie is the whole field, made at the first one's pace
                    newest_of[frame.cam] = image
                    if frame.cam != scene.cameras[0].name:
                        continue
                    image = mosaic(scene, newest_of)
                frames_seen += 1
                first_frame_ns = first_frame_ns or frame.stamp_ns
                last_frame_ns = frame.stamp_ns
                if recorder is None:
                    recorder = RunRecorder(out_dir, image.copy(), frame.mm_per_px or scene.camera.mm_per_px,
                                           topology.rates.camera_fps, goal_mm=robots[recorded].goal_mm,
                                           goal_radius_mm=robots[recorded].goal_radius_mm,
                                           sensor_range_mm=params.sensor_range_mm,
                                           sensor_half_angle_rad=params.sensor_half_angle_rad,
                                           robot_id=recorded)
                last = last_truth.get(recorded)
                pose = None if last is None else (last.x_mm, last.y_mm, last.theta_rad)
                recorder.add_frame(image, (frame.stamp_ns - (t0_ns or frame.stamp_ns)) / 1e9, pose, latest_trace)
            now = time.monotonic()
            if now >= next_progress:
                gaps = "  ".join(f"robot {p.robot_id}: " + ("there" if p.reached_s is not None else
                                 f"{p.gap_now_mm:4.0f} mm to go" if p.last_xy else "waiting")
                                 for p in robots.values())
                print(f"demo: t={elapsed_s:5.1f} s  {gaps}  frames {frames_seen}", file=sys.stderr, flush=True)
                next_progress = now + PROGRESS_PERIOD_S
            if all(p.reached_s is not None for p in robots.values()) or elapsed_s > limit_s:
                break
            if t0_ns is None and now - started > STARTUP_TIMEOUT_S:
                launcher.failures.append(f"no ground truth from the robot emulator within {STARTUP_TIMEOUT_S:g} s")
                break
        failures = [_with_own_error(f, launcher) for f in launcher.failures]
        stop_recorder(mcap_recorder)
    for sig, handler in previous.items():
        signal.signal(sig, handler)

    frame_rate = ((frames_seen - 1) / ((last_frame_ns - first_frame_ns) / 1e9)
                  if frames_seen > 1 and last_frame_ns > first_frame_ns else 0.0)
    per_robot = [{**p.summary(), "firmware_link": _firmware_link(last_truth.get(p.robot_id)),
                  "command_rate_hz": command_rate_hz(first_commanded.get(p.robot_id), last_truth.get(p.robot_id))}
                 for p in robots.values()]
    clearances = [r["min_clearance_mm"] for r in per_robot if r["min_clearance_mm"] is not None]
    failures += collision_failures(per_robot)
    summary = {
        "scene": scene.name,
        "interrupted": interrupt.is_set(),
        "reached": all(r["reached"] for r in per_robot),
        "time_s": round(max((p.reached_s for p in robots.values() if p.reached_s is not None), default=elapsed_s)
                        if all(r["reached"] for r in per_robot) else elapsed_s, 3),
        "path_mm": round(sum(r["path_mm"] for r in per_robot), 1),
        "min_clearance_mm": min(clearances) if clearances else None,
        "collisions": sum(r["collisions"] for r in per_robot),
        "frame_rate_hz": round(frame_rate, 2),
        "frames": frames_seen,
        "latency_capture_to_serial_ms": percentiles(watcher.latencies_ms("serial")),
        # Where the time goes: capture to poses out of vision, to the command out of the planner
        # (both as heard by this process, so each includes one Zenoh hop).
        "latency_capture_to_poses_ms": percentiles(watcher.latencies_ms("poses")),
        "latency_capture_to_cmd_ms": percentiles(watcher.latencies_ms("cmd")),
        "firmware_link": per_robot[0]["firmware_link"],
        "robots": per_robot,
        "failures": failures,
    }
    if recorder is not None:
        summary["files"] = {k: str(v) for k, v in recorder.finish(summary).items()}
    else:
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav demo", description=__doc__.splitlines()[0])
    parser.add_argument("--topology", help="topology file (default: the packaged deploy/demo.toml)")
    parser.add_argument("--out", "--run-dir", dest="out", metavar="DIR",
                        help="run folder (default: runs/demo-<date-time>)")
    parser.add_argument("--time-limit", type=positive_seconds,
                        help="seconds (default: the scene's time_limit_s)")
    parser.add_argument("--verbose", action="store_true", help="echo every process's log lines")
    parser.add_argument("--connect", metavar="ENDPOINT",
                        help="the router's endpoint as the processes reach it (default: a free loopback port)")
    parser.add_argument("--listen", metavar="ENDPOINT",
                        help="where the router listens (tls/HOST:PORT for a secured topology)")
    parser.add_argument("--ns", metavar="NAME", help="namespace for every key (overrides the topology's)")
    parser.add_argument("--no-record", action="store_true", help=f"do not record {RECORDING}")
    args = parser.parse_args(argv)
    out = Path(args.out or f"runs/demo-{datetime.now():%Y%m%d-%H%M%S}").resolve()
    try:
        summary = run_demo(Path(args.topology) if args.topology else default_topology_path(), out,
                           args.time_limit, args.verbose, args.connect, args.listen, args.ns,
                           record=not args.no_record)
    except (TopologyError, KeysError, RuntimeError) as exc:
        print(f"fieldnav demo: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({k: v for k, v in summary.items() if k not in ("files", "robots")}, indent=2))
    print(f"run folder: {out}")
    for failure in summary["failures"]:
        print(f"fieldnav demo: {failure}", file=sys.stderr)
    if summary["interrupted"]:
        print("fieldnav demo: interrupted; the run folder holds what was recorded", file=sys.stderr)
        return 130
    ok = summary["reached"] and summary["collisions"] == 0 and not summary["failures"]
    if not summary["reached"]:
        print("fieldnav demo: the robot did not reach the goal", file=sys.stderr)
    return 0 if ok else 1
