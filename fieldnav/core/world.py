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


class PlacedObstacles:
    """The obstacles where they are at one instant, ready for clearance asked many times:
    polygons as the float32 contours pointPolygonTest takes, circles as (x, y, radius)."""

    def __init__(self, contours: list[np.ndarray], circles: list[tuple[float, float, float]]) -> None:
        self._contours = contours
        self._circles = circles
        self._none = not contours and not circles

    def clearance_mm(self, x_mm: float, y_mm: float, robot_radius_mm: float = ROBOT_RADIUS_MM) -> float:
        """What clearance_mm gives for these obstacles, to the bit (the same operations)."""
        if self._none:
            return math.inf
        point = (float(x_mm), float(y_mm))
        nearest = min((-float(cv2.pointPolygonTest(c, point, True)) for c in self._contours), default=math.inf)
        for cx, cy, radius in self._circles:
            nearest = min(nearest, math.hypot(x_mm - cx, y_mm - cy) - radius)
        return nearest - robot_radius_mm


class ObstacleTimeline:
    """A scene's obstacles for a judge that asks their clearance every 10 ms tick: the
    static ones' contours made once, a moving polygon's vertices moved as one array.

    ``at(t_s)`` places them as ``ObstacleShape.at`` does (the same float64 sums, then float32
    for OpenCV as _contour), so clearances come out as clearance_mm's of obstacles_at(t_s).
    """

    def __init__(self, obstacles: tuple[ObstacleShape, ...]) -> None:
        still = [o for o in obstacles if o.motion is None]
        self._moving_polygons = [(np.asarray(o.vertices_mm, dtype=np.float64), o.motion)
                                 for o in obstacles if o.motion is not None and o.kind != "circle"]
        self._moving_circles = [o for o in obstacles if o.motion is not None and o.kind == "circle"]
        self._still_contours = [_contour(o.vertices_mm) for o in still if o.kind != "circle"]
        self._still_circles = [(o.center_mm[0], o.center_mm[1], o.radius_mm) for o in still if o.kind == "circle"]
        self._still = PlacedObstacles(self._still_contours, self._still_circles)

    def at(self, t_s: float) -> PlacedObstacles:
        if not self._moving_polygons and not self._moving_circles:
            return self._still
        contours = list(self._still_contours)
        for vertices, motion in self._moving_polygons:
            dx, dy = motion.offset_mm(t_s)
            contours.append((vertices + (dx, dy)).astype(np.float32).reshape(-1, 1, 2))
        circles = list(self._still_circles)
        for o in self._moving_circles:
            dx, dy = o.motion.offset_mm(t_s)
            circles.append((o.center_mm[0] + dx, o.center_mm[1] + dy, o.radius_mm))
        return PlacedObstacles(contours, circles)


@dataclass
class CollisionCounter:
    """Counts collision episodes: entering contact counts once, however long it lasts."""

    collisions: int = 0
    min_clearance_mm: float = math.inf
    in_contact: bool = False

    def update(self, clearance: float) -> bool:
        self.min_clearance_mm = min(self.min_clearance_mm, clearance)
        touching = clearance < 0.0
        if touching and not self.in_contact:
            self.collisions += 1
        self.in_contact = touching
        return touching
