"""Ground-truth geometry of the emulated world: clearance and collisions.

Collisions are judged here, from the scene's geometry and the robot's true pose,
never from what the controller believed.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from fieldnav.core.body import ROBOT_RADIUS_MM
from fieldnav.core.scene import ObstacleShape


@functools.lru_cache(maxsize=256)
def _contour(vertices_mm: tuple) -> np.ndarray:
    """A polygon's vertices as OpenCV wants them; built once per polygon, asked for every tick."""
    return np.asarray(vertices_mm, dtype=np.float32).reshape(-1, 1, 2)


def distance_to_obstacle_mm(obstacle: ObstacleShape, x_mm: float, y_mm: float) -> float:
    """Signed distance from a point to an obstacle's boundary: negative inside it."""
    if obstacle.kind == "circle":
        return math.hypot(x_mm - obstacle.center_mm[0], y_mm - obstacle.center_mm[1]) - obstacle.radius_mm
    # pointPolygonTest is positive inside; we want positive outside.
    return -float(cv2.pointPolygonTest(_contour(obstacle.vertices_mm), (float(x_mm), float(y_mm)), True))


def clearance_mm(obstacles: tuple[ObstacleShape, ...], x_mm: float, y_mm: float,
                 robot_radius_mm: float = ROBOT_RADIUS_MM) -> float:
    """Gap between the robot's body and the nearest obstacle (negative: overlapping)."""
    if not obstacles:
        return math.inf
    return min(distance_to_obstacle_mm(o, x_mm, y_mm) for o in obstacles) - robot_radius_mm


# A polygon's bounding circle is made this much larger (mm) than its farthest vertex, so that
# the distance to it stays below the exact distance to the polygon despite float32 contours.
BOUND_SLACK_MM = 0.01


class _Polygon:
    """A polygon at one instant: its bounding circle, and its contour once asked for."""

    __slots__ = ("centre_x", "centre_y", "reach_mm", "_vertices", "_offset", "_contour")

    def __init__(self, centre_x: float, centre_y: float, reach_mm: float, contour: np.ndarray | None,
                 vertices: np.ndarray | None = None, offset_mm: tuple[float, float] = (0.0, 0.0)) -> None:
        self.centre_x, self.centre_y, self.reach_mm = centre_x, centre_y, reach_mm
        self._contour = contour
        self._vertices, self._offset = vertices, offset_mm   # a moving one's: where it started, how far it went

    def distance_mm(self, point: tuple[float, float]) -> float:
        """Signed distance to the boundary (negative inside), as distance_to_obstacle_mm."""
        if self._contour is None:
            self._contour = (self._vertices + self._offset).astype(np.float32).reshape(-1, 1, 2)
        return -float(cv2.pointPolygonTest(self._contour, point, True))


@dataclass
class StillMemo:
    """What one robot's last look at the still obstacles found: where it stood and a lower
    bound of its distance to the nearest of them (mm, before the robot's radius)."""

    x_mm: float = math.nan
    y_mm: float = math.nan
    nearest_mm: float = -math.inf


def _nearest_mm(polygons: list[_Polygon], circles: list[tuple[float, float, float]], x_mm: float, y_mm: float,
                skip_beyond_mm: float) -> float:
    """Distance from a point to the nearest of these obstacles; a polygon whose bounding
    circle lies beyond skip_beyond_mm counts with the distance to that circle instead."""
    point = (float(x_mm), float(y_mm))
    nearest = math.inf
    # min() by comparisons (the same least, NaN and all): asked for every obstacle every tick.
    for polygon in polygons:
        bound = math.hypot(x_mm - polygon.centre_x, y_mm - polygon.centre_y) - polygon.reach_mm
        distance = bound if bound > skip_beyond_mm else polygon.distance_mm(point)
        if distance < nearest:
            nearest = distance
    for cx, cy, radius in circles:
        distance = math.hypot(x_mm - cx, y_mm - cy) - radius
        if distance < nearest:
            nearest = distance
    return nearest


