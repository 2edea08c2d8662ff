"""Scene files: the field, the camera that watches it, robots, goal and obstacles.

A scene is TOML (see ``scenes/`` and docs/scene-format.md). Coordinates are field
millimetres (origin at the field centre, x right, y up); headings are given in
degrees in the file for people and held in radians here.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fieldnav.core.geometry import circle_outline, polygon_area
from fieldnav.core.tomlfields import FieldError, Table, load_toml


class SceneError(FieldError):
    """A scene file is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class Motion:
    """Constant-velocity motion of an obstacle between two times (thesis figs 4.18-4.19)."""

    velocity_mm_s: tuple[float, float]
    start_s: float = 0.0
    stop_s: float = math.inf

    def offset_mm(self, t_s: float) -> tuple[float, float]:
        moving_s = max(0.0, min(t_s, self.stop_s) - self.start_s)
        return self.velocity_mm_s[0] * moving_s, self.velocity_mm_s[1] * moving_s


@dataclass(frozen=True)
class ObstacleShape:
    """A red obstacle: a circle (centre, radius) or a polygon (vertices, CCW or CW)."""

    kind: str  # "circle" | "polygon"
    center_mm: tuple[float, float]
    radius_mm: float = 0.0
    vertices_mm: tuple[tuple[float, float], ...] = ()
    motion: Motion | None = None

    def at(self, t_s: float) -> "ObstacleShape":
        """This obstacle where it is at time t_s (static obstacles return themselves)."""
        if self.motion is None:
            return self
        dx, dy = self.motion.offset_mm(t_s)
        return ObstacleShape(
            kind=self.kind,
            center_mm=(self.center_mm[0] + dx, self.center_mm[1] + dy),
            radius_mm=self.radius_mm,
            vertices_mm=tuple((x + dx, y + dy) for x, y in self.vertices_mm),
            motion=None,
        )

    def outline_mm(self, spacing_mm: float = 10.0) -> np.ndarray:
        """Boundary points (N×2, mm), at most spacing_mm apart; read-only (shared)."""
        return _outline(self, spacing_mm)

    def equal_area_radius_mm(self) -> float:
        """The radius of the circle of equal area (a circle's own), as vision reports an obstacle's size."""
        if self.kind == "circle":
            return self.radius_mm
        return _equal_area_radius_mm(self.vertices_mm)


# The ground truth asks for a still obstacle's outline every camera frame (--truth):
# worked out once per shape (a moving obstacle is a new shape every frame, hence the bound).
@functools.lru_cache(maxsize=256)
def _outline(shape: ObstacleShape, spacing_mm: float) -> np.ndarray:
    if shape.kind == "circle":
        points = circle_outline(shape.center_mm[0], shape.center_mm[1], shape.radius_mm, spacing_mm)
    else:
        pts = np.asarray(shape.vertices_mm, dtype=float)
        out = []
        for p, q in zip(pts, np.roll(pts, -1, axis=0)):
            n = max(1, int(math.ceil(np.hypot(*(q - p)) / spacing_mm)))
            t = np.arange(n)[:, None] / n
            out.append(p + t * (q - p))
        points = np.vstack(out)
    points.flags.writeable = False
    return points


@functools.lru_cache(maxsize=256)
def _equal_area_radius_mm(vertices_mm: tuple) -> float:
    return math.sqrt(abs(polygon_area(vertices_mm)) / math.pi)


@dataclass(frozen=True)
class RobotStart:
    id: int
    x_mm: float
    y_mm: float
    theta_rad: float
    goal_mm: tuple[float, float] | None = None   # its own target; None: the orange goal vision sees


@dataclass(frozen=True)
class BallStart:
    """The orange ball (scene ``[ball]``): where it lies, its size and how fast rolling slows it."""

    x_mm: float
    y_mm: float
    radius_mm: float = 21.5               # a golf ball, as in the small-size league
    rolling_decel_mm_s2: float = 500.0    # rolling friction mu*g: mu ~0.05 on carpet
    restitution: float = 0.3              # of a push: 0 the ball sticks to the robot, 1 it bounces off


@dataclass(frozen=True)
class CameraModel:
    """The emulated overhead camera: orthographic, looking straight down at the centre."""

    width_px: int = 640
    height_px: int = 480
    mm_per_px: float = 3.0
    fps: float = 10.0
    noise_sigma: float = 2.0        # grey levels, Gaussian sensor noise
    blur_px: float = 0.0            # Gaussian blur sigma, pixels
    brightness: float = 1.0         # global gain
    gradient: float = 0.0           # brightness change across the image, fraction
    vignette: float = 0.0           # darkening at the corners, fraction
    floor_bgr: tuple[int, int, int] = (200, 200, 200)


