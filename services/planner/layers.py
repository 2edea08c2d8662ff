"""The two parallel layers: Obstacle Avoidance and Drive Toward Goal (thesis 2.4.1, 2.4.2).

Each layer takes one force in the robot's local polar frame (r along the heading,
theta across it, CCW positive) and returns the heading change that a proportional
force controller asks for.  Both outputs lie in [-pi/2, pi/2] ("due to the function
arctan(), the output will be in the range -90 to +90", 2.4.1).

Derivation (DESIGN.md §1).  When the robot turns by dphi, every bearing changes by
-dphi, and a force at bearing beta has dF_r/dbeta = -F_theta, dF_theta/dbeta = F_r
(2.3, 2.4, 2.10, 2.11).  A proportional law asks for a change u = K * error in the
component being controlled (2.5-2.7, 2.12-2.14); dividing by the sensitivity gives the
bearing change, arctan() bounds it, and the heading change is its negative:

    OA : drive F_r -> 0          theta_OA  = -arctan(K * F_r / F_theta)      (2.8)
    DTG: drive F_theta -> 0      theta_DTG =  arctan(K * F_theta / F_r)      (2.15)

With K = 1 the OA step is exact: it turns the robot until the obstacle point is abeam
(bearing ±90°), i.e. theta_OA = -sign(beta) * (90° - |beta|), and the DTG step turns
the goal dead ahead.  The thesis wrote these with clockwise angles (figure 3.12).
"""
from __future__ import annotations

import math

import numpy as np

# The repulsion A/d^2 is evaluated at no less than this distance: touching or
# overlapping an obstacle (d <= 0, e.g. from vision noise) must give a finite force.
MIN_FORCE_DISTANCE_MM = 1.0
# |F_theta| / |F_r| below this means the force lies on the heading line (float noise
# of an exact alignment): the side to turn to is then chosen, not computed.
ALIGNED_RATIO = 1e-9


def obstacle_force(distance_mm: float, bearing_rad: float, a_mm2: float) -> tuple[float, float]:
    """(F_r, F_theta) of the repulsion from a point at ``bearing`` (2.1): |F| = A/d^2, pointing away from it."""
    magnitude = a_mm2 / max(distance_mm, MIN_FORCE_DISTANCE_MM) ** 2
    return -magnitude * math.cos(bearing_rad), -magnitude * math.sin(bearing_rad)


def goal_force(distance_mm: float, bearing_rad: float, b_per_mm2: float) -> tuple[float, float]:
    """(F_r, F_theta) of the attraction toward the goal (2.2, 2.9): |F| = B r^2, pointing at it."""
    magnitude = b_per_mm2 * max(distance_mm, 0.0) ** 2
    return magnitude * math.cos(bearing_rad), magnitude * math.sin(bearing_rad)


def oa_heading_change(f_r: float, f_theta: float, gain: float, dead_ahead_side: float) -> float:
    """theta_OA (2.8): the turn that brings the obstacle abeam.

    An obstacle exactly dead ahead (F_theta = 0) gives no side to turn away from;
    ``dead_ahead_side`` (+1 left, -1 right) chooses, and the controller passes the goal's side.
    """
    if abs(f_theta) <= ALIGNED_RATIO * abs(f_r):
        return 0.0 if f_r == 0.0 else math.copysign(math.pi / 2, dead_ahead_side)
    return -math.atan(gain * f_r / f_theta)


def oa_turn_magnitudes(bearings_rad: np.ndarray, gain: float) -> np.ndarray:
    """|theta_OA| for many obstacle points at once (pie model, 2.5.3); the force magnitude cancels."""
    return np.arctan2(gain * np.abs(np.cos(bearings_rad)), np.abs(np.sin(bearings_rad)))


def dtg_heading_change(f_r: float, f_theta: float, gain: float, behind_side: float) -> float:
    """theta_DTG (2.15): the turn that brings the goal dead ahead.

    arctan(F_theta/F_r) alone would turn the robot *away* from a goal behind it
    (F_r < 0); there the layer asks for the full 90° toward the goal's side, which is
    continuous with arctan at F_r = 0.  A goal exactly behind turns to ``behind_side``.
    """
    if f_r > 0.0:
        return math.atan(gain * f_theta / f_r)
    if abs(f_theta) <= ALIGNED_RATIO * abs(f_r):
        return 0.0 if f_r == 0.0 else math.copysign(math.pi / 2, behind_side)
    return math.copysign(math.pi / 2, f_theta)
