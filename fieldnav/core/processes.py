"""The process table: every kind of process a topology may run, declared once.

One entry per kind (openpilot's ``process_config.py`` is the model): the module that
runs it, its place in the start order, the topology fields it takes, how its command
line is built from the topology, its role on the bus (the topic table, ``topics.py``,
says what each role publishes and subscribes) and which instances of its topics'
``{placeholders}`` it serves. ``fieldnav up``, ``up --print``, the launcher, the
``fieldnav`` command list and the topology checks all read this table.

Adding a service is one entry here (and its topics' rows in ``topics.py``): e.g.

    ProcessKind("ball-emu", "fieldnav.services.ball_emu.service:main",
                "emulated ball", role="ball-emu", start_rank=35,
                fields=("scene",), path_fields=("scene",), needs_scene=True,
                flags=lambda topo, p, run_dir: ["--scene", p.options.get("scene", str(topo.scene))])

Command-line builders receive the topology, the process and the run folder; they
return the service's own flags (the bus flags, ``--connect``/``--listen``/``--ns``,
are added by ``command_line`` for every kind alike).
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:   # the topology module reads this table; these names are for annotations only
    from fieldnav.core.topology import Process, Topology

# Fields every [[processes]] entry may carry, whatever its service: how the launcher
# supervises it. restart: "always" (any exit), "on-failure" (non-zero exit or a signal),
# "never"; max_restarts: restarts after which a process that keeps exiting is left down;
# realtime_priority: 1-99 runs it (every thread) under Linux's SCHED_FIFO at that priority, so
# the machine's other work cannot hold up the control loop (docs/latency.md); 0, the
# default, is the ordinary scheduler.
RESTART_POLICIES = ("always", "on-failure", "never")
COMMON_FIELDS = ("service", "host", "restart", "max_restarts", "realtime_priority")
REALTIME_PRIORITY_MAX = 99   # Linux's highest SCHED_FIFO priority
DEFAULT_RESTART = "on-failure"
DEFAULT_MAX_RESTARTS = 5

Flags = Callable[["Topology", "Process", Path], list[str]]
Instances = Callable[["Topology", "Process"], dict[str, list[str]]]
Withholds = Callable[["Topology", "Process"], tuple[str, ...]]


@dataclass(frozen=True)
class ProcessKind:
    name: str                          # the topology's service = "...", and the fieldnav subcommand
    entry: str                         # module:function taking argv, returning an exit code
    summary: str
    role: str                          # who it is on the bus (topics.py publishers / subscribers)
    start_rank: int                    # lower starts first: the router, then serial-port owners, ...
    fields: tuple[str, ...] = ()       # topology fields of its [[processes]] entry, besides service and host
    path_fields: tuple[str, ...] = ()  # of those, file paths relative to the topology file
    needs_link: bool = False           # its `link` field must name a [[links]] entry
    needs_scene: bool = False          # it needs the topology's (or its own) scene file
    flags: Flags = lambda topology, process, run_dir: []
    instances: Instances = lambda topology, process: {}
    # Topics its roles may publish that it does not publish in this topology (the
    # vision role's field/poses or field/poses/<cam>, whichever fusion leaves it).
    withholds: Withholds = lambda topology, process: ()
    # Roles a process of this kind also speaks as, from a session of its own: a capture
    # process running vision inline is also the vision role (publishes field/poses).
    also_roles: Callable[["Process"], tuple[str, ...]] = lambda process: ()

    def roles(self, process: "Process") -> tuple[str, ...]:
        return (self.role, *self.also_roles(process))


def pty_path(run_dir: Path, link: str) -> Path:
    """Where an emulated link's pseudo-terminal is linked: the radio opens it, the robot holds it."""
    return run_dir / f"{link}.pty"


def _ids(ids) -> str:
    return ",".join(str(i) for i in ids)


def _planner_robots(topology: "Topology", process: "Process") -> list[int]:
    return process.options.get("robots") or [r.id for r in topology.robots]


def inline_vision(process: "Process") -> bool:
    """A capture process (field-emu, camera) that runs vision on its own frames
    (``inline_vision = true``): no frame crosses the bus on the way to the planner."""
    return bool(process.options.get("inline_vision", False))


def _inline_vision_roles(process: "Process") -> tuple[str, ...]:
    return ("vision",) if inline_vision(process) else ()


