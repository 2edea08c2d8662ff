"""The orange ball: rolls, slows down, and is pushed by the robots that touch it.

Pure: ``step_ball`` returns the ball's next state from its state, the robots and the
time step; the lockstep runner and the live field-emu both call it.

The model, kept small:

* rolling: constant deceleration ``rolling_decel`` (Coulomb rolling friction,
  a = mu_r g) until the ball stops;
* a robot is a disc of infinite mass moving with its own velocity: when the ball
  overlaps it and they close in along the contact normal n, the ball's velocity
  relative to the robot loses its normal part and gets back ``restitution`` of it
  (Newton's restitution law, v'_n = -e v_n, in the robot's frame), and the ball is
  moved out to touch the robot's edge;
* the field's edge (the camera's view) is a wall it bounces off with the same restitution.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Iterable

from fieldnav.core.body import ROBOT_RADIUS_MM

STOPPED_MM_S = 1.0    # slower than this the ball lies still


@dataclass(frozen=True)
class BallState:
    x_mm: float
    y_mm: float
    vx_mm_s: float = 0.0
    vy_mm_s: float = 0.0
    radius_mm: float = 21.5
    rolling_decel_mm_s2: float = 500.0
    restitution: float = 0.3

    @classmethod
    def from_scene(cls, start) -> "BallState":
        """From a scene's BallStart."""
        return cls(start.x_mm, start.y_mm, 0.0, 0.0, start.radius_mm, start.rolling_decel_mm_s2, start.restitution)

    @property
    def speed_mm_s(self) -> float:
        return math.hypot(self.vx_mm_s, self.vy_mm_s)


@dataclass(frozen=True)
class Pusher:
    """A robot as the ball feels it: where it is and how fast it moves (field frame)."""

    x_mm: float
    y_mm: float
    vx_mm_s: float = 0.0
    vy_mm_s: float = 0.0
    radius_mm: float = ROBOT_RADIUS_MM


def step_ball(ball: BallState, dt_s: float, robots: Iterable[Pusher] = (),
              half_field_mm: tuple[float, float] | None = None) -> BallState:
    """The ball dt_s later (module doc)."""
    x, y, vx, vy = ball.x_mm, ball.y_mm, ball.vx_mm_s, ball.vy_mm_s
    e, r = ball.restitution, ball.radius_mm
    # Rolling friction: the speed drops by a dt, never below zero.
    speed = math.hypot(vx, vy)
    if speed > 0.0:
        slower = max(0.0, speed - ball.rolling_decel_mm_s2 * dt_s)
        vx, vy = (vx * slower / speed, vy * slower / speed) if slower > STOPPED_MM_S else (0.0, 0.0)
    x, y = x + vx * dt_s, y + vy * dt_s
    for robot in robots:
        dx, dy = x - robot.x_mm, y - robot.y_mm
        distance = math.hypot(dx, dy)
        reach = robot.radius_mm + r
        if distance >= reach:
            continue
        nx, ny = (dx / distance, dy / distance) if distance > 1e-9 else (1.0, 0.0)
        relative_n = (vx - robot.vx_mm_s) * nx + (vy - robot.vy_mm_s) * ny
        if relative_n < 0.0:   # closing in: the push (restitution in the robot's frame)
            vx -= (1.0 + e) * relative_n * nx
            vy -= (1.0 + e) * relative_n * ny
        x, y = robot.x_mm + nx * reach, robot.y_mm + ny * reach
    if half_field_mm is not None:
        hw, hh = half_field_mm[0] - r, half_field_mm[1] - r
        if abs(x) > hw:
            x, vx = math.copysign(hw, x), -e * vx
        if abs(y) > hh:
            y, vy = math.copysign(hh, y), -e * vy
    return replace(ball, x_mm=x, y_mm=y, vx_mm_s=vx, vy_mm_s=vy)