@dataclass(frozen=True)
class CameraView:
    """What one of several emulated cameras sees (scene ``[[cameras]]``): an orthographic
    view of width_px x height_px pixels at the [camera] scale, its image centre over the
    field point centre_mm. Without ``[[cameras]]`` one camera sees the whole field."""

    name: str
    centre_mm: tuple[float, float] = (0.0, 0.0)
    width_px: int = 640
    height_px: int = 480


@dataclass(frozen=True)
class Scene:
    name: str
    description: str
    camera: CameraModel
    robots: tuple[RobotStart, ...]
    goal: tuple[float, float] | None           # the orange goal vision sees (None: every robot has its own)
    goal_radius_mm: float
    obstacles: tuple[ObstacleShape, ...]
    time_limit_s: float = 60.0
    # What the thesis reports for this experiment, for the report's comparison column.
    thesis_outcome: str = ""
    source: str = ""
    extra: dict = field(default_factory=dict)
    ball: BallStart | None = None
    cameras: tuple[CameraView, ...] = ()   # several cameras' views; () is one camera over the whole field
    # The robots wear id patterns 1, 2, … in the order listed (vision/id_patterns.py).
    id_patterns: bool = False

    @property
    def field_size_mm(self) -> tuple[float, float]:
        return (self.camera.width_px * self.camera.mm_per_px,
                self.camera.height_px * self.camera.mm_per_px)

    def view(self, cam: str) -> CameraView:
        """The view of the camera named cam: its [[cameras]] entry, or the whole field
        when the scene declares none. KeyError for a name the scene does not have."""
        if not self.cameras:
            return CameraView(cam, (0.0, 0.0), self.camera.width_px, self.camera.height_px)
        for view in self.cameras:
            if view.name == cam:
                return view
        raise KeyError(f"scene {self.name!r} has no camera {cam!r} "
                       f"(cameras: {', '.join(v.name for v in self.cameras)})")

    def obstacles_at(self, t_s: float) -> tuple[ObstacleShape, ...]:
        return tuple(o.at(t_s) for o in self.obstacles)

    def target_of(self, robot: RobotStart) -> tuple[tuple[float, float], float]:
        """(point, radius mm) a robot drives to: its own goal (a point), or the orange goal disc."""
        if robot.goal_mm is not None:
            return robot.goal_mm, 0.0
        return self.goal, self.goal_radius_mm


_OBSTACLE_FIELDS = {"shape", "center_mm", "radius_mm", "size_mm", "angle_deg", "points_mm",
                    "velocity_mm_s", "move_start_s", "move_stop_s", "arm_mm", "thickness_mm"}


def _rotated_rect(cx: float, cy: float, w: float, h: float, angle_rad: float) -> tuple:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    corners = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]
    return tuple((cx + c * x - s * y, cy + s * x + c * y) for x, y in corners)


def _parse_obstacle(t: Table) -> ObstacleShape:
    t.check_known(_OBSTACLE_FIELDS)
    shape = t.string("shape", choices=("circle", "rect", "polygon"))
    motion = None
    if t.has("velocity_mm_s"):
        start = t.number("move_start_s", 0.0, min=0.0)
        stop = t.number("move_stop_s", math.inf, min=start) if t.has("move_stop_s") else math.inf
        motion = Motion(t.point("velocity_mm_s"), start, stop)
    if shape == "circle":
        return ObstacleShape("circle", t.point("center_mm"), radius_mm=t.number("radius_mm", positive=True),
                             motion=motion)
    if shape == "rect":
        cx, cy = t.point("center_mm")
        w, h = t.point("size_mm")
        if w <= 0 or h <= 0:
            raise t.fail(t.name("size_mm"), f"both sides must be > 0, got [{w:g}, {h:g}]")
        verts = _rotated_rect(cx, cy, w, h, math.radians(t.number("angle_deg", 0.0)))
        return ObstacleShape("polygon", (cx, cy), vertices_mm=verts, motion=motion)
    verts = tuple(t.points("points_mm", min_count=3))
    if abs(polygon_area(verts)) < 1.0:
        raise t.fail(t.name("points_mm"), "polygon has no area (points are collinear or repeated)")
    centroid = tuple(np.mean(np.asarray(verts), axis=0))
    return ObstacleShape("polygon", (float(centroid[0]), float(centroid[1])), vertices_mm=verts, motion=motion)