class PlacedObstacles:
    """The obstacles where they are at one instant, ready for clearance asked many times."""

    def __init__(self, still: tuple[list[_Polygon], list[tuple[float, float, float]]],
                 moving: tuple[list[_Polygon], list[tuple[float, float, float]]] = ([], [])) -> None:
        self._still, self._moving = still, moving
        self._none = not (still[0] or still[1] or moving[0] or moving[1])
        self._any_moving = bool(moving[0] or moving[1])

    def clearance_mm(self, x_mm: float, y_mm: float, exact_up_to_mm: float = math.inf,
                     memo: StillMemo | None = None, robot_radius_mm: float = ROBOT_RADIUS_MM) -> float:
        """What clearance_mm gives for these obstacles, to the bit (the same operations, the
        same least), if that is at most exact_up_to_mm; above it, maybe a lower bound that is
        above it too.

        A judge that keeps only the least clearance and whether it is negative is told the
        same by that bound (exact_up_to_mm: the least so far, or 0). So a polygon whose
        bounding circle is far enough away costs one hypot instead of pointPolygonTest, and
        with a robot's memo the still obstacles cost one hypot while the robot is nearer to
        where it last looked than it was to them: the distance to a fixed set changes by no
        more than the point moves.
        """
        if self._none:
            return math.inf
        skip_beyond_mm = exact_up_to_mm + robot_radius_mm
        still = -math.inf
        if memo is not None:
            still = memo.nearest_mm - math.hypot(x_mm - memo.x_mm, y_mm - memo.y_mm) - BOUND_SLACK_MM
        if not still > skip_beyond_mm:
            still = _nearest_mm(*self._still, x_mm, y_mm, skip_beyond_mm)
            if memo is not None:
                memo.x_mm, memo.y_mm, memo.nearest_mm = x_mm, y_mm, still
        if not self._any_moving:   # min(still, inf): still
            return still - robot_radius_mm
        return min(still, _nearest_mm(*self._moving, x_mm, y_mm, skip_beyond_mm)) - robot_radius_mm


def _bounding_circle(vertices: np.ndarray) -> tuple[float, float, float]:
    """(centre x, centre y, radius) of a circle holding every vertex, BOUND_SLACK_MM to spare."""
    centre = vertices.mean(axis=0)
    reach = float(np.max(np.hypot(vertices[:, 0] - centre[0], vertices[:, 1] - centre[1])))
    return float(centre[0]), float(centre[1]), reach + BOUND_SLACK_MM


class ObstacleTimeline:
    """A scene's obstacles for a judge that asks their clearance every 10 ms tick: the
    still ones' contours made once, a moving polygon's vertices moved as one array and
    made a contour only when its bounding circle is near enough to matter.

    ``at(t_s)`` places them as ``ObstacleShape.at`` does (the same float64 sums, then float32
    for OpenCV as _contour), so clearances come out as clearance_mm's of obstacles_at(t_s).
    """

    def __init__(self, obstacles: tuple[ObstacleShape, ...]) -> None:
        polygons = [o for o in obstacles if o.kind != "circle"]
        self._still_polygons = [_Polygon(*_bounding_circle(np.asarray(o.vertices_mm, dtype=np.float64)),
                                         _contour(o.vertices_mm))
                                for o in polygons if o.motion is None]
        self._moving_polygons = [(np.asarray(o.vertices_mm, dtype=np.float64), o.motion)
                                 for o in polygons if o.motion is not None]
        self._moving_bounds = [_bounding_circle(vertices) for vertices, _ in self._moving_polygons]
        self._moving_circles = [o for o in obstacles if o.motion is not None and o.kind == "circle"]
        self._still_circles = [(o.center_mm[0], o.center_mm[1], o.radius_mm)
                               for o in obstacles if o.motion is None and o.kind == "circle"]
        self._still = PlacedObstacles((self._still_polygons, self._still_circles))
        self._last: tuple[list, PlacedObstacles] | None = None   # the moving ones' offsets, placed
        # From this time on no obstacle moves (every motion has stopped): where they stopped.
        self._settled_s = max((o.motion.stop_s for o in obstacles if o.motion is not None), default=-math.inf)
        self._settled: PlacedObstacles | None = None

    def at(self, t_s: float) -> PlacedObstacles:
        if not self._moving_polygons and not self._moving_circles:
            return self._still
        if self._settled is not None and t_s >= self._settled_s:
            return self._settled
        placed = self._placed_at(t_s)
        if t_s >= self._settled_s:
            self._settled = placed
        return placed

    def _placed_at(self, t_s: float) -> PlacedObstacles:
        offsets = [motion.offset_mm(t_s) for _, motion in self._moving_polygons] + \
                  [o.motion.offset_mm(t_s) for o in self._moving_circles]
        if self._last is not None and self._last[0] == offsets:
            return self._last[1]    # before their start, after their stop: where they were (contours kept)
        polygons = [_Polygon(bx + dx, by + dy, reach, None, vertices, (dx, dy))
                    for (vertices, _), (bx, by, reach), (dx, dy) in zip(self._moving_polygons, self._moving_bounds, offsets)]
        circles = [(o.center_mm[0] + dx, o.center_mm[1] + dy, o.radius_mm)
                   for o, (dx, dy) in zip(self._moving_circles, offsets[len(self._moving_polygons):])]
        placed = PlacedObstacles((self._still_polygons, self._still_circles), (polygons, circles))
        self._last = (offsets, placed)
        return placed


@dataclass
class CollisionCounter:
    """Counts collision episodes: entering contact counts once, however long it lasts."""

    collisions: int = 0
    min_clearance_mm: float = math.inf
    in_contact: bool = False

    def update(self, clearance: float) -> bool:
        if clearance < self.min_clearance_mm:    # min(), asked every tick
            self.min_clearance_mm = clearance
        touching = clearance < 0.0
        if touching and not self.in_contact:
            self.collisions += 1
        self.in_contact = touching
        return touching
