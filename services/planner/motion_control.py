"""Wheel velocity references from a linear speed and a reference orientation (thesis 2.4.4).

    u_theta = K_ptheta * theta_ref                                   (2.21)
    V_R = V + u_theta * L/2,   V_L = V - u_theta * L/2               (2.22)

so the body turns at omega = (V_R - V_L)/L = u_theta (2.3.1); theta_ref is CCW
positive, hence a positive reference speeds up the right wheel.  V comes from a speed
law (speed_laws.py) in place of the thesis's u_r = K_pr * r (2.19-2.20).

When a wheel would exceed its limit both wheels are scaled down by the same factor:
the path's curvature (the turn) is kept and only its pace drops, whereas clipping one
wheel alone would straighten the turn exactly when it matters.
"""
from __future__ import annotations

from .params import ControllerParams


def wheel_speeds(v_mm_s: float, theta_ref_rad: float, params: ControllerParams) -> tuple[float, float]:
    """(V_L, V_R) in mm/s."""
    u_theta = params.turn_gain_per_s * theta_ref_rad
    half_difference = u_theta * params.wheel_base_mm / 2.0
    vl, vr = v_mm_s - half_difference, v_mm_s + half_difference
    largest = max(abs(vl), abs(vr))
    if largest > params.wheel_max_mm_s:
        scale = params.wheel_max_mm_s / largest
        vl, vr = vl * scale, vr * scale
    return vl, vr
