"""The classical potential field: the baseline the thesis argues against (thesis 1.2.4.4, 2.3.3).

All forces are added, F = F_goal + sum_i F_obs,i (2.1, 2.2), and the robot steers along
the resultant: theta_ref is its bearing (full circle, not limited to ±90°).  Each
obstacle in the sensor range contributes once, through its closest outline point (2.1:
"representative point of obstacle (e.g., ... point of obstacle closest to the robot)").

Speed comes from the resultant's magnitude (2.4.4: "the velocity is taken to be
proportional to the magnitude of the resultant force ... the velocity becomes
proportional to the distance to the goal"): V = K_pr * sqrt(|F| / B), which is exactly
K_pr * r with no obstacle in range.  V is held within [0, V_max]: no minimum speed, so
the robot comes to rest where the forces cancel (the method's local minima, thesis 1.2.4.4).
"""
from __future__ import annotations

import math

import numpy as np

from . import layers
from .controller import Decision, NavigatorState, empty_trace, stop
from .motion_control import wheel_speeds
from .obstacle_models import closest_in_each_group
from .params import ControllerParams
from .perception import Perception

NAME = "classical"


def classical(perception: Perception, params: ControllerParams, state: NavigatorState, now_s: float) -> Decision:
    state.decisions += 1
    state.last_decision_s = now_s
    trace = empty_trace(NAME)
    if perception.goal_xy_mm is None:
        return stop(trace)
    centre_distance, goal_bearing = perception.goal_polar()
    r = centre_distance - perception.goal_radius_mm
    goal_fr, goal_ftheta = layers.goal_force(r, goal_bearing, params.attraction_b_per_mm2)
    trace.update(goal_dist_mm=r, goal_fr=goal_fr, goal_ftheta=goal_ftheta, theta_dtg_rad=goal_bearing)
    if r < params.goal_tolerance_mm:
        return stop(trace)

    obs_fr, obs_ftheta = 0.0, 0.0
    seen = perception.sense_points(params.sensor_range_mm, params.sensor_half_angle_rad)
    if seen.bearing_rad.size:
        closest_of_each = closest_in_each_group(seen.obstacle_index, seen.centre_distance_mm)
        distance = np.maximum(seen.centre_distance_mm[closest_of_each] - perception.robot_radius_mm,
                              layers.MIN_FORCE_DISTANCE_MM)
        bearing = seen.bearing_rad[closest_of_each]
        magnitude = params.repulsion_a_mm2 / distance ** 2
        obs_fr = float(-np.sum(magnitude * np.cos(bearing)))
        obs_ftheta = float(-np.sum(magnitude * np.sin(bearing)))
        nearest = int(np.argmin(seen.centre_distance_mm))
        trace.update(obs_fr=obs_fr, obs_ftheta=obs_ftheta,
                     obs_dist_mm=float(seen.centre_distance_mm[nearest]) - perception.robot_radius_mm,
                     theta_oa_rad=math.atan2(obs_ftheta, obs_fr),
                     obs_point_mm=[float(seen.x_mm[nearest]), float(seen.y_mm[nearest])])

    f_r, f_theta = goal_fr + obs_fr, goal_ftheta + obs_ftheta
    magnitude = math.hypot(f_r, f_theta)
    theta_ref = math.atan2(f_theta, f_r)
    v = min(params.max_speed_mm_s, params.speed_gain_per_s * math.sqrt(magnitude / params.attraction_b_per_mm2))
    vl, vr = wheel_speeds(v, theta_ref, params)
    # No arbitration here; the weights report each force's share of the summed magnitudes.
    goal_share = math.hypot(goal_fr, goal_ftheta)
    obs_share = math.hypot(obs_fr, obs_ftheta)
    weight_oa = obs_share / (obs_share + goal_share) if obs_share + goal_share > 0 else 0.0
    trace.update(weight_oa=weight_oa, weight_gtr=1.0 - weight_oa, theta_ref_rad=theta_ref,
                 v_mm_s=v, vl_mm_s=vl, vr_mm_s=vr)
    return Decision(vl, vr, "drive", trace)
