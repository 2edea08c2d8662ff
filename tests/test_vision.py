"""Vision pipeline against rendered frames with known truth (thesis 3.3.1-3.3.3)."""
from __future__ import annotations

import json
import math
import zlib

import cv2
import numpy as np
import msgspec
import pytest

from fieldnav.core.messages import FieldPoses, encode
from fieldnav.core.scene import parse_scene
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.vision.tools import detect as cli
from fieldnav.services.vision.config import VisionConfigError, load_vision_config
from fieldnav.services.vision.pipeline import VisionPipeline

CONFIG = load_vision_config()
MM_PER_PX = 3.0
GOAL = (650.0, 450.0)
OBSTACLES = [  # (scene table, true centre, area-equivalent radius mm)
    ({"shape": "circle", "center_mm": [0.0, 0.0], "radius_mm": 100.0}, (0.0, 0.0), 100.0),
    ({"shape": "rect", "center_mm": [-450.0, 350.0], "size_mm": [240.0, 60.0], "angle_deg": 30.0},
     (-450.0, 350.0), math.sqrt(240 * 60 / math.pi)),
    ({"shape": "polygon", "points_mm": [[500.0, -400.0], [700.0, -400.0], [600.0, -250.0]]},
     (600.0, -350.0), math.sqrt(0.5 * 200 * 150 / math.pi)),
]
CONDITIONS = {  # camera table overrides: floors, lighting ±30 %, noise, blur
    "grey": {},
    "beige_floor": {"floor_bgr": [170, 195, 215]},
    "bluish_floor": {"floor_bgr": [215, 205, 190], "noise_sigma": 3.0},
    "dim": {"brightness": 0.7, "noise_sigma": 3.0},
    "bright": {"brightness": 1.3, "noise_sigma": 3.0},
    "noisy_blurred": {"noise_sigma": 5.0, "blur_px": 1.5},
    "uneven_light": {"gradient": 0.3, "vignette": 0.3, "noise_sigma": 3.0, "blur_px": 0.8},
}


def make_scene(camera: dict, obstacles=True):
    return parse_scene({
        "camera": {"mm_per_px": MM_PER_PX, "noise_sigma": 2.0, **camera},
        "robot": {"id": 1, "x_mm": 0.0, "y_mm": -400.0},
        "goal": {"x_mm": GOAL[0], "y_mm": GOAL[1], "radius_mm": 30.0},
        "obstacles": [o[0] for o in OBSTACLES] if obstacles else [],
    }, "test")


def free_poses(rng, n):
    """Random robot poses in view, clear of the goal and of the obstacles."""
    poses = []
    while len(poses) < n:
        x, y = rng.uniform(-850, 850), rng.uniform(-600, 600)
        clear = math.hypot(x - GOAL[0], y - GOAL[1]) > 150 and all(
            math.hypot(x - c[0], y - c[1]) > r * 1.6 + 110 for _, c, r in OBSTACLES)
        if clear:
            poses.append((x, y, rng.uniform(-math.pi, math.pi)))
    return poses


def angle_error_deg(a, b):
    return abs(math.degrees(math.atan2(math.sin(a - b), math.cos(a - b))))


def run_condition(name, camera, n_poses, mm_per_px):
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    scene = make_scene(camera)
    renderer = Renderer(scene, CONFIG.marker, seed=int(rng.integers(1 << 30)))
    pos_err, head_err, goal_err, obs_err = [], [], [], []
    for i, truth in enumerate(free_poses(rng, n_poses)):
        # A fresh pipeline per pose: no tracking help, every frame found from scratch.
        poses = VisionPipeline(CONFIG).process(renderer.render([truth], 0.1 * i), i, i, mm_per_px)
        (robot,) = poses.robots
        assert not robot.missing, f"{name}: robot at {truth} not found"
        pos_err.append(math.hypot(robot.x_mm - truth[0], robot.y_mm - truth[1]))
        head_err.append(angle_error_deg(robot.theta_rad, truth[2]))
        assert poses.goal is not None, f"{name}: goal not found"
        goal_err.append(math.hypot(poses.goal.x_mm - GOAL[0], poses.goal.y_mm - GOAL[1]))
        assert len(poses.obstacles) == len(OBSTACLES), f"{name}: {len(poses.obstacles)} obstacles"
        for _, centre, radius in OBSTACLES:
            nearest = min(poses.obstacles, key=lambda o: math.hypot(o.x_mm - centre[0], o.y_mm - centre[1]))
            obs_err.append(math.hypot(nearest.x_mm - centre[0], nearest.y_mm - centre[1]))
            assert nearest.radius_mm == pytest.approx(radius, rel=0.08)
    return {k: float(np.percentile(v, 95)) for k, v in
            (("pos_mm", pos_err), ("heading_deg", head_err), ("goal_mm", goal_err), ("obstacle_mm", obs_err))}


