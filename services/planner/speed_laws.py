"""The robot's linear speed V (thesis 2.4.4, 2.5.2).

    constant     : V = V_max                         ([6]: a constant velocity reference)
    distance     : V = K_pr * r                      (classical: speed grows with goal distance)
    distance_cos : V = K_pr * r * cos(sat(theta_ref)) (2.23; sat clamps to ±80°)

The cos law slows the robot down exactly when it must turn sharply (figure 2.13), and
the saturation keeps a small non-zero speed so that it never spins on one spot.  Every
law is then held within [V_min, V_max].
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:   # params.py takes its choices of model and law from the tables here
    from .params import ControllerParams


def _clamp(v: float, params: ControllerParams) -> float:
    return min(params.max_speed_mm_s, max(params.min_speed_mm_s, v))


def constant_speed(goal_distance_mm: float, theta_ref_rad: float, params: ControllerParams) -> float:
    return params.max_speed_mm_s


def distance_speed(goal_distance_mm: float, theta_ref_rad: float, params: ControllerParams) -> float:
    return _clamp(params.speed_gain_per_s * max(goal_distance_mm, 0.0), params)


def distance_cos_speed(goal_distance_mm: float, theta_ref_rad: float, params: ControllerParams) -> float:
    limit = params.theta_ref_saturation_rad
    saturated = min(limit, max(-limit, theta_ref_rad))
    return _clamp(params.speed_gain_per_s * max(goal_distance_mm, 0.0) * math.cos(saturated), params)


def proximity_speed_cap(obstacle_distance_mm: float, params: ControllerParams) -> float:
    """The highest speed at this obstacle distance: V_min at slowdown_stop_mm, V_max from slowdown_full_mm.

    2.5.2: "when robot is close to an obstacle, slowing it down will let it safely avoid
    the obstacle"; the cos law alone slows only for sharp turns, not for near walls.
    """
    if params.slowdown_full_mm <= 0.0:
        return params.max_speed_mm_s
    fraction = (obstacle_distance_mm - params.slowdown_stop_mm) / (params.slowdown_full_mm - params.slowdown_stop_mm)
    return params.min_speed_mm_s + (params.max_speed_mm_s - params.min_speed_mm_s) * min(1.0, max(0.0, fraction))


SPEED_LAWS = {
    "constant": constant_speed,
    "distance": distance_speed,
    "distance_cos": distance_cos_speed,
}
