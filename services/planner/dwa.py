"""The dynamic window approach (Fox, Burgard & Thrun 1997), a baseline for ``fieldnav bench nav``.

D. Fox, W. Burgard and S. Thrun, "The dynamic window approach to collision
avoidance", IEEE Robotics & Automation Magazine 4(1), 1997.

Search space (section 3): circular arcs (v, omega), restricted to
- the dynamic window V_d = [v_a - a_v dt, v_a + a_v dt] x [w_a - a_w dt, w_a + a_w dt]
  (eq. 15), the velocities reachable within one control period dt from the current ones
  (the ones it commanded: the firmware's PI loop follows them within a frame);
- admissible velocities V_a (eq. 14): v <= sqrt(2 dist(v, w) a_v), where dist(v, w) is the
  distance along the arc before the body touches an outline point, from our own check
  along the simulated arc (sampled every SIM_STEP_S over SIM_HORIZON_S). An arc that
  would touch later is admissible as long as the robot can still brake before it: that
  is what lets DWA drive close past obstacles. An arc only counts as touching where the
  gap shrinks below zero, so a robot already within SAFETY_MM can still turn away.
Objective (eq. 16): G = sigma(ALPHA heading + BETA dist + GAMMA velocity), each term
normalised to [0, 1] over the admissible samples: heading is 180 deg minus the angle
between the robot's heading and the goal at the arc's pose after HEADING_AT_S, dist the
free distance along the arc (capped at DIST_CAP_MM), velocity v. Pure DWA is local:
a goal straight behind a wall is a local minimum (Fox et al., section 6), which is what
this baseline shows on the U-traps.
"""
from __future__ import annotations

import math

import numpy as np

from fieldnav.core.geometry import wrap_angle

from .controller import Decision, NavigatorState, empty_trace, stop
from .params import ControllerParams
from .perception import Perception

ACCEL_MM_S2 = 400.0          # a_v: translational acceleration limit
ANG_ACCEL_RAD_S2 = 4.0       # a_w: rotational acceleration limit
CONTROL_PERIOD_S = 0.1       # dt: one camera frame at 10 fps
V_SAMPLES, W_SAMPLES = 7, 15
SIM_HORIZON_S = 2.0          # arcs are simulated this far ahead ...
SIM_STEP_S = 0.1             # ... at this step
SAFETY_MM = 15.0             # the body plus this counts as touching
LATENCY_S = 0.25             # vision's delay plus a frame plus the radio: how long v goes on before a stop acts
DIST_CAP_MM = 400.0          # the dist term saturates here (and an arc free over the horizon counts this free)
HEADING_AT_S = 1.0           # the heading term is read at the arc's pose this far ahead
ALPHA, BETA, GAMMA = 0.8, 0.2, 0.3   # heading, clearance, velocity weights (eq. 16)