@pytest.mark.parametrize("name", sorted(CONDITIONS))
def test_known_scale_accuracy_under_camera_conditions(name):
    p95 = run_condition(name, CONDITIONS[name], 12, MM_PER_PX)
    print(f"\n{name:14s} known scale p95: " + " ".join(f"{k}={v:.2f}" for k, v in p95.items()))
    assert p95["pos_mm"] < 1.5
    assert p95["heading_deg"] < 1.5
    assert p95["goal_mm"] < 1.5
    assert p95["obstacle_mm"] < 2.0


def test_scale_from_patch_spacing_when_unknown():
    # One pair alone is never the scale (scale.py: it cannot be checked): a fresh
    # pipeline's first frame of one robot gives no millimetres, its second, whose pair
    # agrees with the first, does.
    rng = np.random.default_rng(zlib.crc32(b"unknown_scale"))
    renderer = Renderer(make_scene({"noise_sigma": 3.0}), CONFIG.marker, seed=int(rng.integers(1 << 30)))
    poses_seen = free_poses(rng, 24)
    pos_err, head_err = [], []
    for i in range(0, len(poses_seen), 2):
        pipeline = VisionPipeline(CONFIG)
        first = pipeline.process(renderer.render([poses_seen[i]], 0.1 * i), i, i, 0.0)
        assert not first.valid and first.robots[0].missing and len(pipeline.report.robots_px) == 1
        truth = poses_seen[i + 1]
        second = pipeline.process(renderer.render([truth], 0.1 * (i + 1)), i + 1, i + 1, 0.0)
        assert second.valid and second.scale_source == "patches"
        (robot,) = second.robots
        assert not robot.missing
        pos_err.append(math.hypot(robot.x_mm - truth[0], robot.y_mm - truth[1]))
        head_err.append(angle_error_deg(robot.theta_rad, truth[2]))
    p95 = {"pos_mm": float(np.percentile(pos_err, 95)), "heading_deg": float(np.percentile(head_err, 95))}
    print("\nunknown scale (thesis 3.3.1), two frames p95: " + " ".join(f"{k}={v:.2f}" for k, v in p95.items()))
    assert p95["pos_mm"] < 15.0  # two pairs' scale: ~1 % error, times up to 1 m from the centre
    assert p95["heading_deg"] < 1.5


def test_learned_scale_converges_over_frames():
    renderer = Renderer(make_scene({"noise_sigma": 3.0}), CONFIG.marker, seed=5)
    pipeline = VisionPipeline(CONFIG)
    rng = np.random.default_rng(5)
    for i, pose in enumerate(free_poses(rng, 30)):
        poses = pipeline.process(renderer.render([pose], 0.1 * i), i, i, 0.0)
    assert poses.valid
    assert poses.mm_per_px == pytest.approx(MM_PER_PX, rel=0.005)


def test_no_robot_and_no_phantoms_on_an_empty_field():
    scene = make_scene({"noise_sigma": 5.0, "brightness": 1.3}, obstacles=False)
    poses = VisionPipeline(CONFIG).process(Renderer(scene, CONFIG.marker).render([], 0.0), 0, 0, MM_PER_PX)
    assert poses.obstacles == []
    (robot,) = poses.robots
    assert robot.missing and robot.confidence == 0.0
    # A missing robot keeps the message valid for the receivers that check every number.
    assert msgspec.msgpack.decode(encode(poses), type=FieldPoses).robots[0].missing
    assert poses.goal is not None  # the goal is painted on the field


def test_lone_green_or_blue_disc_is_not_a_robot():
    """Thesis 3.3.1: the system is not fooled by green or blue unless they sit
    next to each other as on the robot."""
    scene = make_scene({}, obstacles=False)
    img = Renderer(scene, CONFIG.marker).render([], 0.0)
    cv2.circle(img, (100, 100), 9, CONFIG.marker.rear_patch_bgr, -1)
    cv2.circle(img, (300, 400), 9, CONFIG.marker.front_patch_bgr, -1)
    poses = VisionPipeline(CONFIG).process(img, 0, 0, MM_PER_PX)
    assert poses.robots[0].missing


