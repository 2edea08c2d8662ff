"""Which one point stands for all obstacles in the OA layer (thesis 2.5.3, 3.3.3, 4.2-4.3).

    circles       : every obstacle is a circle (centre, radius); the closest circle
                    counts, its bearing is its centre's, its distance is centre distance
                    minus both radii (3.3.3, experiments 1-3).
    closest_point : the closest outline point of any obstacle in the sensor range
                    (figure 4.5, experiments 4-10).
    pies          : the sensor range is cut into pies; each pie's closest point is a
                    candidate; on the side of the overall closest point, the candidate
                    asking for the largest |theta_OA| is taken (figure 2.16, experiment 11).

Distances are from the robot's edge (centre distance minus the robot radius), as the
thesis measured them (3.3.2).  Only what lies inside the sensor range counts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .layers import oa_turn_magnitudes
from .perception import DEAD_AHEAD_RAD, Perception, side_of

if TYPE_CHECKING:   # params.py takes its choices of model and law from the tables here
    from .params import ControllerParams


@dataclass(frozen=True)
class ObstacleView:
    point_xy_mm: tuple[float, float]  # field frame; a circle's centre in the circles model
    bearing_rad: float                # from the heading, CCW positive
    distance_mm: float                # robot edge to the representative
    nearest_distance_mm: float        # robot edge to the nearest sensed obstacle (goal-distance rule)
    dead_ahead_side: float            # +1 left / -1 right: where to turn if bearing is exactly 0


def circles(perception: Perception, params: ControllerParams, goal_side: float) -> ObstacleView | None:
    seen = perception.sense_circles(params.sensor_range_mm, params.sensor_half_angle_rad)
    if seen.bearing_rad.size == 0:
        return None
    distance = seen.surface_distance_mm - perception.robot_radius_mm
    i = int(np.argmin(distance))
    return ObstacleView(point_xy_mm=(float(seen.centre_xy_mm[i, 0]), float(seen.centre_xy_mm[i, 1])),
                        bearing_rad=float(seen.bearing_rad[i]), distance_mm=float(distance[i]),
                        nearest_distance_mm=float(distance[i]), dead_ahead_side=goal_side)


def closest_point(perception: Perception, params: ControllerParams, goal_side: float) -> ObstacleView | None:
    seen = perception.closest_sensed_point(params.sensor_range_mm, params.sensor_half_angle_rad)
    if seen is None:
        return None
    distance = seen.centre_distance_mm - perception.robot_radius_mm
    return ObstacleView(point_xy_mm=(seen.x_mm, seen.y_mm), bearing_rad=seen.bearing_rad, distance_mm=distance,
                        nearest_distance_mm=distance, dead_ahead_side=goal_side)


def closest_in_each_group(group: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """Index of the smallest distance in each group (groups are small non-negative integers)."""
    # One sort on a combined key orders by group, then by distance within a group.
    key = group * (float(distance.max()) + 1.0) + distance
    order = np.argsort(key)
    ordered_groups = group[order]
    first = np.empty(len(order), dtype=bool)
    first[0] = True
    np.not_equal(ordered_groups[1:], ordered_groups[:-1], out=first[1:])
    return order[first]


def pies(perception: Perception, params: ControllerParams, goal_side: float) -> ObstacleView | None:
    seen = perception.sense_points(params.sensor_range_mm, params.sensor_half_angle_rad)
    if seen.bearing_rad.size == 0:
        return None
    half_angle, width = params.sensor_half_angle_rad, params.pie_width_rad
    pie_count = max(1, math.ceil(2.0 * half_angle / width - 1e-9))
    pie = np.minimum(((seen.bearing_rad + half_angle) * (1.0 / width)).astype(np.intp), pie_count - 1)
    candidates = closest_in_each_group(pie, seen.centre_distance_mm)
    closest = int(np.argmin(seen.centre_distance_mm))
    closest_bearing = float(seen.bearing_rad[closest])
    closest_is_ahead = abs(closest_bearing) <= DEAD_AHEAD_RAD
    side = side_of(closest_bearing, goal_side)
    # Candidates dead ahead belong to both sides.
    on_side = candidates[(seen.bearing_rad[candidates] * side >= 0.0)
                         | (np.abs(seen.bearing_rad[candidates]) <= DEAD_AHEAD_RAD)]
    j = on_side[int(np.argmax(oa_turn_magnitudes(seen.bearing_rad[on_side], params.oa_gain)))]
    # A representative dead ahead is turned away from the side the closest point is on.
    dead_ahead_side = goal_side if closest_is_ahead else -side
    return ObstacleView(point_xy_mm=(float(seen.x_mm[j]), float(seen.y_mm[j])),
                        bearing_rad=float(seen.bearing_rad[j]),
                        distance_mm=float(seen.centre_distance_mm[j]) - perception.robot_radius_mm,
                        nearest_distance_mm=float(seen.centre_distance_mm[closest]) - perception.robot_radius_mm,
                        dead_ahead_side=dead_ahead_side)


OBSTACLE_MODELS = {
    "circles": circles,
    "closest_point": closest_point,
    "pies": pies,
}