def _field_emu_flags(topology, process, run_dir):
    o = process.options
    flags = ["--scene", o.get("scene", str(topology.scene)), "--cam", o.get("cam", "cam0"),
             "--fps", f"{topology.rates.camera_fps:g}", "--seed", str(o.get("seed", 0))]
    flags += ["--config", o["config"]] if "config" in o else []
    return flags + (["--inline-vision", *_tracking_flags(topology)] if inline_vision(process) else [])


def _camera_flags(topology, process, run_dir):
    o = process.options
    flags = ["--source", str(o["source"]), "--cam", o.get("cam", "cam0"), "--fps", f"{topology.rates.camera_fps:g}"]
    flags += ["--loop"] if o.get("loop") is True else []
    flags += ["--mm-per-px", str(o["mm_per_px"])] if "mm_per_px" in o else []
    if inline_vision(process):
        flags += ["--inline-vision", *_tracking_flags(topology), *(["--config", o["config"]] if "config" in o else [])]
    return flags


def _robot_emu_flags(topology, process, run_dir):
    o = process.options
    link = topology.links[o["link"]]
    flags = ["--scene", o.get("scene", str(topology.scene)), "--link", link.name,
             "--robots", _ids(topology.robots_on(link.name)),
             "--truth-hz", f"{topology.rates.truth_hz:g}", "--seed", str(o.get("seed", 0)),
             "--bit-flip-rate", f"{link.bit_flip_rate:g}", "--drop-rate", f"{link.drop_rate:g}",
             "--truncate-rate", f"{link.truncate_rate:g}"]
    return flags + (["--pty", str(pty_path(run_dir, link.name))] if link.port == "pty" else ["--from-zenoh"])


def fused(topology: "Topology") -> bool:
    """Whether a fusion process merges the cameras: then every vision publishes its own
    ``field/poses/<cam>`` and fusion publishes ``field/poses``; else the one vision does."""
    return any(p.service == "fusion" for p in topology.processes)


def _vision_withholds(topology, process) -> tuple[str, ...]:
    """Vision (alone or inline in a capture process) publishes field/poses, or with a
    fusion process its own camera's field/poses/<cam>."""
    return ("poses",) if fused(topology) else ("cam_poses",)


def _start_flags(topology) -> list[str]:
    """Where the robots start: vision and fusion bind ids to them (thesis 3.3.1)."""
    if topology.scene is None:
        return []
    from fieldnav.core.scene import load_scene
    tracked = {r.id for r in topology.robots}
    return [flag for start in load_scene(topology.scene).robots if start.id in tracked
            for flag in ("--start", f"{start.id}={start.x_mm:g},{start.y_mm:g},{math.degrees(start.theta_rad):g}")]


def _tracking_flags(topology) -> list[str]:
    """Which robots vision tracks, where they start and where it publishes, wherever vision runs."""
    flags = ["--robots", _ids(r.id for r in topology.robots), *_start_flags(topology)]
    return flags + (["--fusion"] if fused(topology) else [])


def _vision_flags(topology, process, run_dir):
    o = process.options
    flags = ["--cam", o.get("cam", "cam0"), *_tracking_flags(topology)]
    return flags + (["--config", o["config"]] if "config" in o else [])


def _fusion_flags(topology, process, run_dir):
    return ["--robots", _ids(r.id for r in topology.robots)] + _start_flags(topology)


DEFAULT_NAVIGATOR = "hybrid"   # services/planner/hybrid.py; "layered" is the thesis's controller


def _planner_flags(topology, process, run_dir):
    o = process.options
    ids = _planner_robots(topology, process)
    flags = ["--robots", _ids(ids), "--navigator", o.get("navigator", DEFAULT_NAVIGATOR)]
    if topology.scene is not None:   # the field's edges are walls (services/planner/field_walls.py)
        from fieldnav.core.scene import load_scene
        width, height = load_scene(topology.scene).field_size_mm
        flags += ["--field-mm", f"{width:g},{height:g}"]
    for robot in topology.robots:
        if robot.goal_mm is not None and robot.id in ids:
            flags += ["--goal", f"{robot.id}={robot.goal_mm[0]:g},{robot.goal_mm[1]:g}"]
    return flags + (["--params", o["params"]] if "params" in o else [])


def _radio_flags(topology, process, run_dir):
    link = topology.links[process.options["link"]]
    port = str(pty_path(run_dir, link.name)) if link.port == "pty" else link.port
    return ["--link", link.name, "--port", port, "--baud", str(link.baud),
            "--robots", _ids(topology.robots_on(link.name)),
            "--max-hz", f"{topology.rates.radio_max_hz:g}", "--stats-hz", f"{topology.rates.stats_hz:g}"]