def _parse_camera(t: Table) -> CameraModel:
    t.check_known({"width_px", "height_px", "mm_per_px", "fps", "noise_sigma", "blur_px",
                   "brightness", "gradient", "vignette", "floor_bgr"})
    d = CameraModel()
    floor = t.data.get("floor_bgr", list(d.floor_bgr))
    if (not isinstance(floor, list) or len(floor) != 3
            or not all(isinstance(v, int) and 0 <= v <= 255 for v in floor)):
        raise t.fail(t.name("floor_bgr"), f"expected [b, g, r] integers 0-255, got {floor!r}")
    return CameraModel(
        width_px=t.integer("width_px", d.width_px, min=64, max=4096),
        height_px=t.integer("height_px", d.height_px, min=64, max=4096),
        mm_per_px=t.number("mm_per_px", d.mm_per_px, positive=True),
        fps=t.number("fps", d.fps, positive=True, max=1000),
        noise_sigma=t.number("noise_sigma", d.noise_sigma, min=0, max=100),
        blur_px=t.number("blur_px", d.blur_px, min=0, max=20),
        brightness=t.number("brightness", d.brightness, positive=True, max=4),
        gradient=t.number("gradient", d.gradient, min=-1, max=1),
        vignette=t.number("vignette", d.vignette, min=0, max=1),
        floor_bgr=tuple(floor),
    )


def _parse_ball(t: Table) -> BallStart:
    t.check_known({"x_mm", "y_mm", "radius_mm", "rolling_decel_mm_s2", "restitution"})
    d = BallStart(0.0, 0.0)
    return BallStart(t.number("x_mm"), t.number("y_mm"), t.number("radius_mm", d.radius_mm, positive=True),
                     t.number("rolling_decel_mm_s2", d.rolling_decel_mm_s2, min=0.0),
                     t.number("restitution", d.restitution, min=0.0, max=1.0))


def _parse_views(tables: list[Table], camera: CameraModel) -> tuple[CameraView, ...]:
    views: list[CameraView] = []
    for t in tables:
        t.check_known({"name", "centre_mm", "width_px", "height_px"})
        name = t.string("name")
        if any(v.name == name for v in views):
            raise t.fail(t.name("name"), f"camera {name!r} is declared twice")
        views.append(CameraView(name, t.point("centre_mm") if t.has("centre_mm") else (0.0, 0.0),
                                t.integer("width_px", camera.width_px, min=64, max=4096),
                                t.integer("height_px", camera.height_px, min=64, max=4096)))
    return tuple(views)


def parse_scene(data: dict, source: str) -> Scene:
    top = Table(data, source, error=SceneError)
    top.check_known({"name", "description", "camera", "robot", "robots", "goal", "obstacles",
                     "time_limit_s", "thesis_outcome", "extra", "ball", "cameras", "id_patterns"})
    camera = _parse_camera(top.table("camera", {}))
    robot_tables = top.tables("robots") if top.has("robots") else [top.table("robot")]
    robots = []
    for r in robot_tables:
        r.check_known({"id", "x_mm", "y_mm", "theta_deg", "goal_mm"})
        robots.append(RobotStart(r.integer("id", len(robots) + 1, min=0, max=250),
                                 r.number("x_mm"), r.number("y_mm"),
                                 math.radians(r.number("theta_deg", 0.0)),
                                 r.point("goal_mm") if r.has("goal_mm") else None))
    ids = [r.id for r in robots]
    if len(set(ids)) != len(ids):
        raise top.fail("robots", f"robot ids must be unique, got {ids}")
    if not top.has("goal") and any(r.goal_mm is None for r in robots):
        raise top.fail("goal", "missing: a [goal] table is needed unless every robot has its own goal_mm")
    g = top.table("goal", {})
    g.check_known({"x_mm", "y_mm", "radius_mm"})
    scene = Scene(
        name=top.string("name", Path(source).stem),
        description=top.string("description", ""),
        camera=camera,
        robots=tuple(robots),
        goal=(g.number("x_mm"), g.number("y_mm")) if top.has("goal") else None,
        goal_radius_mm=g.number("radius_mm", 30.0, positive=True),
        obstacles=tuple(_parse_obstacle(o) for o in top.tables("obstacles")),
        time_limit_s=top.number("time_limit_s", 60.0, positive=True),
        thesis_outcome=top.string("thesis_outcome", ""),
        source=source,
        extra=top.data.get("extra", {}),
        ball=_parse_ball(top.table("ball")) if top.has("ball") else None,
        cameras=_parse_views(top.tables("cameras"), camera),
        id_patterns=top.boolean("id_patterns", False),
    )
    half_w, half_h = (s / 2 for s in scene.field_size_mm)
    points = ([("goal", scene.goal)] if scene.goal is not None else [])
    points += [(f"robots[{i}]", (r.x_mm, r.y_mm)) for i, r in enumerate(robots)]
    points += [(f"robots[{i}].goal_mm", r.goal_mm) for i, r in enumerate(robots) if r.goal_mm is not None]
    points += [("ball", (scene.ball.x_mm, scene.ball.y_mm))] if scene.ball is not None else []
    for name, (x, y) in points:
        if abs(x) > half_w or abs(y) > half_h:
            raise top.fail(name, f"({x:g}, {y:g}) mm lies outside the camera's view "
                                 f"(±{half_w:g} × ±{half_h:g} mm)")
    return scene


def load_scene(path: str | Path) -> Scene:
    return parse_scene(load_toml(path, SceneError), str(path))
