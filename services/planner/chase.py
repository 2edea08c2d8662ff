"""Chase: drive to the ball and push it to the robot's target point.

A behaviour for a scene with a ball (scene ``[ball]``): the robot's own target
(``goal_mm``, or the goal vision sees) is where the ball must go. Three modes, chosen
from the geometry each decision (with a little hysteresis on pushing):

* push:   the robot is behind the ball on the line from the target through the ball,
          facing the target: it drives through the ball, aiming at a point just ahead of
          it on that line (which steers the ball back onto the line, as in pure pursuit);
* around: the robot is beside or ahead of the ball: it first drives to a point to the
          side of the ball, so as not to knock the ball the wrong way;
* behind: it drives to a point behind the ball on the line and turns to face the target.

Driving to a point uses the thesis's motion control (2.21-2.22) with the heading error
as theta_ref and V = K_pr * distance (2.19), slowed by cos(theta_ref) (2.23). Obstacles
are not avoided here; other robots are, by the team avoidance that wraps it (registry.py).
Pure: the decision depends only on the arguments and ``state.memory``.
"""
from __future__ import annotations

import math

from fieldnav.core.geometry import wrap_angle

from .controller import Decision, NavigatorState, empty_trace, stop
from .motion_control import wheel_speeds
from .params import ControllerParams
from .perception import Perception

BALL_RADIUS_MM = 21.5          # the scene's default ball (fieldnav/core/scene.py BallStart)
BALL_HOME_MM = 40.0            # the ball is home when its centre is this close to the target
BEHIND_GAP_MM = 60.0           # the waypoint behind the ball keeps this gap to it
AROUND_GAP_MM = 90.0           # ... the one beside it this gap
WAYPOINT_MM = 25.0             # a waypoint is reached this close
ALIGN_RAD = math.radians(20.0)     # facing the target within this is ready to push
LATERAL_MM = 30.0              # ... and this close to the line through ball and target
PUSH_AIM_MM = 60.0             # push toward this point beyond the ball on the line
PUSH_SPEED_MM_S = 90.0         # pushing faster loses the ball (it rolls off the robot's front)
TURN_ON_SPOT_RAD = math.radians(60.0)  # heading errors above this: turn first


def _drive_to(perception: Perception, params: ControllerParams, point: tuple[float, float],
              speed_cap_mm_s: float, trace: dict, mode: str) -> Decision:
    x, y = perception.robot_xy_mm
    distance = math.hypot(point[0] - x, point[1] - y)
    error = wrap_angle(math.atan2(point[1] - y, point[0] - x) - perception.robot_theta_rad)
    v = min(speed_cap_mm_s, params.max_speed_mm_s, params.speed_gain_per_s * distance)
    v = 0.0 if abs(error) > TURN_ON_SPOT_RAD else v * math.cos(error)
    return _command(params, v, error, trace, mode)


def _command(params: ControllerParams, v: float, theta_ref: float, trace: dict, mode: str) -> Decision:
    vl, vr = wheel_speeds(v, theta_ref, params)
    trace.update(variant=f"chase:{mode}", theta_ref_rad=theta_ref, theta_dtg_rad=theta_ref, v_mm_s=v,
                 vl_mm_s=vl, vr_mm_s=vr)
    return Decision(vl, vr, "drive", trace)


def chase(perception: Perception, params: ControllerParams, state: NavigatorState, now_s: float) -> Decision:
    """One decision of the chase behaviour (module doc)."""
    state.decisions += 1
    state.last_decision_s = now_s
    trace = empty_trace("chase")
    if perception.ball_xy_mm is None or perception.goal_xy_mm is None:
        return stop(trace)    # nothing to chase, or nowhere to take it
    bx, by = perception.ball_xy_mm
    gx, gy = perception.goal_xy_mm
    to_target = math.hypot(gx - bx, gy - by)
    trace["goal_dist_mm"] = to_target
    if to_target <= BALL_HOME_MM:
        state.memory["chase_pushing"] = False
        return stop(trace)
    dx, dy = (gx - bx) / to_target, (gy - by) / to_target       # the line the ball must travel
    x, y = perception.robot_xy_mm
    contact = perception.robot_radius_mm + BALL_RADIUS_MM
    along = (x - bx) * dx + (y - by) * dy                        # < 0: behind the ball
    lateral = -(x - bx) * dy + (y - by) * dx                     # signed distance off the line
    facing = wrap_angle(math.atan2(dy, dx) - perception.robot_theta_rad)

    pushing = state.memory.get("chase_pushing", False)
    slack = 2.0 if pushing else 1.0                              # hysteresis: keep pushing through wobbles
    if along < -0.5 * contact and abs(lateral) < LATERAL_MM * slack and abs(facing) < ALIGN_RAD * slack:
        state.memory["chase_pushing"] = True
        aim = (bx + dx * PUSH_AIM_MM, by + dy * PUSH_AIM_MM)
        # Slower near the target, so that the ball does not roll past it.
        speed = min(PUSH_SPEED_MM_S, 30.0 + params.speed_gain_per_s * to_target)
        return _drive_to(perception, params, aim, speed, trace, "push")
    state.memory["chase_pushing"] = False
    if along > -0.5 * contact or abs(lateral) > contact + AROUND_GAP_MM:
        if along > -contact and abs(lateral) < contact + AROUND_GAP_MM:
            # Beside or ahead of the ball: round it on the side the robot is on.
            side = 1.0 if lateral >= 0.0 else -1.0
            around = (bx - dx * contact - dy * side * (contact + AROUND_GAP_MM),
                      by - dy * contact + dx * side * (contact + AROUND_GAP_MM))
            return _drive_to(perception, params, around, params.max_speed_mm_s, trace, "around")
    behind = (bx - dx * (contact + BEHIND_GAP_MM), by - dy * (contact + BEHIND_GAP_MM))
    if math.hypot(behind[0] - x, behind[1] - y) > WAYPOINT_MM:
        return _drive_to(perception, params, behind, params.max_speed_mm_s, trace, "behind")
    return _command(params, 0.0, facing, trace, "face")      # there: turn to face the target