def test_robot_missing_when_out_of_frame_then_found_again_with_its_id():
    renderer = Renderer(make_scene({}), CONFIG.marker)
    pipeline = VisionPipeline(CONFIG, robot_ids=[4])
    seen = pipeline.process(renderer.render([(-600.0, -400.0, 0.5)], 0.0), 0, 0, MM_PER_PX)
    assert seen.robots[0].id == 4 and not seen.robots[0].missing
    gone = pipeline.process(renderer.render([], 0.1), 100_000_000, 1, MM_PER_PX)
    assert gone.robots[0].id == 4 and gone.robots[0].missing
    back = pipeline.process(renderer.render([(-590.0, -400.0, 0.5)], 0.2), 200_000_000, 2, MM_PER_PX)
    assert back.robots[0].id == 4 and not back.robots[0].missing
    assert back.robots[0].x_mm == pytest.approx(-590.0, abs=1.5)


def test_tracker_estimates_velocity_of_a_moving_robot():
    renderer = Renderer(make_scene({}), CONFIG.marker)
    pipeline = VisionPipeline(CONFIG)
    vx, vy, omega = 100.0, -50.0, 0.3  # mm/s, mm/s, rad/s
    for i in range(30):
        t = 0.1 * i
        truth = (-700.0 + vx * t, -200.0 + vy * t, 0.2 + omega * t)
        poses = pipeline.process(renderer.render([truth], t), int(t * 1e9), i, MM_PER_PX)
    robot = poses.robots[0]
    assert robot.vx_mm_s == pytest.approx(vx, abs=10)
    assert robot.vy_mm_s == pytest.approx(vy, abs=10)
    assert robot.omega_rad_s == pytest.approx(omega, abs=0.05)


def test_moving_obstacle_is_detected_where_it_is_now():
    scene = parse_scene({
        "camera": {"mm_per_px": MM_PER_PX},
        "robot": {"id": 1, "x_mm": 0.0, "y_mm": -400.0},
        "goal": {"x_mm": GOAL[0], "y_mm": GOAL[1]},
        "obstacles": [{"shape": "circle", "center_mm": [-400.0, 0.0], "radius_mm": 80.0,
                       "velocity_mm_s": [100.0, 0.0]}],
    }, "test")
    renderer = Renderer(scene, CONFIG.marker)
    pipeline = VisionPipeline(CONFIG)
    for t in (0.0, 1.0, 4.0):
        poses = pipeline.process(renderer.render([(0.0, -400.0, 0.0)], t), int(t * 1e9), 0, MM_PER_PX)
        (obstacle,) = poses.obstacles
        assert obstacle.x_mm == pytest.approx(-400.0 + 100.0 * t, abs=1.0)


def test_obstacle_contour_follows_the_outline():
    poses = VisionPipeline(CONFIG).process(
        Renderer(make_scene({}), CONFIG.marker).render([], 0.0), 0, 0, MM_PER_PX)
    circle = min(poses.obstacles, key=lambda o: math.hypot(o.x_mm, o.y_mm))
    radii = [math.hypot(x, y) for x, y in circle.contour_mm]
    assert 8 <= len(radii) <= 60  # simplified, not every boundary pixel
    assert min(radii) > 100.0 - 2 * MM_PER_PX and max(radii) < 100.0 + MM_PER_PX


def test_windowed_and_full_frame_strategies_agree():
    renderer = Renderer(make_scene({"noise_sigma": 3.0, "blur_px": 1.0}), CONFIG.marker, seed=2)
    img = renderer.render([(-500.0, -300.0, 1.0)], 0.0)
    a = VisionPipeline(CONFIG, strategy="windowed").process(img, 0, 0, MM_PER_PX)
    b = VisionPipeline(CONFIG, strategy="full_frame").process(img, 0, 0, MM_PER_PX)
    # Same pixels measured, so the same numbers up to floating-point rounding.
    same = lambda p, q: p == pytest.approx(q, abs=1e-9)
    assert same((a.robots[0].x_mm, a.robots[0].y_mm, a.robots[0].theta_rad),
                (b.robots[0].x_mm, b.robots[0].y_mm, b.robots[0].theta_rad))
    assert same((a.goal.x_mm, a.goal.y_mm), (b.goal.x_mm, b.goal.y_mm))
    key = lambda o: (o.x_mm, o.y_mm, o.radius_mm, len(o.contour_mm))
    assert same([v for o in sorted(map(key, a.obstacles)) for v in o],
                [v for o in sorted(map(key, b.obstacles)) for v in o])


# --- command line and configuration ---------------------------------------------------

