"""The topology file: which processes run where, which robots, which keys and rates.

One TOML file (``deploy/*.toml``) describes a whole system. ``fieldnav up`` reads it
and starts the processes of one host; ``fieldnav up --print`` shows the process list
and the topic table that it implies. Everything a process needs is turned into
explicit command-line flags here, so each service also runs alone with the same flags.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from pathlib import Path

from fieldnav.core.keys import Keys
from fieldnav.core.processes import (COMMON_FIELDS, DEFAULT_MAX_RESTARTS, DEFAULT_RESTART, KINDS,
                                     REALTIME_PRIORITY_MAX, RESTART_POLICIES, inline_vision)
from fieldnav.core.scene import SceneError, load_scene
from fieldnav.core.tomlfields import FieldError, Table, load_toml
from fieldnav.core.topics import published_by


class TopologyError(FieldError):
    """A topology file is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class Rates:
    camera_fps: float = 10.0      # frames per second the emulated or real camera delivers
    truth_hz: float = 50.0        # ground-truth publications per second per robot
    radio_max_hz: float = 50.0    # frames per second per link at most (the link budget may be lower)
    stats_hz: float = 1.0         # link statistics per second


@dataclass(frozen=True)
class Link:
    name: str
    port: str = "pty"             # "pty" (emulation), a device path, or a pyserial URL
    baud: int = 9600
    bit_flip_rate: float = 0.0    # per bit, applied by the emulated receiver
    drop_rate: float = 0.0        # per byte
    truncate_rate: float = 0.0    # per frame: the rest of the frame is lost


@dataclass(frozen=True)
class Robot:
    id: int
    link: str
    goal_mm: tuple[float, float] | None = None   # its own target; None: the goal vision sees


@dataclass(frozen=True)
class Security:
    """A secured bus ([security]): every process authenticates as its role with the
    credentials in ``keys`` (fieldnav keys init), the router enforces the access rules."""

    keys: Path


def default_keys_dir(name: str) -> Path:
    """Outside any checkout, so keys are never committed: ~/.local/share/fieldnav/keys/<name>."""
    data_home = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    return data_home / "fieldnav" / "keys" / name


@dataclass(frozen=True)
class Process:
    service: str
    host: str
    options: dict
    where: str                    # "processes[3]", for messages
    restart: str = DEFAULT_RESTART            # when the launcher restarts it (processes.RESTART_POLICIES)
    max_restarts: int = DEFAULT_MAX_RESTARTS  # restarts before a process that keeps exiting is left down
    realtime_priority: int = 0                # SCHED_FIFO priority the launcher asks for; 0: ordinary scheduling

    @property
    def label(self) -> str:
        detail = self.options.get("link") or self.options.get("cam") or ""
        return f"{self.service}:{detail}" if detail else self.service


@dataclass(frozen=True)
class Topology:
    name: str
    source: Path
    namespace: str
    router: str
    scene: Path | None
    rates: Rates
    links: dict[str, Link]
    robots: tuple[Robot, ...]
    processes: tuple[Process, ...]
    hosts: dict[str, str] = field(default_factory=dict)
    security: Security | None = None
    # The launcher keeps its machine's cores from idling while the topology runs
    # (apps/awake_cores.py: one SCHED_IDLE poller per core; docs/latency.md).
    keep_cores_awake: bool = False

    def robots_on(self, link: str) -> list[int]:
        return [r.id for r in self.robots if r.link == link]

    def processes_for(self, host: str | None) -> list[Process]:
        chosen = [p for p in self.processes if host is None or p.host == host]
        return sorted(chosen, key=lambda p: KINDS[p.service].start_rank)

    def rate_text(self, rate: str) -> str:
        """A topic's nominal rate as this topology sets it: a [rates] field in Hz, else as written."""
        if rate in Rates.__dataclass_fields__:
            hz = getattr(self.rates, rate)
            return f"≤ {hz:g} Hz" if rate.endswith("max_hz") else f"{hz:g} Hz"
        return rate

    def topics(self) -> list[tuple[str, str, str]]:
        """(key, publisher, rate) for every key the processes publish: the topic table's rows
        for each process's role, with its own instances of the rows' placeholders."""
        keys = Keys(self.namespace)
        rows = []
        for p in self.processes:
            kind = KINDS[p.service]
            instances = kind.instances(self, p)
            withheld = kind.withholds(self, p)
            for role in kind.roles(p):
                for topic in (t for t in published_by(role) if t.name not in withheld):
                    for values in _combinations(topic.placeholders, instances):
                        rows.append((topic.key(keys.namespace, **values), p.label, self.rate_text(topic.rate)))
        return rows


