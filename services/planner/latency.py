"""Latency compensation: decide for where the robot will be when the command acts.

A camera frame reaches the planner some time after it was taken (vision, the bus), and
the command it gives reaches the wheels later still (the radio frame on its 9600-baud
channel, then the firmware's next 10 ms tick, thesis 3.4-3.5). Meanwhile the robot
drives on: at 130 mm/s, 0.15 s is 20 mm, and the thesis had to keep the robot "below
13 cm/s" because of its 100 ms delay (4.1). A navigator that decides on the pose the
frame showed steers a robot that is no longer there.

``predicted`` moves a perception that far ahead along the tracker's velocity estimates
(vision's alpha-beta filter, tracker.py; the truth's wheel speeds with ``--truth``): the
robot along the arc of its velocity and turn rate, the other robots along their
velocities. Obstacles carry no velocity in vision's messages and stay where they were
seen (a moving obstacle is seen where it was). The latency is the frame's age when the planner decides (measured: the live
planner's clock against the frame's stamp, the lockstep runner's simulated clock)
plus ``command_delay_ms`` from the parameters (configured: the command's way to the
wheels). Only ``hybrid`` compensates (``compensate_latency``); the faithful variants
decide on what the frame showed, as the thesis's controller did.
"""
from __future__ import annotations

import dataclasses
import functools
import math

from fieldnav.core.geometry import wrap_angle
from fieldnav.core.messages import Obstacle

from .controller import Decision, NavigatorState
from .params import ControllerParams
from .perception import Neighbour, Perception


def latency_s(perception: Perception, params: ControllerParams) -> float:
    """How far ahead to predict: the frame's age at the decision plus the command's way to the wheels."""
    return max(0.0, perception.age_s) + params.command_delay_ms / 1000.0


def arc_displacement_mm(vx_mm_s: float, vy_mm_s: float, omega_rad_s: float, dt_s: float) -> tuple[float, float]:
    """Where a unicycle moving at this velocity and turn rate is dt_s later, relative to now (thesis
    2.3.1: the arc; the chord form has no division by a small turn)."""
    half = 0.5 * omega_rad_s * dt_s
    chord = math.hypot(vx_mm_s, vy_mm_s) * dt_s * (math.sin(half) / half if abs(half) > 1e-6 else 1.0)
    direction = math.atan2(vy_mm_s, vx_mm_s) + half
    return chord * math.cos(direction), chord * math.sin(direction)


def predicted(perception: Perception, dt_s: float) -> Perception:
    """The perception dt_s later: the robot and the other robots moved on along their velocities.

    Pure; the velocities are left as they are (constant velocity and turn rate over dt_s).
    """
    if dt_s <= 0.0:
        return perception
    dx, dy = arc_displacement_mm(*perception.robot_velocity_mm_s, perception.robot_omega_rad_s, dt_s)
    x, y = perception.robot_xy_mm
    # A shallow copy keeps the outline points worked out for the frame: the obstacles are the same ones.
    ahead = perception.shallow_copy()
    ahead.robot_xy_mm = (x + dx, y + dy)
    ahead.robot_theta_rad = wrap_angle(perception.robot_theta_rad + perception.robot_omega_rad_s * dt_s)
    ahead.age_s = perception.age_s - dt_s
    if perception.neighbours:   # each neighbour is also the last obstacles, as a circle (Perception.neighbours)
        ahead.neighbours = [dataclasses.replace(n, x_mm=n.x_mm + n.vx_mm_s * dt_s, y_mm=n.y_mm + n.vy_mm_s * dt_s)
                            for n in perception.neighbours]
        kept = perception.obstacles[:len(perception.obstacles) - len(ahead.neighbours)]
        ahead.obstacles = kept + [_circle(n) for n in ahead.neighbours]
        ahead._outline_cache = None
    return ahead


def _circle(n: Neighbour) -> Obstacle:
    return Obstacle(x_mm=n.x_mm, y_mm=n.y_mm, radius_mm=n.radius_mm)


def with_latency_compensation(navigator):
    """The navigator, deciding on the perception predicted to when its command acts
    (``compensate_latency`` in the parameters; off: as it was).

    Not while other robots are in view: their reciprocal velocity obstacles
    (team_avoidance.py) decide on the frame as seen. Moving the neighbours along the
    tracker's velocities left robots trapped in the 11-robot jams through vision
    (team11-circle, team), and moving the robot alone, against neighbours where they were,
    left one timed out in team11-circle with --truth (docs/navigation.md).
    """

    @functools.wraps(navigator)
    def navigate(perception: Perception, params: ControllerParams, state: NavigatorState, now_s: float) -> Decision:
        if params.compensate_latency and not perception.neighbours:
            perception = predicted(perception, latency_s(perception, params))
        return navigator(perception, params, state, now_s)

    navigate.latency_compensation = True
    return navigate
