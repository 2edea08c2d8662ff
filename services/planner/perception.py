"""What one robot knows at one instant: its pose, the goal and the obstacles.

The thesis's robot sees only what lies in its sensor range, a half-disc ahead of it
(thesis 2.3.2, figure 2.2; 3.3.3, figure 3.14).  Bearings here are relative to the
robot's heading, counter-clockwise positive, wrapped to (-pi, pi]; the thesis measured
them clockwise (figure 3.12).

A Perception is built either from what vision published (``from_poses``) or from the
scene's ground truth (``from_scene``), so the same controller runs on both.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from fieldnav._planner_kernels import ffi as _kernels_ffi, lib as _kernels_lib
from fieldnav.core.body import ROBOT_RADIUS_MM
from fieldnav.core.geometry import circle_outline, wrap_angle, wrap_angles
from fieldnav.core.messages import FieldPoses, Obstacle

from .field_walls import field_wall_points

# Obstacles that come without a contour (other robots, circles from a simple vision
# model) are given a circular outline with points at most this far apart, so that the
# closest-point and pie models can see them too.
FALLBACK_OUTLINE_SPACING_MM = 10.0


# Bearings this close to 0 (or to ±pi) count as "exactly ahead" ("exactly behind"):
# below it the side is float noise (a contour point on the heading line comes out at
# ±1e-17 rad), not geometry.
DEAD_AHEAD_RAD = 1e-9


def side_of(bearing_rad: float, tie_side: float) -> float:
    """+1 for a bearing to the left, -1 to the right, ``tie_side`` for one dead ahead or behind."""
    if abs(bearing_rad) <= DEAD_AHEAD_RAD or abs(bearing_rad) >= math.pi - DEAD_AHEAD_RAD:
        return tie_side
    return 1.0 if bearing_rad > 0.0 else -1.0


@dataclass(frozen=True)
class SensedPoints:
    """Obstacle outline points inside the sensor range, with their robot-frame polar coordinates."""

    x_mm: np.ndarray                 # (M,) field frame
    y_mm: np.ndarray                 # (M,)
    centre_distance_mm: np.ndarray   # (M,) from the robot's centre
    bearing_rad: np.ndarray          # (M,) from the heading, CCW positive
    obstacle_index: np.ndarray       # (M,) which entry of Perception.obstacles


class SensedPoint(NamedTuple):
    """One outline point inside the sensor range, as SensedPoints holds it (a tuple: one is made every frame)."""

    x_mm: float
    y_mm: float
    centre_distance_mm: float
    bearing_rad: float
    obstacle_index: int


@dataclass(frozen=True)
class SensedCircles:
    """Obstacles as circles (thesis 2.5.3 figure 2.14) whose centre lies inside the sensor range."""

    centre_xy_mm: np.ndarray         # (M, 2) field frame
    surface_distance_mm: np.ndarray  # (M,) robot centre to the circle's edge
    bearing_rad: np.ndarray          # (M,) bearing of the centre
    obstacle_index: np.ndarray       # (M,)


@dataclass(frozen=True)
class Neighbour:
    """Another robot as this robot sees it: where it is and how fast it moves (the tracker's estimate)."""

    x_mm: float
    y_mm: float
    vx_mm_s: float = 0.0
    vy_mm_s: float = 0.0
    radius_mm: float = ROBOT_RADIUS_MM
    id: int = 0


@dataclass(eq=False)
class Perception:
    robot_xy_mm: tuple[float, float]
    robot_theta_rad: float
    goal_xy_mm: tuple[float, float] | None
    goal_radius_mm: float
    # fieldnav.core.messages.Obstacle; contour_mm may be any (N, 2) array-like, or empty.
    obstacles: list[Obstacle]
    robot_radius_mm: float = ROBOT_RADIUS_MM
    # The field's (width, height) in mm, centred on the origin, when known: its four edges
    # are walls (field_walls.py), seen as outline points like any obstacle's.
    field_size_mm: tuple[float, float] | None = None
    # The other robots with their velocities (team avoidance, team_avoidance.py); each is
    # also the last entries of ``obstacles``, as a circle, for the navigators that know no team.
    neighbours: list[Neighbour] = field(default_factory=list)
    # This robot's own velocity in the field frame and turn rate, when the tracker (or the truth) gives them.
    robot_velocity_mm_s: tuple[float, float] = (0.0, 0.0)
    robot_omega_rad_s: float = 0.0
    # How old the frame is when the planner decides (s): latency compensation (latency.py).
    age_s: float = 0.0
    # This robot's id and each neighbour's: team avoidance gives way by id (0: unknown).
    robot_id: int = 0
    # The ball, when vision (or the truth) sees one: the chase behaviour's (chase.py).
    ball_xy_mm: tuple[float, float] | None = None
    # The obstacles' outlines in one array (_outlines), each of them and then the field's
    # edges ((N, 2) arrays), and them stacked: (points (N, 2), x (N,), y (N,), owner index
    # (N,)); built on first use.
    _outlines_cache: tuple | None = field(default=None, init=False, repr=False)
    _chunks_cache: tuple | None = field(default=None, init=False, repr=False)
    _outline_cache: tuple | None = field(default=None, init=False, repr=False)

    @property
    def field_half_mm(self) -> tuple[float, float] | None:
        """Half the field's size (the camera's view), when known: team avoidance keeps the robot inside."""
        return None if self.field_size_mm is None else (self.field_size_mm[0] / 2.0, self.field_size_mm[1] / 2.0)

    # --- construction -------------------------------------------------------------

    @classmethod
    def from_poses(cls, poses: FieldPoses, robot_id: int, *, include_other_robots: bool = True,
                   robot_radius_mm: float = ROBOT_RADIUS_MM,
                   field_size_mm: tuple[float, float] | None = None) -> "Perception | None":
        """This robot's view of one vision frame; None when the frame is invalid or the robot is not in it.

        Other robots that vision saw are obstacles too (thesis 2.5.3: "modeling other
        robots as circular obstacles in robot soccer").
        """
        if not poses.valid:
            return None
        me = next((r for r in poses.robots if r.id == robot_id and not r.missing), None)
        if me is None:
            return None
        obstacles = list(poses.obstacles)
        neighbours = []
        if include_other_robots:
            neighbours = [Neighbour(r.x_mm, r.y_mm, r.vx_mm_s, r.vy_mm_s, robot_radius_mm, r.id)
                          for r in poses.robots if r.id != robot_id and not r.missing]
            obstacles += [Obstacle(x_mm=n.x_mm, y_mm=n.y_mm, radius_mm=robot_radius_mm) for n in neighbours]
        goal = poses.goal
        return cls(robot_xy_mm=(me.x_mm, me.y_mm), robot_theta_rad=me.theta_rad,
                   goal_xy_mm=None if goal is None else (goal.x_mm, goal.y_mm),
                   goal_radius_mm=0.0 if goal is None else goal.radius_mm,
                   obstacles=obstacles, robot_radius_mm=robot_radius_mm, field_size_mm=field_size_mm,
                   neighbours=neighbours, robot_velocity_mm_s=(me.vx_mm_s, me.vy_mm_s),
                   robot_omega_rad_s=me.omega_rad_s, robot_id=robot_id,
                   ball_xy_mm=None if poses.ball is None else (poses.ball.x_mm, poses.ball.y_mm))

    @classmethod
    def from_scene(cls, scene, robot, t_s: float, *, other_robots=(),
                   robot_radius_mm: float = ROBOT_RADIUS_MM, field_walls: bool = True,
                   robot_omega_rad_s: float = 0.0) -> "Perception":
        """The ground-truth view: obstacles where the scene puts them at t_s.

        ``robot`` (and each of ``other_robots``) is anything with x_mm, y_mm, theta_rad
        (RobotPose, RobotTruth, RobotStart) or an (x_mm, y_mm, theta_rad) tuple; a
        5-tuple (x_mm, y_mm, theta_rad, vx_mm_s, vy_mm_s), or an object with vx_mm_s and
        vy_mm_s, carries its velocity too (zero otherwise), a 6-tuple (..., id) or an object
        with id (or robot_id) its id.
        """
        x, y, theta = _pose_of(robot)
        obstacles = []
        for shape in scene.obstacles_at(t_s):
            obstacles.append(Obstacle(x_mm=shape.center_mm[0], y_mm=shape.center_mm[1],
                                      radius_mm=shape.equal_area_radius_mm(), contour_mm=shape.outline_mm()))
        neighbours = []
        for other in other_robots:
            ox, oy, _ = _pose_of(other)
            neighbours.append(Neighbour(ox, oy, *_velocity_of(other), robot_radius_mm, _id_of(other)))
            obstacles.append(Obstacle(x_mm=ox, y_mm=oy, radius_mm=robot_radius_mm))
        return cls(robot_xy_mm=(x, y), robot_theta_rad=theta,
                   goal_xy_mm=None if scene.goal is None else tuple(scene.goal),
                   goal_radius_mm=0.0 if scene.goal is None else scene.goal_radius_mm, obstacles=obstacles,
                   robot_radius_mm=robot_radius_mm, field_size_mm=scene.field_size_mm if field_walls else None,
                   neighbours=neighbours, robot_velocity_mm_s=_velocity_of(robot),
                   robot_omega_rad_s=robot_omega_rad_s, robot_id=_id_of(robot))

    def shallow_copy(self) -> "Perception":
        """copy.copy's copy, without its generic protocol (the planner makes one every frame)."""
        copied = object.__new__(type(self))
        copied.__dict__.update(self.__dict__)
        return copied

    def without_neighbours(self) -> "Perception":
        """The same view with the other robots left out (they are the last obstacles)."""
        if not self.neighbours:
            return self
        return dataclasses.replace(self, obstacles=self.obstacles[:len(self.obstacles) - len(self.neighbours)],
                                   neighbours=[])

    # --- the goal in the robot's frame (thesis 3.3.2) ----------------------------

    def goal_polar(self) -> tuple[float, float]:
        """(centre distance mm, bearing rad) of the goal; the goal must exist."""
        dx = self.goal_xy_mm[0] - self.robot_xy_mm[0]
        dy = self.goal_xy_mm[1] - self.robot_xy_mm[1]
        return math.hypot(dx, dy), wrap_angle(math.atan2(dy, dx) - self.robot_theta_rad)

    # --- obstacles in the sensor range (thesis 2.3.2, 3.3.3) ----------------------

    def outline_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Every obstacle's outline stacked: (N, 2) points and (N,) obstacle indices."""
        points, _, _, owners = self._outline()
        return points, owners

    def _outlines(self) -> tuple[np.ndarray, list[int], bytes]:
        """Each obstacle's outline (one round a circle for an obstacle without a contour), one
        after the other in one contiguous (M, 2) float array; each one's number of points; and
        for each whether it is densified (densify_closed_outline) before it is sensed: those
        that came as contours."""
        if self._outlines_cache is None:
            points, counts = _contours_of(self.obstacles)
            dense = bytes(n > 0 for n in counts)
            if not all(counts):   # circles made up for those without a contour
                parts, start = [], 0
                for o, n in zip(self.obstacles, counts):
                    parts.append(points[start:start + n] if n else
                                 circle_outline(o.x_mm, o.y_mm, o.radius_mm, FALLBACK_OUTLINE_SPACING_MM))
                    start += n
                points = np.ascontiguousarray(np.concatenate(parts))
                counts = [len(part) for part in parts]
            self._outlines_cache = (points, counts, dense)
        return self._outlines_cache

    def _chunks(self) -> tuple[list[np.ndarray], list[bool]]:
        """Each obstacle's outline (obstacle i's is chunk i), then the field's edges, one chunk
        each; and for each whether it is densified before it is sensed."""
        if self._chunks_cache is None:
            points, counts, dense = self._outlines()
            ends = np.cumsum(counts)
            chunks = [points[end - n:end] for end, n in zip(ends, counts)]
            dense = [bool(d) for d in dense]
            if self.field_size_mm is not None:   # the edges: owners after the obstacles, one per edge
                edges = field_wall_points(self.field_size_mm)
                chunks += edges
                dense += [False] * len(edges)
            self._chunks_cache = (chunks, dense)
        return self._chunks_cache

    def _outline(self) -> tuple:
        if self._outline_cache is None:
            chunks, dense = self._chunks()
            self._outline_cache = _stacked_outline([densified(c) if d else c for c, d in zip(chunks, dense)])
        return self._outline_cache

    def sense_points(self, range_mm: float, half_angle_rad: float) -> SensedPoints:
        """Outline points within range_mm of the robot's centre and within ±half_angle of its heading."""
        _, x, y, owners = self._outline()
        dx = x - self.robot_xy_mm[0]
        dy = y - self.robot_xy_mm[1]
        distance_sq = dx * dx + dy * dy
        # The range first: most outline points (the field's edges, far obstacles) lie outside
        # it, and the bearing's arctan2 is the costly part.
        near = np.flatnonzero(distance_sq <= range_mm * range_mm)
        dx, dy = dx[near], dy[near]
        # Rotating into the robot's frame makes arctan2 return the bearing already wrapped.
        c, s = math.cos(self.robot_theta_rad), math.sin(self.robot_theta_rad)
        bearing = np.arctan2(dy * c - dx * s, dx * c + dy * s)
        ahead = np.abs(bearing) <= half_angle_rad
        seen = near[ahead]
        return SensedPoints(x[seen], y[seen], np.sqrt(distance_sq[seen]), bearing[ahead], owners[seen])

    def closest_sensed_point(self, range_mm: float, half_angle_rad: float) -> SensedPoint | None:
        """The point of sense_points's with the least centre distance (the first of them), or None.

        The same point, from each outline as it came, densified on the way (sensing.c): the
        closest-point model asks for nothing else, and densifying and stacking the outlines,
        which vision's change from frame to frame, cost more than the search."""
        points, counts, dense = self._outlines()
        edges, edge_lengths, n_edges = (_kernels_ffi.NULL, _kernels_ffi.NULL, 0) if self.field_size_mm is None \
            else _edge_pointers(self.field_size_mm)
        found = _kernels_ffi.new("double[5]")   # outline, x, y, centre distance, bearing
        status = _kernels_lib.closest_sensed_point(
            _kernels_ffi.from_buffer("double[]", points), _kernels_ffi.new("int32_t[]", counts),
            _kernels_ffi.from_buffer("uint8_t[]", dense), len(counts), edges, edge_lengths, n_edges,
            FALLBACK_OUTLINE_SPACING_MM, self.robot_xy_mm[0], self.robot_xy_mm[1],
            math.cos(self.robot_theta_rad), math.sin(self.robot_theta_rad), range_mm * range_mm, half_angle_rad, found)
        if status < 0:
            ends = np.cumsum(counts)
            bad = next(i for i, (end, n) in enumerate(zip(ends, counts)) if not np.isfinite(points[end - n:end]).all())
            raise ValueError(f"obstacles[{bad}].contour_mm: a point is not finite")
        if not status:
            return None
        return SensedPoint(found[1], found[2], found[3], found[4], int(found[0]))

    def sense_circles(self, range_mm: float, half_angle_rad: float) -> SensedCircles:
        """Circles whose centre is within ±half_angle and whose edge is within range_mm (thesis 3.3.3)."""
        if not self.obstacles:
            return SensedCircles(np.empty((0, 2)), np.empty(0), np.empty(0), np.empty(0, dtype=np.intp))
        centres = np.array([(o.x_mm, o.y_mm) for o in self.obstacles], dtype=float)
        radii = np.array([o.radius_mm for o in self.obstacles], dtype=float)
        dx = centres[:, 0] - self.robot_xy_mm[0]
        dy = centres[:, 1] - self.robot_xy_mm[1]
        surface = np.hypot(dx, dy) - radii
        bearing = wrap_angles(np.arctan2(dy, dx) - self.robot_theta_rad)
        seen = (surface <= range_mm) & (np.abs(bearing) <= half_angle_rad)
        return SensedCircles(centres[seen], surface[seen], bearing[seen], np.flatnonzero(seen))


_STACKED: list = [None]   # the last outline stacked: (its chunks, the stack)


def _stacked_outline(chunks: list[np.ndarray]) -> tuple:
    """The chunks' points stacked, with contiguous columns (the per-frame arithmetic runs on
    them) and each point's owner (its chunk's index); the last frame's again when it was made
    of the same chunks (densified and field_wall_points hand out the same arrays for the
    same outlines: a still obstacle's, frame after frame)."""
    last = _STACKED[0]
    if last is not None and len(last[0]) == len(chunks) and all(a is b for a, b in zip(last[0], chunks)):
        return last[1]
    points = np.vstack(chunks) if chunks else np.empty((0, 2))
    owner = np.repeat(np.arange(len(chunks), dtype=np.intp), [len(c) for c in chunks]) if chunks \
        else np.empty(0, dtype=np.intp)
    stack = (points, np.ascontiguousarray(points[:, 0]), np.ascontiguousarray(points[:, 1]), owner)
    for array in stack:
        array.flags.writeable = False   # shared between perceptions: nobody may change it
    if all(not c.flags.writeable for c in chunks):   # only arrays nobody changes are matched by identity
        _STACKED[0] = (chunks, stack)
    return stack




def _first_unbounded(points: np.ndarray, counts: list[int]) -> int:
    ends = np.cumsum(counts)
    return next(i for i, (end, n) in enumerate(zip(ends, counts)) if not np.isfinite(points[end - n:end]).all())


_EDGE_POINTERS: dict[tuple, tuple] = {}   # field size -> (C pointers, lengths, count, the edges' arrays kept alive)


def _edge_pointers(field_size_mm: tuple[float, float]) -> tuple:
    """The field's edges (field_wall_points) as sensing.c takes them, remembered per field size."""
    key = (float(field_size_mm[0]), float(field_size_mm[1]))
    if key not in _EDGE_POINTERS:
        edges = field_wall_points(field_size_mm)
        pointers = _kernels_ffi.new("double *[]", [_kernels_ffi.cast("double *", _kernels_ffi.from_buffer("double[]", e))
                                                    for e in edges])
        _EDGE_POINTERS[key] = (pointers, _kernels_ffi.new("int32_t[]", [len(e) for e in edges]), len(edges), edges)
    return _EDGE_POINTERS[key][:3]


def _contours_of(obstacles: list[Obstacle]) -> tuple[np.ndarray, list[int]]:
    """Every obstacle's contour in one contiguous (M, 2) float array, and each one's number of points.

    Vision's contours (lists of [x, y] lists, every frame) are read in one pass over all of
    them: one at a time, reading them cost more than the closest-point search. Any other, or
    one that is no list of [x, y] points, is read by _contour_array, which names a bad one."""
    contours = [o.contour_mm for o in obstacles]
    if not any(isinstance(c, np.ndarray) for c in contours):
        try:
            if set(map(len, itertools.chain.from_iterable(contours))) <= {2}:
                counts = [len(c) for c in contours]
                flat = np.fromiter(itertools.chain.from_iterable(itertools.chain.from_iterable(contours)), float,
                                   count=2 * sum(counts))
                return flat.reshape(-1, 2), counts
        except (TypeError, ValueError):
            pass   # named below
    arrays = [_contour_array(c, i) for i, c in enumerate(contours)]
    points = np.ascontiguousarray(np.concatenate(arrays), dtype=float) if arrays else np.empty((0, 2))
    return points, [len(a) for a in arrays]


_DENSIFIED: dict[bytes, np.ndarray] = {}
DENSIFIED_CACHE_SIZE = 256   # outlines remembered; a static obstacle's outline repeats frame after frame


def densified(points: np.ndarray) -> np.ndarray:
    """densify_closed_outline, remembered for outlines seen before (vision reports a
    still obstacle with the same vertices in most frames)."""
    key = points.tobytes()
    dense = _DENSIFIED.get(key)
    if dense is None:
        if len(_DENSIFIED) >= DENSIFIED_CACHE_SIZE:
            _DENSIFIED.pop(next(iter(_DENSIFIED)))
        dense = _DENSIFIED[key] = densify_closed_outline(points)
        dense.flags.writeable = False   # shared between perceptions: nobody may change it
    return dense


def densify_closed_outline(points: np.ndarray,
                           spacing_mm: float = FALLBACK_OUTLINE_SPACING_MM) -> np.ndarray:
    """A closed outline with points at most ``spacing_mm`` apart along every edge.

    Vision reports an obstacle's outline as the vertices of a simplified polygon
    (an 800 mm wall is 4 corners); the closest-point and pie models look for the
    nearest outline *point*, so without this they would see only the corners and
    drive into the middle of a wall.  Outlines that are already dense come back as they are.
    """
    if len(points) < 2:
        return points
    edges = np.roll(points, -1, axis=0) - points
    counts = np.maximum(1, np.ceil(np.hypot(edges[:, 0], edges[:, 1]) / spacing_mm)).astype(np.intp)
    if counts.max() == 1:
        return points
    edge = np.repeat(np.arange(len(points)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    fraction = (np.arange(len(edge)) - first) / counts[edge]
    return points[edge] + fraction[:, None] * edges[edge]


def _contour_array(contour, index: int) -> np.ndarray:
    """An obstacle contour as an (N, 2) float array; decoded messages carry lists of [x, y]."""
    if len(contour) == 0:
        return np.empty((0, 2))
    if not isinstance(contour, np.ndarray) and min(map(len, contour)) == 2 == max(map(len, contour)):
        # Twice as fast as np.asarray on a list of pairs, and this runs every frame.
        return np.fromiter(itertools.chain.from_iterable(contour), float, count=2 * len(contour)).reshape(-1, 2)
    try:
        array = np.asarray(contour, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(f"obstacles[{index}].contour_mm: expected a list of [x, y] points")
    return array


def _pose_of(robot) -> tuple[float, float, float]:
    if isinstance(robot, (tuple, list)):
        x, y, theta = robot[:3]
        return float(x), float(y), float(theta)
    return float(robot.x_mm), float(robot.y_mm), float(robot.theta_rad)



def _velocity_of(robot) -> tuple[float, float]:
    if isinstance(robot, (tuple, list)):
        return (float(robot[3]), float(robot[4])) if len(robot) >= 5 else (0.0, 0.0)
    return float(getattr(robot, "vx_mm_s", 0.0)), float(getattr(robot, "vy_mm_s", 0.0))


def _id_of(robot) -> int:
    if isinstance(robot, (tuple, list)):
        return int(robot[5]) if len(robot) >= 6 else 0
    return int(getattr(robot, "id", getattr(robot, "robot_id", 0)))
