"""Behaviour arbitration: how much the OA layer's output counts against the DTG layer's (thesis 2.4.3, 2.5.1).

    theta_ref = OA^p * theta_OA + GTr^p * theta_DTG,   OA + GTr = 1          (2.16)

The printed equation shows a 2 beside each weight (in 2.16 and again in 4.2.1); the
exponent p is a parameter (default 2).  OA weights are linear in a turning angle:

    OA = clip((theta_turn - 90°) / 90°, 0, 1)                                (2.17)

Original (2.18): theta_turn is the angle between the velocity (the heading) and the
repulsive force.  The force points from the obstacle point to the robot, so
theta_turn = 180° - |beta_obs|: dead ahead gives OA = 1, abeam or behind gives 0
(as chapter 4.2.1 states).

Modified (2.5.1): theta_turn is replaced by the difference between the obstacle's and
the goal's bearings, and a small difference gives a large OA: the robot keeps turning
around an obstacle that lies between it and the goal (figure 2.10) until the goal
is clear (figure 2.11, goal point 2):

    OA = clip(1 - |beta_obs - beta_goal| / 90°, 0, 1)
"""
from __future__ import annotations

import math

from fieldnav.core.geometry import wrap_angle

RIGHT_ANGLE_RAD = math.pi / 2


def original_weight(obstacle_bearing_rad: float) -> float:
    """OA from the angle between the heading and the repulsive force (2.17, 2.18)."""
    theta_turn = math.pi - abs(obstacle_bearing_rad)
    return min(1.0, max(0.0, (theta_turn - RIGHT_ANGLE_RAD) / RIGHT_ANGLE_RAD))


def modified_weight(obstacle_bearing_rad: float, goal_bearing_rad: float) -> float:
    """OA from the angle between the obstacle and the goal as the robot sees them (2.5.1)."""
    theta_turn = abs(wrap_angle(obstacle_bearing_rad - goal_bearing_rad))
    return min(1.0, max(0.0, 1.0 - theta_turn / RIGHT_ANGLE_RAD))


def proximity_floor(obstacle_distance_mm: float, full_mm: float, none_mm: float) -> float:
    """The least OA weight at this distance: 1 at full_mm and nearer, 0 from none_mm (0: off).

    The layer laws as reconstructed do not depend on distance; the thesis's text says the
    OA output grows as the obstacle comes near (4.2.2), and near a wall the obstacle must win.
    """
    if none_mm <= 0.0:
        return 0.0
    return min(1.0, max(0.0, (none_mm - obstacle_distance_mm) / (none_mm - full_mm)))


def goal_is_nearer(goal_distance_mm: float, obstacle_distance_mm: float) -> bool:
    """The goal-distance rule's test (2.5.1, figure 2.12); both distances from the robot's edge."""
    return goal_distance_mm < obstacle_distance_mm


def combine(theta_oa_rad: float, theta_dtg_rad: float, weight_oa: float, exponent: float) -> float:
    """theta_ref (2.16)."""
    weight_gtr = 1.0 - weight_oa
    return weight_oa ** exponent * theta_oa_rad + weight_gtr ** exponent * theta_dtg_rad