def test_detect_cli_on_a_rendered_png(tmp_path, capsys):
    path = tmp_path / "frame.png"
    cv2.imwrite(str(path), Renderer(make_scene({}), CONFIG.marker).render([(-300.0, 200.0, 1.0)], 0.0))
    assert cli.main([str(path), "--mm-per-px", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (robot,) = out["robots"]
    assert robot["id"] == 1
    assert robot["x_mm"] == pytest.approx(-300.0, abs=1.5) and robot["y_mm"] == pytest.approx(200.0, abs=1.5)
    assert robot["theta_rad"] == pytest.approx(1.0, abs=0.02)
    assert out["goal"]["x_mm"] == pytest.approx(GOAL[0], abs=1.5)
    assert len(out["obstacles"]) == 3
    assert all({"x_mm", "y_mm", "radius_mm", "contour_mm"} <= set(o) for o in out["obstacles"])


def test_detect_cli_measures_scale_without_mm_per_px(tmp_path, capsys):
    # Two robots' pairs agreeing give the scale; one robot's pair alone cannot be checked.
    path = tmp_path / "frame.png"
    renderer = Renderer(make_scene({}), CONFIG.marker)
    cv2.imwrite(str(path), renderer.render([(-300.0, 200.0, 1.0), (500.0, -450.0, -2.0)], 0.0))
    assert cli.main([str(path), "--json", "--robots", "1,2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scale_known"] and out["mm_per_px"] == pytest.approx(MM_PER_PX, rel=0.02)
    cv2.imwrite(str(path), renderer.render([(-300.0, 200.0, 1.0)], 0.0))
    assert cli.main([str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert not out["scale_known"] and out["robots"] == [] and len(out["pixels"]["robots"]) == 1


@pytest.mark.parametrize("content", [None, b"not an image at all"])
def test_detect_cli_unreadable_image_is_one_line_error(tmp_path, capsys, content):
    path = tmp_path / "broken.png"
    if content is not None:
        path.write_bytes(content)
    assert cli.main([str(path), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert str(path) in err and "\n" not in err


def test_user_config_overrides_one_field_and_bad_fields_name_file_and_field(tmp_path):
    good = tmp_path / "vision.toml"
    good.write_text("[area]\nmin_patch_px = 55\n")
    config = load_vision_config(good)
    assert config.area.min_patch_px == 55 and config.area.min_goal_px == CONFIG.area.min_goal_px
    bad = tmp_path / "bad.toml"
    bad.write_text("[threshold.goal]\nhue_max = 200\n")
    with pytest.raises(VisionConfigError, match=r"bad\.toml: threshold\.goal\.hue_max: must be <= 179"):
        load_vision_config(bad)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[marker]\npatch_radius = 25\n")
    with pytest.raises(VisionConfigError, match=r"unknown\.toml: marker\.patch_radius: unknown field"):
        load_vision_config(unknown)
    with pytest.raises(VisionConfigError, match="missing.toml: file not found"):
        load_vision_config(tmp_path / "missing.toml")


# --- a team in one image ------------------------------------------------------------------

TEAM_POSES = [(-600.0 + 280.0 * (k % 5), 450.0 - 300.0 * (k // 5), 0.3 * k) for k in range(11)]


@pytest.mark.parametrize("n", [1, 4, 11])
def test_detect_reports_every_robot_in_field_order(tmp_path, capsys, n):
    path = tmp_path / "team.png"
    cv2.imwrite(str(path), Renderer(make_scene({}, obstacles=False), CONFIG.marker).render(TEAM_POSES[:n], 0.0))
    assert cli.main([str(path), "--mm-per-px", "3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["id"] for r in out["robots"]] == list(range(1, n + 1)) and out["missing"] == []
    for robot, (x, y, theta) in zip(out["robots"], TEAM_POSES[:n]):   # the poses are listed in field order
        assert (robot["x_mm"], robot["y_mm"]) == (pytest.approx(x, abs=2.0), pytest.approx(y, abs=2.0))
        assert math.cos(robot["theta_rad"] - theta) > 0.999


def test_detect_names_the_expected_ids_and_says_which_are_missing(tmp_path, capsys):
    path = tmp_path / "three.png"
    cv2.imwrite(str(path), Renderer(make_scene({}, obstacles=False), CONFIG.marker).render(TEAM_POSES[:3], 0.0))
    assert cli.main([str(path), "--mm-per-px", "3", "--robots", "7,8,9,10", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["id"] for r in out["robots"]] == [7, 8, 9] and out["missing"] == [10]
