"""Trap escape: the layered controller, plus boundary following when it is trapped.

The thesis leaves the U-shaped trap unsolved (4.3.4, 5.2: "the robot enters an
infinite loop unaware of its situation") and suggests sub-goals once the situation is
detected. This navigator detects it the way the scenario judge does (outcomes.py:
much motion, no progress toward the goal) and then follows the obstacle's boundary,
keeping it on one side, until it stands nearer the goal than where it gave up and
the way to the goal is clear: the leave rule of Lumelsky and Stepanov's Bug2.
Boundary following looks all round (the overhead camera sees the whole field), at the
layered controller's speed cap near obstacles (2.5.2); the layered controller keeps its
half-disc sensor.

It is also the worked example of a plug-in navigator: one function with the
navigator signature, registered by name, with its memory in ``state.memory``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fieldnav.core.geometry import wrap_angle
from fieldnav.core.outcomes import TrapDetector

from .controller import Decision, NavigatorState, decide
from .motion_control import wheel_speeds
from .params import ControllerParams
from .perception import Perception
from .speed_laws import SPEED_LAWS, proximity_speed_cap

FOLLOW_GAP_MM = 70.0           # keep the robot's edge this far from the wall it follows
FOLLOW_SLOW_FROM_MM = 45.0     # following slows down from this gap to V_min at the params' slowdown_stop_mm
FOLLOW_RANGE_MM = 400.0        # wall points farther than this from the centre are not followed
GAP_GAIN_RAD_PER_MM = 0.01     # heading correction per mm of gap error ...
GAP_CORRECTION_LIMIT_RAD = math.radians(50)  # ... at most this much
LOST_WALL_TURN_RAD = math.radians(60)        # no wall in range: turn toward the side it was on
LEAVE_PROGRESS_MM = 100.0      # leave only this much nearer the goal than where following began
CLEAR_CONE_RAD = math.radians(25)            # ... and with no wall in this cone toward the goal
SIDE = -1.0                    # -1 keeps the wall on the right (the robot goes round it counter-clockwise)
TRAP_WINDOW_S = 8.0            # give up on the layered controller after this long without progress ...
TRAP_MIN_PATH_MM = 300.0       # ... while it kept moving (the scenario judge is more patient, and also
TRAP_REVISIT_FRACTION = 0.0    #     asks that it went round in circles)


@dataclass
class EscapeMemory:
    trap: TrapDetector = field(default_factory=lambda: new_trap_detector())
    path_mm: float = 0.0
    last_xy: tuple[float, float] | None = None
    following: bool = False
    gap_at_start_mm: float = math.inf
    escapes: int = 0


def new_trap_detector() -> TrapDetector:
    return TrapDetector(window_s=TRAP_WINDOW_S, min_path_mm=TRAP_MIN_PATH_MM, revisit_fraction=TRAP_REVISIT_FRACTION)


def _goal_gap(perception: Perception) -> float:
    distance, _ = perception.goal_polar()
    return distance - perception.goal_radius_mm - perception.robot_radius_mm


def _way_to_goal_is_clear(perception: Perception, points: np.ndarray, gap_mm: float) -> bool:
    dx = points[:, 0] - perception.robot_xy_mm[0]
    dy = points[:, 1] - perception.robot_xy_mm[1]
    _, goal_bearing = perception.goal_polar()
    bearing = np.array([wrap_angle(a - perception.robot_theta_rad - goal_bearing)
                        for a in np.arctan2(dy, dx)]) if len(points) else np.empty(0)
    near = np.hypot(dx, dy) - perception.robot_radius_mm < min(gap_mm, FOLLOW_RANGE_MM)
    return not np.any(near & (np.abs(bearing) < CLEAR_CONE_RAD))


def follow_boundary(perception: Perception, params: ControllerParams, points: np.ndarray) -> tuple[float, float]:
    """(theta_ref, wall distance) that keeps the nearest wall point abeam on SIDE at FOLLOW_GAP_MM."""
    dx = points[:, 0] - perception.robot_xy_mm[0]
    dy = points[:, 1] - perception.robot_xy_mm[1]
    distance = np.hypot(dx, dy)
    if not len(points) or distance.min() > FOLLOW_RANGE_MM:
        return SIDE * LOST_WALL_TURN_RAD, math.inf
    i = int(np.argmin(distance))
    wall_direction = math.atan2(dy[i], dx[i])
    gap = distance[i] - perception.robot_radius_mm
    # Tangent to the wall, with the wall on SIDE; steer off it when too close, toward it when far.
    correction = max(-GAP_CORRECTION_LIMIT_RAD,
                     min(GAP_CORRECTION_LIMIT_RAD, GAP_GAIN_RAD_PER_MM * (FOLLOW_GAP_MM - gap)))
    heading = wall_direction - SIDE * math.pi / 2 - SIDE * correction
    return wrap_angle(heading - perception.robot_theta_rad), gap


def escape(perception: Perception, params: ControllerParams, state: NavigatorState, now_s: float) -> Decision:
    """The layered controller (every part from the parameters), escaping traps by boundary following."""
    memory: EscapeMemory = state.memory.setdefault("escape", EscapeMemory())
    layered = decide(perception, params, state, now_s)
    if perception.goal_xy_mm is None or layered.ctrl == "stop":
        return layered
    xy = perception.robot_xy_mm
    if memory.last_xy is not None:
        memory.path_mm += math.hypot(xy[0] - memory.last_xy[0], xy[1] - memory.last_xy[1])
    memory.last_xy = xy
    gap = _goal_gap(perception)
    points, _ = perception.outline_points()

    if not memory.following:
        if memory.trap.update(now_s, gap, memory.path_mm, *xy):
            memory.following, memory.gap_at_start_mm = True, gap
            memory.escapes += 1
        else:
            return layered
    elif gap < memory.gap_at_start_mm - LEAVE_PROGRESS_MM and _way_to_goal_is_clear(perception, points, gap):
        memory.following = False
        memory.trap = new_trap_detector()  # a fresh window: the old one still holds the loop
        return layered

    theta_ref, wall_gap = follow_boundary(perception, params, points)
    # Capped near the wall (2.5.2), below the gap it keeps: in a narrow gap the nearest point
    # jumps from one side to the other and the steering with it. Not at the gap itself: slower
    # following all along made the way round a U too slow for the trap judge.
    cap = proximity_speed_cap(wall_gap, params.replace(slowdown_full_mm=max(FOLLOW_SLOW_FROM_MM,
                                                                              params.slowdown_stop_mm + 1.0)))
    v = min(SPEED_LAWS["distance_cos"](max(gap, params.goal_tolerance_mm), theta_ref, params), cap)
    vl, vr = wheel_speeds(v, theta_ref, params)
    trace = dict(layered.trace, variant=f"escape(following) {layered.trace['variant']}",
                 theta_ref_rad=theta_ref, v_mm_s=v, vl_mm_s=vl, vr_mm_s=vr, weight_oa=1.0, weight_gtr=0.0)
    return Decision(vl, vr, "drive", trace)