def _combinations(placeholders: tuple[str, ...], instances: dict[str, list[str]]) -> list[dict[str, str]]:
    """Every assignment of a process's instances to a topic's placeholders."""
    combos: list[dict[str, str]] = [{}]
    for name in placeholders:
        combos = [{**c, name: value} for c in combos for value in instances.get(name, ["*"])]
    return combos


def _check_one_vision_per_camera(processes: list[Process], top: Table) -> None:
    """A camera's frames are seen by one vision: a vision process, or its capture process inline."""
    inline = {p.options.get("cam", "cam0"): p for p in processes if inline_vision(p)}
    for p in processes:
        cam = p.options.get("cam", "cam0")
        if p.service == "vision" and cam in inline:
            raise top.fail(p.where, f"camera {cam!r} already has vision inline in {inline[cam].where} "
                                    f"({inline[cam].service}); drop this vision or its inline_vision")


def parse_topology(data: dict, source: Path) -> Topology:
    top = Table(data, str(source), error=TopologyError)
    top.check_known({"name", "namespace", "router", "scene", "rates", "links", "robots", "processes", "hosts",
                     "security", "keep_cores_awake"})
    base = source.parent

    r = top.table("rates", {})
    r.check_known({"camera_fps", "truth_hz", "radio_max_hz", "stats_hz"})
    d = Rates()
    rates = Rates(
        camera_fps=r.number("camera_fps", d.camera_fps, positive=True, max=1000),
        truth_hz=r.number("truth_hz", d.truth_hz, positive=True, max=1000),
        radio_max_hz=r.number("radio_max_hz", d.radio_max_hz, positive=True, max=1000),
        stats_hz=r.number("stats_hz", d.stats_hz, positive=True, max=100),
    )

    links: dict[str, Link] = {}
    for t in top.tables("links"):
        t.check_known({"name", "port", "baud", "bit_flip_rate", "drop_rate", "truncate_rate"})
        name = t.string("name")
        if name in links:
            raise t.fail(t.name("name"), f"link {name!r} is defined twice")
        links[name] = Link(name, t.string("port", "pty"), t.integer("baud", 9600, min=300, max=4_000_000),
                           t.number("bit_flip_rate", 0.0, min=0, max=1), t.number("drop_rate", 0.0, min=0, max=1),
                           t.number("truncate_rate", 0.0, min=0, max=1))

    robots = []
    for t in top.tables("robots"):
        t.check_known({"id", "link", "goal_mm"})
        rid = t.integer("id", min=1, max=250)   # 0 is never a robot (messages.ROBOT_ID_MIN)
        link = t.string("link")
        if link not in links:
            raise t.fail(t.name("link"), f"no link named {link!r} (links: {', '.join(links) or 'none'})")
        if any(x.id == rid for x in robots):
            raise t.fail(t.name("id"), f"robot id {rid} is used twice")
        robots.append(Robot(rid, link, t.point("goal_mm") if t.has("goal_mm") else None))

    hosts_table = top.table("hosts", {"local": "127.0.0.1"})
    hosts = {k: str(v) for k, v in hosts_table.data.items()}

    processes = []
    for t in top.tables("processes"):
        service = t.string("service", choices=tuple(KINDS))
        kind = KINDS[service]
        t.check_known({*COMMON_FIELDS, *kind.fields})
        host = t.string("host", next(iter(hosts)))
        if host not in hosts:
            raise t.fail(t.name("host"), f"no host named {host!r} in [hosts] ({', '.join(hosts)})")
        restart = t.string("restart", DEFAULT_RESTART, choices=RESTART_POLICIES)
        max_restarts = t.integer("max_restarts", DEFAULT_MAX_RESTARTS, min=0, max=1000)
        realtime_priority = t.integer("realtime_priority", 0, min=0, max=REALTIME_PRIORITY_MAX)
        options = {k: v for k, v in t.data.items() if k not in COMMON_FIELDS}
        if kind.needs_link:
            link = t.string("link")
            if link not in links:
                raise t.fail(t.name("link"), f"no link named {link!r}")
        if service == "planner" and "robots" in options:
            ids = options["robots"]
            if not isinstance(ids, list) or not all(isinstance(i, int) for i in ids):
                raise t.fail(t.name("robots"), "expected a list of robot ids")
            unknown = [i for i in ids if i not in {r.id for r in robots}]
            if unknown:
                raise t.fail(t.name("robots"), f"robot {unknown[0]} is not in [[robots]]")
        for path_field in kind.path_fields:
            if path_field in options:
                options[path_field] = str((base / t.string(path_field)).resolve())
        if "inline_vision" in options:
            options["inline_vision"] = t.boolean("inline_vision")
        processes.append(Process(service, host, options, t.where, restart, max_restarts, realtime_priority))
    _check_one_vision_per_camera(processes, top)

    scene = None
    if top.has("scene"):
        scene = (base / top.string("scene")).resolve()
        if not scene.exists():
            raise top.fail("scene", f"file not found: {scene}")
    needs_scene = [p for p in processes if KINDS[p.service].needs_scene and "scene" not in p.options]
    if needs_scene and scene is None:
        raise top.fail(needs_scene[0].where, f"{needs_scene[0].service} needs a scene (top-level scene = ...)")

    emulated_links = {p.options["link"] for p in processes if p.service == "robot-emu"}
    if scene is not None:
        try:
            loaded = load_scene(scene)
        except SceneError as exc:
            raise top.fail("scene", str(exc)) from None
        scene_robots = {r.id: r for r in loaded.robots}
        for p in processes:   # a scene with [[cameras]] names the emulated cameras there are
            if p.service == "field-emu" and "scene" not in p.options and loaded.cameras:
                try:
                    loaded.view(p.options.get("cam", "cam0"))
                except KeyError as exc:
                    raise top.fail(f"{p.where}.cam", exc.args[0]) from None
        # A robot's target: the topology's goal_mm, else its own in the scene, else the goal vision sees.
        robots = [robot if robot.goal_mm is not None or robot.id not in scene_robots
                  else replace(robot, goal_mm=scene_robots[robot.id].goal_mm) for robot in robots]
        starts = set(scene_robots)
        for i, robot in enumerate(robots):
            if robot.link in emulated_links and robot.id not in starts:
                raise top.fail(f"robots[{i}].id", f"robot {robot.id} is emulated but {scene.name} has no start "
                                                  f"pose for it (robots there: {', '.join(map(str, sorted(starts)))})")

    routers = [p for p in processes if p.service == "router"]
    if len(routers) > 1:
        raise top.fail(routers[1].where, "only one router per topology")
    _check_cameras(top, processes)

    name = top.string("name", source.stem)
    security = None
    if top.has("security"):
        sec = top.table("security")
        sec.check_known({"keys"})
        keys = Path(os.path.expanduser(sec.string("keys"))) if sec.has("keys") else default_keys_dir(name)
        security = Security(keys=(base / keys).resolve() if not keys.is_absolute() else keys)
        router_endpoint = top.string("router", "tcp/127.0.0.1:7447")
        if not router_endpoint.startswith("tls/"):
            raise top.fail("router", f"a secured topology's router must be a tls/HOST:PORT endpoint, "
                                     f"got {router_endpoint!r}")
        for p in processes:
            if p.service == "router" and not str(p.options.get("listen", "tls/")).startswith("tls/"):
                raise top.fail(f"{p.where}.listen", f"a secured topology's router listens on TLS only "
                                                    f"(tls/HOST:PORT), got {p.options['listen']!r}")

    return Topology(
        name=name,
        source=source,
        namespace=top.string("namespace", ""),
        router=top.string("router", "tcp/127.0.0.1:7447"),
        scene=scene,
        rates=rates,
        links=links,
        robots=tuple(robots),
        processes=tuple(processes),
        hosts=hosts,
        security=security,
        keep_cores_awake=top.boolean("keep_cores_awake", False),
    )


def _check_cameras(top: Table, processes: list[Process]) -> None:
    """One vision per camera; several only with a fusion process, since each would
    otherwise publish on the one field/poses key."""
    visions = [p for p in processes if p.service == "vision"]
    fusions = [p for p in processes if p.service == "fusion"]
    if len(fusions) > 1:
        raise top.fail(fusions[1].where, "only one fusion process per topology")
    seen: dict[str, str] = {}
    for p in visions:
        cam = p.options.get("cam", "cam0")
        if cam in seen:
            raise top.fail(f"{p.where}.cam", f"camera {cam!r} is already watched by {seen[cam]}")
        seen[cam] = p.where
    if len(visions) > 1 and not fusions:
        raise top.fail(visions[1].where, "a second vision process needs a fusion process to merge the cameras "
                                         "(add [[processes]] service = \"fusion\")")


def load_topology(path: str | Path) -> Topology:
    path = Path(path)
    return parse_topology(load_toml(path, TopologyError), path)