def dwa(perception: Perception, params: ControllerParams, state: NavigatorState, now_s: float) -> Decision:
    memory = state.memory.setdefault("dwa", {"v": 0.0, "w": 0.0})
    state.decisions += 1
    state.last_decision_s = now_s
    trace = empty_trace("dwa")
    if perception.goal_xy_mm is None:
        return stop(trace)
    centre_distance, _ = perception.goal_polar()
    r = centre_distance - perception.goal_radius_mm
    trace["goal_dist_mm"] = r
    if r < params.goal_tolerance_mm:
        memory.update(v=0.0, w=0.0)
        return stop(trace)
    v_max = params.max_speed_mm_s
    w_max = 2.0 * params.wheel_max_mm_s / params.wheel_base_mm
    v_a, w_a = memory["v"], memory["w"]
    vs = np.linspace(max(0.0, v_a - ACCEL_MM_S2 * CONTROL_PERIOD_S), min(v_max, v_a + ACCEL_MM_S2 * CONTROL_PERIOD_S),
                     V_SAMPLES)
    ws = np.linspace(max(-w_max, w_a - ANG_ACCEL_RAD_S2 * CONTROL_PERIOD_S),
                     min(w_max, w_a + ANG_ACCEL_RAD_S2 * CONTROL_PERIOD_S), W_SAMPLES)
    V, W = (a.ravel() for a in np.meshgrid(vs, ws))
    # Each wheel within its limit: v +- w L / 2.
    ok = np.abs(V) + np.abs(W) * params.wheel_base_mm / 2 <= params.wheel_max_mm_s + 1e-6
    V, W = V[ok], W[ok]
    # Simulated arcs: poses at every step (K samples, S steps).
    t = np.arange(1, int(SIM_HORIZON_S / SIM_STEP_S) + 1) * SIM_STEP_S
    x0, y0 = perception.robot_xy_mm
    th0 = perception.robot_theta_rad
    th = th0 + W[:, None] * t[None, :]
    small = np.abs(W) < 1e-6
    Wsafe = np.where(small, 1.0, W)
    x = np.where(small[:, None], x0 + V[:, None] * t * math.cos(th0),
                 x0 + (V / Wsafe)[:, None] * (np.sin(th) - math.sin(th0)))
    y = np.where(small[:, None], y0 + V[:, None] * t * math.sin(th0),
                 y0 - (V / Wsafe)[:, None] * (np.cos(th) - math.cos(th0)))
    body = perception.robot_radius_mm + SAFETY_MM
    # Outline points beyond the farthest any arc reaches in the horizon cannot be touched.
    seen = perception.sense_points(float(np.max(np.abs(V), initial=0.0)) * SIM_HORIZON_S + body + 20.0, math.pi)
    steps = len(t)
    if len(seen.x_mm):
        px, py = seen.x_mm[::3], seen.y_mm[::3]   # every third outline point: 30 mm apart, 1 mm of sagitta on the body
        gap_now = float(np.min(np.hypot(px - x0, py - y0))) - body
        gap = np.min(np.hypot(x[..., None] - px, y[..., None] - py), axis=2) - body   # (K, S)
        hit = (gap < 0.0) & (gap < gap_now - 1.0)
        first_hit = np.where(hit.any(axis=1), np.argmax(hit, axis=1), steps)
        # Free distance along the arc: up to the last sample before the touch.
        dist = np.where(first_hit < steps, np.abs(V) * t[0] * first_hit, DIST_CAP_MM)
    else:
        dist = np.full(len(V), DIST_CAP_MM)
    # Admissible (eq. 14): the robot can still brake to a stop before the point it would touch.
    # The pose is a frame old and the command takes a frame to act: the robot drives on at v meanwhile.
    admissible = V <= np.sqrt(2.0 * np.maximum(dist - V * LATENCY_S, 0.0) * ACCEL_MM_S2) + 1e-9
    if not admissible.any():
        memory.update(v=0.0, w=0.0)
        trace.update(v_mm_s=0.0)
        return stop(trace)
    gx, gy = perception.goal_xy_mm
    k_heading = max(0, min(steps - 1, int(round(HEADING_AT_S / SIM_STEP_S)) - 1))
    hx, hy, hth = x[:, k_heading], y[:, k_heading], th[:, k_heading]
    heading_term = 1.0 - np.abs(wrap_angle_array(np.arctan2(gy - hy, gx - hx) - hth)) / math.pi
    dist_term = np.minimum(dist, DIST_CAP_MM)
    G = (ALPHA * _normalised(heading_term, admissible) + BETA * _normalised(dist_term, admissible)
         + GAMMA * _normalised(V, admissible))
    G[~admissible] = -np.inf
    k = int(np.argmax(G))
    v, w = float(V[k]), float(W[k])
    memory.update(v=v, w=w)
    vl, vr = v - w * params.wheel_base_mm / 2, v + w * params.wheel_base_mm / 2
    trace.update(v_mm_s=v, vl_mm_s=vl, vr_mm_s=vr, theta_ref_rad=w / params.turn_gain_per_s,
                 obs_dist_mm=float(dist[k]))
    return Decision(vl, vr, "drive", trace)


def _normalised(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Each term scaled to [0, 1] over the admissible samples (Fox et al.: 'normalised')."""
    chosen = values[mask]
    lo, hi = float(np.min(chosen)), float(np.max(chosen))
    return np.zeros_like(values, dtype=float) if hi - lo < 1e-9 else (values - lo) / (hi - lo)


def wrap_angle_array(a: np.ndarray) -> np.ndarray:
    return np.mod(np.asarray(a) + math.pi, 2 * math.pi) - math.pi


__all__ = ["dwa", "wrap_angle"]
