"""VFH+: the Vector Field Histogram of Ulrich & Borenstein (1998), a baseline for ``fieldnav bench nav``.

I. Ulrich and J. Borenstein, "VFH+: Reliable obstacle avoidance for fast mobile
robots", ICRA 1998. The overhead camera's outline points stand in for the
certainty grid's occupied cells (certainty c = 1), all round the robot.

1. Primary polar histogram (eq. 1-5): each point at distance d, direction beta adds
   m = c^2 (a - b d^2) to every sector within the enlargement angle
   gamma = arcsin(r_rs / d), r_rs = robot radius + safety distance.
2. Binary histogram with hysteresis (eq. 6): blocked above TAU_HIGH, free below
   TAU_LOW, otherwise as in the previous step.
3. Masked histogram (eq. 7-9): a sector is also blocked when an obstacle lies inside
   the circle the robot would turn on to reach it (turning radius r = v / omega_max).
4. Valley selection (eq. 10-13): candidate directions at the edges of wide openings
   (S_MAX sectors in from the edge) and the target direction if inside one; the
   candidate minimising g = MU1 D(c, k_t) + MU2 D(c, heading) + MU3 D(c, previous).
"""
from __future__ import annotations

import math

import numpy as np

from fieldnav.core.geometry import wrap_angle

from .controller import Decision, NavigatorState, empty_trace, stop
from .motion_control import wheel_speeds
from .params import ControllerParams
from .perception import Perception
from .speed_laws import SPEED_LAWS, proximity_speed_cap

SECTOR_RAD = math.radians(5.0)        # alpha: sector width (the paper's 5 deg)
N_SECTORS = 72
WINDOW_MM = 700.0                     # d_max: the active window's radius (robot centre to point)
SAFETY_MM = 25.0                      # d_s: added to the robot's radius for the enlargement
TAU_LOW, TAU_HIGH = 0.3, 0.6          # binary thresholds (eq. 6), on m normalised to 1 at the robot's edge
S_MAX = 8                             # sectors: a valley wider than this is "wide" (eq. 11)
MU1, MU2, MU3 = 5.0, 2.0, 2.0         # cost weights: target, current and previous direction (eq. 13)


def _sector_distance(c1: np.ndarray | int, c2: int) -> np.ndarray:
    d = np.abs(np.asarray(c1) - c2) % N_SECTORS
    return np.minimum(d, N_SECTORS - d)