def _console_flags(topology, process, run_dir):
    o = process.options
    flags = ["--http", str(o.get("http", "127.0.0.1:8080")), "--run-dir", str(run_dir / "console"),
             "--fps", f"{topology.rates.camera_fps:g}"]
    for link in topology.links.values():
        port = str(pty_path(run_dir, link.name)) if link.port == "pty" else link.port
        flags += ["--link", f"{link.name}={port}@{link.baud}"]
    return flags + (["--token", str(o["token"])] if "token" in o else [])


def _cam(topology, process):
    return {"cam": [process.options.get("cam", "cam0")]}


PROCESS_KINDS: tuple[ProcessKind, ...] = (
    ProcessKind("router", "fieldnav.services.router:main", "a Zenoh router every other process connects to",
                role="router", start_rank=0, fields=("listen",)),
    ProcessKind("robot-emu", "fieldnav.services.robot_emu.service:main",
                "emulated robots of one radio link: firmware C code, motors, kinematics",
                role="robot-emu", start_rank=10, fields=("link", "seed"), needs_link=True, needs_scene=True,
                flags=_robot_emu_flags,
                instances=lambda t, p: {"robot": [str(i) for i in t.robots_on(p.options["link"])],
                                        "link": [p.options["link"]]}),
    ProcessKind("field-emu", "fieldnav.services.field_emu.service:main",
                "emulated field and overhead camera: renders the scene with the robots' ground truth",
                role="field-emu", start_rank=20, fields=("cam", "scene", "seed", "config", "inline_vision"),
                path_fields=("scene", "config"), needs_scene=True, flags=_field_emu_flags, instances=_cam,
                also_roles=_inline_vision_roles, withholds=_vision_withholds),
    ProcessKind("camera", "fieldnav.services.camera.service:main",
                "a real camera (device index, video file or stream URL) through OpenCV",
                role="camera", start_rank=30, fields=("cam", "source", "mm_per_px", "loop", "config", "inline_vision"),
                path_fields=("config",), flags=_camera_flags, instances=_cam, also_roles=_inline_vision_roles,
                withholds=_vision_withholds),
    ProcessKind("vision", "fieldnav.services.vision.main:main", "finds robots, goal and obstacles in camera frames",
                role="vision", start_rank=40, fields=("cam", "config"), path_fields=("config",),
                flags=_vision_flags, instances=_cam,
                withholds=_vision_withholds),
    ProcessKind("fusion", "fieldnav.services.fusion.service:main",
                "merges the cameras' poses into one field/poses: overlaps averaged, ids kept across seams",
                role="fusion", start_rank=45, flags=_fusion_flags),
    ProcessKind("planner", "fieldnav.services.planner.main:main",
                "the layered potential-field controller: poses in, wheel commands out",
                role="planner", start_rank=50, fields=("robots", "navigator", "params"), path_fields=("params",),
                flags=_planner_flags,
                instances=lambda t, p: {"robot": [str(i) for i in _planner_robots(t, p)]}),
    ProcessKind("radio", "fieldnav.services.radio.main:main", "frames commands into radio packets on a serial port",
                role="radio", start_rank=60, fields=("link",), needs_link=True, flags=_radio_flags,
                instances=lambda t, p: {"link": [p.options["link"]]}),
    ProcessKind("console", "fieldnav.services.console.main:main",
                "the operator console: a web page with the live view, Stop, goals, parameters, captures",
                role="operator", start_rank=70, fields=("http", "token"), flags=_console_flags),
)

KINDS: dict[str, ProcessKind] = {k.name: k for k in PROCESS_KINDS}


def command_line(topology: "Topology", process: "Process", run_dir: Path) -> list[str]:
    """The command line that starts one process of the topology."""
    kind = KINDS[process.service]
    argv = [sys.executable, "-m", "fieldnav", kind.name]
    if topology.namespace:
        argv += ["--ns", topology.namespace]
    if kind.name == "router":
        argv += ["--listen", process.options.get("listen", topology.router)]
    else:
        argv += ["--connect", topology.router]
    if topology.security is not None:   # each process authenticates as its role (core/access.py)
        argv += ["--role", kind.role, "--credentials", str(topology.security.keys)]
    return argv + kind.flags(topology, process, run_dir)
