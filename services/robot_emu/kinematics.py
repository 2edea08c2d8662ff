"""Differential-drive (unicycle) kinematics, thesis 2.3.1 (figure 2.1).

    v = (V_R + V_L)/2,   ω = (V_R − V_L)/L,   ẋ = v·cos φ,   ẏ = v·sin φ,   φ̇ = ω

Over one tick the wheels travel s_L and s_R; the robot moves along the circular arc
with those end points (exact when both wheels keep their speed ratio during the tick,
as they do at constant references). The chord form, length Δs·sin(Δφ/2)/(Δφ/2) in
direction φ + Δφ/2, has no division by a small ω. EmulatedRobot's tick does the same
arithmetic in C (firmware/host/plant.c), held to the bit by tests/test_robot_emu.py.
"""
from __future__ import annotations

import math

from fieldnav.core.geometry import wrap_angle


def body_velocity(vl_mm_s: float, vr_mm_s: float, wheel_base_mm: float) -> tuple[float, float]:
    """(v mm/s, ω rad/s) from the wheel velocities (thesis 2.3.1)."""
    return 0.5 * (vr_mm_s + vl_mm_s), (vr_mm_s - vl_mm_s) / wheel_base_mm


def integrate_arc(x_mm: float, y_mm: float, theta_rad: float,
                  left_travel_mm: float, right_travel_mm: float,
                  wheel_base_mm: float) -> tuple[float, float, float]:
    """Pose after the wheels travelled left_travel_mm and right_travel_mm along an arc."""
    distance = 0.5 * (right_travel_mm + left_travel_mm)
    turn = (right_travel_mm - left_travel_mm) / wheel_base_mm
    half = 0.5 * turn
    chord = distance * (math.sin(half) / half if abs(half) > 1e-6 else 1.0 - half * half / 6.0)
    heading = theta_rad + half
    return (x_mm + chord * math.cos(heading), y_mm + chord * math.sin(heading),
            wrap_angle(theta_rad + turn))