def vfh_plus(perception: Perception, params: ControllerParams, state: NavigatorState, now_s: float) -> Decision:
    memory = state.memory.setdefault("vfh", {"binary": np.zeros(N_SECTORS, bool), "previous": None})
    state.decisions += 1
    state.last_decision_s = now_s
    trace = empty_trace("vfh+")
    if perception.goal_xy_mm is None:
        return stop(trace)
    centre_distance, goal_bearing = perception.goal_polar()
    r = centre_distance - perception.goal_radius_mm
    trace["goal_dist_mm"] = r
    if r < params.goal_tolerance_mm:
        return stop(trace)
    rr = perception.robot_radius_mm
    rs = rr + SAFETY_MM
    seen = perception.sense_points(WINDOW_MM, math.pi)
    d = np.maximum(seen.centre_distance_mm, rs + 1e-3)
    # Field-frame directions of the points; sector k covers [k alpha, (k+1) alpha).
    beta = np.mod(seen.bearing_rad + perception.robot_theta_rad, 2 * math.pi)
    # m = a - b d^2 with a - b d_max^2 = 0 and m = 1 at the robot's edge (eq. 2), c = 1.
    b = 1.0 / (WINDOW_MM ** 2 - rs ** 2)
    m = np.clip((WINDOW_MM ** 2 - d ** 2) * b, 0.0, None)
    gamma = np.arcsin(np.clip(rs / d, 0.0, 1.0))
    primary = np.zeros(N_SECTORS)
    centres = (np.arange(N_SECTORS) + 0.5) * SECTOR_RAD
    if len(d):
        inside = np.abs(wrap_angle_array(centres[None, :] - beta[:, None])) <= gamma[:, None]   # eq. 5
        primary = np.max(np.where(inside, m[:, None], 0.0), axis=0)   # max, not sum: one wall, one obstacle
    binary = np.where(primary > TAU_HIGH, True, np.where(primary < TAU_LOW, False, memory["binary"]))
    memory["binary"] = binary
    # Masked histogram (eq. 7-9): turning circles at the current speed.
    heading = perception.robot_theta_rad
    omega_max = 2.0 * params.wheel_max_mm_s / params.wheel_base_mm
    v_now = memory.get("v", params.max_speed_mm_s / 2)
    turn_r = max(v_now / omega_max, 1.0)
    masked = binary.copy()
    if len(d):
        px, py = seen.x_mm - perception.robot_xy_mm[0], seen.y_mm - perception.robot_xy_mm[1]
        c, s = math.cos(heading), math.sin(heading)
        right_c = (turn_r * s, -turn_r * c)
        left_c = (-turn_r * s, turn_r * c)
        rel = wrap_angle_array(beta - heading)
        phi_r, phi_l = heading - math.pi, heading + math.pi
        blocks_r = np.hypot(px - right_c[0], py - right_c[1]) < turn_r + rs
        blocks_l = np.hypot(px - left_c[0], py - left_c[1]) < turn_r + rs
        if np.any(blocks_r & (rel <= 0)):
            phi_r = heading + float(np.max(rel[blocks_r & (rel <= 0)]))
        if np.any(blocks_l & (rel > 0)):
            phi_l = heading + float(np.min(rel[blocks_l & (rel > 0)]))
        rel_c = wrap_angle_array(centres - heading)
        masked |= (rel_c < phi_r - heading) | (rel_c > phi_l - heading)
    k_t = int(np.mod(goal_bearing + heading, 2 * math.pi) // SECTOR_RAD)
    k_h = int(np.mod(heading, 2 * math.pi) // SECTOR_RAD)
    candidates = _candidates(masked, k_t)
    if not candidates:
        trace.update(v_mm_s=0.0)
        return stop(trace)   # every direction blocked: stand
    previous = memory["previous"] if memory["previous"] is not None else k_h
    cost = [MU1 * _sector_distance(k, k_t) + MU2 * _sector_distance(k, k_h) + MU3 * _sector_distance(k, previous)
            for k in candidates]
    k = candidates[int(np.argmin(cost))]
    memory["previous"] = k
    theta_ref = wrap_angle((k + 0.5) * SECTOR_RAD - heading)
    v = SPEED_LAWS["distance_cos"](r, theta_ref, params)
    # Slower in a crowded direction (VFH+ section 5: v = v_max (1 - h_c / h_m)).
    v *= max(0.2, 1.0 - float(primary[k]))
    nearest = float(np.min(seen.centre_distance_mm)) - rr if len(d) else math.inf
    v = min(v, proximity_speed_cap(nearest, params))
    memory["v"] = v
    vl, vr = wheel_speeds(v, theta_ref, params)
    trace.update(theta_ref_rad=theta_ref, v_mm_s=v, vl_mm_s=vl, vr_mm_s=vr, obs_dist_mm=nearest)
    return Decision(vl, vr, "drive", trace)


def wrap_angle_array(a: np.ndarray) -> np.ndarray:
    return np.mod(np.asarray(a) + math.pi, 2 * math.pi) - math.pi


def _candidates(masked: np.ndarray, k_t: int) -> list[int]:
    """Candidate sectors (eq. 10-12) of the free valleys of the masked histogram."""
    if masked.all():
        return []
    if not masked.any():
        return [k_t]
    start = int(np.argmax(masked))          # walk round from a blocked sector
    out, k = [], 0
    while k < N_SECTORS:
        i = (start + k) % N_SECTORS
        if masked[i]:
            k += 1
            continue
        first = k
        while k < N_SECTORS and not masked[(start + k) % N_SECTORS]:
            k += 1
        right, left = (start + first) % N_SECTORS, (start + k - 1) % N_SECTORS
        width = k - first
        if width > S_MAX:
            out += [(right + S_MAX // 2) % N_SECTORS, (left - S_MAX // 2) % N_SECTORS]
            if any((start + j) % N_SECTORS == k_t for j in range(first, k)):
                out.append(k_t)
        else:
            out.append((right + width // 2) % N_SECTORS)
    return out
