"""One planning step for one robot: what the planner service and the lockstep runner both call.

Pure: the command and trace depend only on the arguments (the navigator's ``state``
is the per-robot memory it keeps between steps), and the clock is the frame's
stamp. A robot that is not seen, or a navigator that cannot plan with what it was
given, gets a stop command, never a guess.
"""
from __future__ import annotations

from fieldnav.core.messages import ControllerTrace, FieldPoses, WheelCommand
from fieldnav.services.planner.perception import Perception


def perceive(poses: FieldPoses, robot_id: int, goal_mm: tuple[float, float] | None = None, *,
             field_size_mm: tuple[float, float] | None = None, age_s: float = 0.0) -> Perception | None:
    """This robot's view of one vision frame; ``goal_mm`` replaces the goal vision saw
    (each robot of a team gets its own target). None when the robot is not in the frame.
    ``field_size_mm``: the field's edges are walls (field_walls.py). ``age_s``: how old the
    frame is now, at the decision (latency compensation, latency.py)."""
    perception = with_goal(Perception.from_poses(poses, robot_id, field_size_mm=field_size_mm), goal_mm)
    if perception is not None:
        perception.age_s = age_s
    return perception


def with_goal(perception: Perception | None, goal_mm: tuple[float, float] | None) -> Perception | None:
    """The perception with the robot's own target (a point) instead of the seen goal, if it has one."""
    if perception is not None and goal_mm is not None:
        perception.goal_xy_mm, perception.goal_radius_mm = goal_mm, 0.0
    return perception


def stop_command(robot_id: int, seq: int, stamp_ns: int) -> WheelCommand:
    return WheelCommand(seq=seq, stamp_ns=stamp_ns, robot_id=robot_id, vl_mm_s=0.0, vr_mm_s=0.0, ctrl="stop")


def plan_robot(navigator, params, state, perception: Perception | None, robot_id: int, seq: int,
               stamp_ns: int) -> tuple[WheelCommand, ControllerTrace | None]:
    """One decision for one robot: its command and the controller's trace (None when it was not seen)."""
    if perception is None:
        return stop_command(robot_id, seq, stamp_ns), None
    decision = navigator(perception, params, state, stamp_ns / 1e9)
    command = WheelCommand(seq=seq, stamp_ns=stamp_ns, robot_id=robot_id,
                           vl_mm_s=decision.vl_mm_s, vr_mm_s=decision.vr_mm_s, ctrl=decision.ctrl)
    return command, decision.trace_message(seq, stamp_ns, robot_id)
