"""Where each robot is at a frame's capture time, from its last ground truth.

A camera shows the robots where they are when it captures. The emulated camera knows
them from ``robot/<id>/truth``, which arrives some milliseconds late (100 Hz, plus
delivery; much more on a loaded machine), so each robot is moved on from its truth's
stamp to the frame's along the arc its measured wheel speeds drive (thesis 2.3.1,
``robot_emu.kinematics``). Without this, a frame drawn from a late truth shows the robot
where it was, and two cameras drawn from truths of different ages disagree by the
robot's speed times the difference.
"""
from __future__ import annotations

from fieldnav.core.body import WHEEL_BASE_MM
from fieldnav.core.messages import RobotTruth
from fieldnav.services.robot_emu.kinematics import integrate_arc

NS_PER_S = 1_000_000_000


def pose_at(truth: RobotTruth, stamp_ns: int) -> tuple[float, float, float, int]:
    """(x_mm, y_mm, theta_rad, robot id) at stamp_ns; a truth newer than the stamp is taken as it is."""
    dt_s = max(0, stamp_ns - truth.stamp_ns) / NS_PER_S
    x, y, theta = integrate_arc(truth.x_mm, truth.y_mm, truth.theta_rad, truth.vl_mm_s * dt_s,
                                truth.vr_mm_s * dt_s, WHEEL_BASE_MM)
    return x, y, theta, truth.robot_id
