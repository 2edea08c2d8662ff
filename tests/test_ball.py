"""The ball: it rolls and slows, robots push it, vision tells it from the goal, chase takes it home."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from fieldnav.core.messages import FieldPoses, RobotPose, RobotTruth
from fieldnav.core.scene import SceneError, load_scene, parse_scene
from fieldnav.services.field_emu.ball import BallState, Pusher, step_ball
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.field_emu.service import advance_ball
from fieldnav.services.planner.params import load_params
from fieldnav.services.planner.perception import Perception
from fieldnav.services.planner.registry import get_navigator, new_state
from fieldnav.services.vision.config import load_vision_config
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.sim.lockstep import run_scenario
from fieldnav.sim.presets import get_preset
from fieldnav.sim.variants import variant_setup

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def roll(ball: BallState, seconds: float, robots=(), dt=0.01) -> BallState:
    for _ in range(int(round(seconds / dt))):
        ball = step_ball(ball, dt, robots, (960.0, 720.0))
    return ball


def test_a_rolling_ball_stops_where_friction_says():
    ball = roll(BallState(0.0, 0.0, vx_mm_s=300.0, rolling_decel_mm_s2=500.0), 2.0)
    assert ball.speed_mm_s == 0.0
    assert ball.x_mm == pytest.approx(300.0 ** 2 / (2 * 500.0), rel=0.03)   # v^2 / 2a = 90 mm
    assert ball.y_mm == 0.0


def test_a_robot_pushes_the_ball_ahead_of_it_and_never_into_its_body():
    robot = Pusher(0.0, 0.0, vx_mm_s=100.0)
    ball = BallState(90.0 + 21.5 - 2.0, 0.0)           # just touching the robot's front
    ball = step_ball(ball, 0.01, [robot])
    assert ball.vx_mm_s == pytest.approx(130.0)        # (1 + e) * 100 mm/s, e = 0.3
    assert math.hypot(ball.x_mm, ball.y_mm) >= 90.0 + 21.5 - 1e-9
    still = step_ball(BallState(90.0 + 21.5 - 2.0, 0.0, vx_mm_s=50.0), 0.01, [Pusher(0.0, 0.0)])
    assert still.vx_mm_s == pytest.approx(50.0 - 5.0)  # moving away from a still robot: only friction


def test_the_ball_bounces_off_the_field_edge():
    ball = roll(BallState(900.0, 0.0, vx_mm_s=400.0, rolling_decel_mm_s2=0.0), 0.5)
    assert ball.vx_mm_s < 0.0 and ball.x_mm <= 960.0 - 21.5


def test_the_live_field_emulator_pushes_the_ball_with_the_robots_truth():
    truth = RobotTruth(seq=1, stamp_ns=0, robot_id=1, x_mm=0.0, y_mm=0.0, theta_rad=0.0, vl_mm_s=100.0,
                       vr_mm_s=100.0)
    ball = advance_ball(BallState(105.0, 0.0), 0.1, [truth], (960.0, 720.0))
    assert ball.x_mm > 111.0 and ball.vx_mm_s > 50.0


def scene_with_ball(**ball) -> dict:
    return {"name": "b", "camera": {"width_px": 640, "height_px": 480, "mm_per_px": 3.0, "noise_sigma": 2.0},
            "robots": [{"id": 1, "x_mm": -500, "y_mm": 0}], "goal": {"x_mm": 500, "y_mm": 300, "radius_mm": 30},
            "ball": {"x_mm": -100, "y_mm": -200, **ball}}


def test_scene_ball_table_has_defaults_and_checks_its_fields():
    scene = parse_scene(scene_with_ball(), "b.toml")
    assert (scene.ball.x_mm, scene.ball.radius_mm, scene.ball.restitution) == (-100.0, 21.5, 0.3)
    with pytest.raises(SceneError, match="ball.restitution"):
        parse_scene(scene_with_ball(restitution=2.0), "bad.toml")
    with pytest.raises(SceneError, match="ball: .* outside the camera's view"):
        parse_scene(scene_with_ball(x_mm=5000), "far.toml")
    assert load_scene(SCENES / "demo.toml").ball is None


def test_vision_tells_the_ball_from_the_orange_goal_by_size():
    scene = parse_scene(scene_with_ball(), "b.toml")
    config = load_vision_config()
    renderer = Renderer(scene, config.marker, seed=1)
    image = renderer.render([(-500.0, 0.0, 0.0, 1)], 0.0, ball=BallState.from_scene(scene.ball))
    seen = VisionPipeline(dataclasses.replace(config, ball_max_radius_mm=26.0)).process(image, 1, 1, 3.0)
    assert seen.ball is not None
    assert (seen.ball.x_mm, seen.ball.y_mm) == (pytest.approx(-100.0, abs=3.0), pytest.approx(-200.0, abs=3.0))
    assert (seen.goal.x_mm, seen.goal.y_mm) == (pytest.approx(500.0, abs=3.0), pytest.approx(300.0, abs=3.0))
    # Without a [ball] size limit there is no ball, and the goal is still the goal.
    plain = VisionPipeline(config).process(image, 1, 1, 3.0)
    assert plain.ball is None and plain.goal.x_mm == pytest.approx(500.0, abs=3.0)


def test_chase_goes_round_a_ball_it_is_ahead_of_and_pushes_from_behind():
    params = load_params()
    poses = FieldPoses(seq=1, stamp_ns=0, robots=[RobotPose(id=1, x_mm=300, y_mm=0, theta_rad=math.pi)])
    ahead = Perception.from_poses(poses, 1)
    ahead.goal_xy_mm, ahead.ball_xy_mm = (600.0, 0.0), (0.0, 0.0)
    assert get_navigator("chase")(ahead, params, new_state(), 0.0).trace["variant"] == "chase:around"
    behind = Perception.from_poses(FieldPoses(seq=2, stamp_ns=0,
                                              robots=[RobotPose(id=1, x_mm=-115, y_mm=0, theta_rad=0.0)]), 1)
    behind.goal_xy_mm, behind.ball_xy_mm = (600.0, 0.0), (0.0, 0.0)
    push = get_navigator("chase")(behind, params, new_state(), 0.0)
    assert push.trace["variant"] == "chase:push" and push.vl_mm_s > 0 and push.vr_mm_s > 0
    home = Perception.from_poses(poses, 1)
    home.goal_xy_mm, home.ball_xy_mm = (10.0, 0.0), (0.0, 0.0)
    assert get_navigator("chase")(home, params, new_state(), 0.0).ctrl == "stop"


@pytest.mark.parametrize("truth", [True, False])
def test_the_chase_scene_brings_the_ball_home(truth):
    navigator, params = variant_setup("chase")
    result = run_scenario(load_scene(SCENES / "chase.toml"), navigator=navigator, params=params,
                          preset=get_preset("thesis-lab"), truth=truth)
    assert result.outcome == "reached"
    target = load_scene(SCENES / "chase.toml").robots[0].goal_mm
    assert math.hypot(result.ball_mm[0] - target[0], result.ball_mm[1] - target[1]) <= 40.0
    assert result.as_dict()["ball_mm"] == [round(v, 1) for v in result.ball_mm]
