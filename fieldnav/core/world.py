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
