"""Latency compensation (services/planner/latency.py): hybrid decides for where the robot will be."""
from __future__ import annotations

import dataclasses
import math

import pytest

from fieldnav.core.messages import FieldPoses, Obstacle, RobotPose
from fieldnav.services.planner.latency import latency_s, predicted
from fieldnav.services.planner.params import load_params
from fieldnav.services.planner.perception import Neighbour, Perception
from fieldnav.services.planner.planning import perceive
from fieldnav.services.robot_emu.kinematics import integrate_arc
from fieldnav.sim.experiments import resolve_scene
from fieldnav.sim.lockstep import run_scenario
from fieldnav.sim.presets import get_preset
from fieldnav.sim.variants import variant_setup


def _perception(**changes) -> Perception:
    base = Perception(robot_xy_mm=(100.0, -50.0), robot_theta_rad=0.3, goal_xy_mm=(800.0, 0.0), goal_radius_mm=30.0,
                      obstacles=[Obstacle(x_mm=400.0, y_mm=0.0, radius_mm=60.0)])
    return dataclasses.replace(base, **changes)


def test_the_robot_is_predicted_along_the_arc_its_wheels_drive():
    # Wheels at 80 and 120 mm/s for 0.15 s: the pose the emulator's kinematics give (2.3.1).
    vl, vr, wheel_base, dt = 80.0, 120.0, 110.0, 0.15
    theta = 0.3
    v, omega = 0.5 * (vl + vr), (vr - vl) / wheel_base
    seen = _perception(robot_velocity_mm_s=(v * math.cos(theta), v * math.sin(theta)), robot_omega_rad_s=omega)
    ahead = predicted(seen, dt)
    x, y, th = integrate_arc(100.0, -50.0, theta, vl * dt, vr * dt, wheel_base)
    assert ahead.robot_xy_mm == pytest.approx((x, y), abs=1e-9)
    assert ahead.robot_theta_rad == pytest.approx(th, abs=1e-12)
    assert seen.robot_xy_mm == (100.0, -50.0)             # pure: the frame's perception is left alone


def test_other_robots_move_on_by_their_velocity_and_still_obstacles_stay():
    neighbour = Neighbour(300.0, 200.0, vx_mm_s=-100.0, vy_mm_s=50.0, id=2)
    seen = _perception(neighbours=[neighbour],
                       obstacles=[Obstacle(x_mm=400.0, y_mm=0.0, radius_mm=60.0),
                                  Obstacle(x_mm=300.0, y_mm=200.0, radius_mm=90.0)])
    ahead = predicted(seen, 0.2)
    assert (ahead.neighbours[0].x_mm, ahead.neighbours[0].y_mm) == pytest.approx((280.0, 210.0))
    assert (ahead.obstacles[1].x_mm, ahead.obstacles[1].y_mm) == pytest.approx((280.0, 210.0))
    assert ahead.obstacles[0] == seen.obstacles[0]
    assert predicted(seen, 0.0) is seen


def test_the_latency_is_the_frames_age_plus_the_configured_command_delay():
    params = load_params().replace(command_delay_ms=25.0)
    poses = FieldPoses(seq=1, stamp_ns=0, robots=[RobotPose(id=1, x_mm=0.0, y_mm=0.0, theta_rad=0.0,
                                                            vx_mm_s=100.0, omega_rad_s=0.5)])
    perception = perceive(poses, 1, (500.0, 0.0), age_s=0.1)
    assert perception.age_s == 0.1 and perception.robot_omega_rad_s == 0.5
    assert latency_s(perception, params) == pytest.approx(0.125)
    assert latency_s(dataclasses.replace(perception, age_s=-0.01), params) == pytest.approx(0.025)  # clocks apart


def _run(scenario: str, variant: str, compensate: bool, preset, speed_mm_s: float, truth: bool = True):
    navigator, params = variant_setup(variant)
    params = params.replace(compensate_latency=compensate, max_speed_mm_s=speed_mm_s,
                            wheel_max_mm_s=max(speed_mm_s, params.wheel_max_mm_s))
    return run_scenario(resolve_scene(scenario), navigator=navigator, params=params, preset=preset, truth=truth)


def test_compensation_steadies_hybrid_when_the_latency_is_large():
    """A 300 ms vision delay at 250 mm/s (75 mm driven before the frame's poses arrive): the
    robot deciding on where it was weaves through the U of exp12 and comes nearer its walls;
    deciding on where it will be, it turns half as often and keeps further off."""
    laggy = dataclasses.replace(get_preset("thesis-lab"), name="laggy", vision_delay_s=0.3, top_speed_mm_s=250.0)
    plain = _run("exp12", "hybrid", False, laggy, 250.0)
    compensated = _run("exp12", "hybrid", True, laggy, 250.0)
    assert plain.outcome == compensated.outcome == "reached"
    assert plain.oscillations_per_m > 3.0                 # 3.41 turn reversals per metre
    assert compensated.oscillations_per_m < 0.6 * plain.oscillations_per_m   # 1.72
    assert compensated.min_clearance_mm > plain.min_clearance_mm + 3.0       # 15.3 mm against 10.3


def test_the_faithful_variants_do_not_compensate():
    preset = get_preset("thesis-lab")
    for variant in ("thesis", "closest_point"):
        off = _run("exp09", variant, False, preset, 130.0)
        on = _run("exp09", variant, True, preset, 130.0)
        assert (on.outcome, on.time_s, on.path_mm) == (off.outcome, off.time_s, off.path_mm)
        assert (on.path == off.path).all()


def test_with_other_robots_in_view_hybrid_decides_on_the_frame_as_seen():
    from fieldnav.services.planner.registry import get_navigator, new_state
    hybrid = get_navigator("hybrid")
    params = load_params()
    moving = _perception(robot_velocity_mm_s=(120.0, 30.0), robot_omega_rad_s=0.8, age_s=0.1,
                         field_size_mm=(1920.0, 1440.0))
    team = dataclasses.replace(moving, neighbours=[Neighbour(-500.0, 400.0, id=2)],
                               obstacles=moving.obstacles + [Obstacle(x_mm=-500.0, y_mm=400.0, radius_mm=90.0)])
    def decide(perception, compensate):
        decision = hybrid(perception, params.replace(compensate_latency=compensate), new_state(), 1.0)
        return decision.vl_mm_s, decision.vr_mm_s
    assert decide(moving, True) != decide(moving, False)     # alone: it predicts
    assert decide(team, True) == decide(team, False)         # with a neighbour: it does not
