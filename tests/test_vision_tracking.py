"""Many robots over many frames: stable ids, crossing paths, lost and found, id colours,
velocities, latency prediction, confidence (thesis 3.3.1 data association)."""
from __future__ import annotations

import math

import tomllib
from dataclasses import replace

import pytest

from fieldnav.core.scene import parse_scene
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.vision.tools import testset
from fieldnav.services.vision.config import default_config_text, load_vision_config, parse_vision_config
from fieldnav.services.vision.pipeline import VisionPipeline

CONFIG = load_vision_config()
MM_PER_PX = 3.0
DT_S = 0.1
NS = 1_000_000_000


def empty_scene(**camera):
    return parse_scene({"camera": {"mm_per_px": MM_PER_PX, "noise_sigma": 3.0, **camera},
                        "robot": {"id": 1, "x_mm": 0.0, "y_mm": 0.0},
                        "goal": {"x_mm": 850.0, "y_mm": 620.0},
                        "obstacles": [{"shape": "circle", "center_mm": [600.0, -500.0], "radius_mm": 80.0}]}, "t")


def run(renderer, pipeline, trajectory, frames):
    """trajectory(t) → [(x, y, theta, id)] in view; yields (truth, poses) per frame."""
    for i in range(frames):
        t = i * DT_S
        truth = trajectory(t)
        poses = pipeline.process(renderer.render(truth, t), int(round(t * NS)), i, MM_PER_PX)
        yield truth, poses


def assert_ids_follow_truth(truth, poses, tol_mm=3.0):
    by_id = {r.id: r for r in poses.robots}
    for x, y, _, rid in truth:
        r = by_id[rid]
        assert not r.missing, f"robot {rid} missing at ({x:.0f}, {y:.0f})"
        assert math.hypot(r.x_mm - x, r.y_mm - y) < tol_mm, f"robot {rid} at ({r.x_mm:.0f}, {r.y_mm:.0f}), " \
                                                              f"truly at ({x:.0f}, {y:.0f}): ids swapped?"


def start_pipeline(renderer, ids, first_truth, config=CONFIG):
    """A pipeline whose ids are bound to the robots by a first frame, as a real system
    starts from known initial positions (thesis 3.3.1): each id is taken by the
    detection nearest its known start."""
    pipeline = VisionPipeline(config, robot_ids=ids)
    for x, y, th, rid in first_truth:
        pipeline.tracker.seed(rid, x, y, th, 0)
    return pipeline


def test_three_robots_keep_their_ids_over_many_frames():
    renderer = Renderer(empty_scene(), CONFIG.marker, seed=1)

    def trajectory(t):
        return [(-600 + 120 * t, -300 + 40 * math.sin(t), 0.3, 1),
                (0.0 + 80 * math.cos(0.8 * t), 200 + 80 * math.sin(0.8 * t), 0.8 * t + math.pi / 2, 2),
                (500 - 100 * t, 300.0, math.pi, 3)]
    pipeline = start_pipeline(renderer, [1, 2, 3], trajectory(0.0))
    for truth, poses in run(renderer, pipeline, trajectory, 30):
        assert_ids_follow_truth(truth, poses)
        assert poses.stamp_ns == int(round(poses.seq * DT_S * NS))


def test_eleven_robots_keep_their_ids_and_cost_no_phantoms():
    renderer = Renderer(testset.bench_scene(640, 480), CONFIG.marker, seed=2)
    ids = list(range(1, 12))
    trajectory = lambda t: testset.bench_poses(11, t)
    pipeline = start_pipeline(renderer, ids, trajectory(0.0))
    for truth, poses in run(renderer, pipeline, trajectory, 15):
        assert len(poses.robots) == 11
        assert_ids_follow_truth(truth, poses)
        assert len(poses.obstacles) == 3 and poses.goal is not None


def test_crossing_paths_do_not_swap_ids():
    """Robot 1 drives right along y = 0; robot 2 drives up along x = 0 and crosses
    the same point 1.7 s later; robots 3 and 4 pass head-on in lanes 200 mm apart."""
    renderer = Renderer(empty_scene(), CONFIG.marker, seed=3)
    v = 200.0  # mm/s

    def trajectory(t):
        return [(-300 + v * t, 0.0, 0.0, 1),
                (0.0, -640 + v * t, math.pi / 2, 2),
                (-700 + v * t, 400.0, 0.0, 3),
                (700 - v * t, 600.0, math.pi, 4)]
    pipeline = start_pipeline(renderer, [1, 2, 3, 4], trajectory(0.0))
    for truth, poses in run(renderer, pipeline, trajectory, 50):
        assert_ids_follow_truth(truth, poses)


def test_robot_leaving_the_view_is_missing_then_found_again_with_its_id():
    """Robot 1 backs out through the left edge at 250 mm/s, is gone for longer than
    tracker.lost_after_s, and comes back; robots 2 and 3 stay in view throughout."""
    renderer = Renderer(empty_scene(), CONFIG.marker, seed=4)
    m = CONFIG.marker
    half_w = 320 * MM_PER_PX
    x_of_1 = lambda t: -750 - 250 * t if t < 1.4 else -1100 + 250 * (t - 1.4)

    def trajectory(t):
        return [(x_of_1(t), -450.0, math.pi, 1), (200 + 50 * t, -200.0, 0.0, 2),
                (-200.0, 300 - 40 * t, -math.pi / 2, 3)]
    pipeline = start_pipeline(renderer, [1, 2, 3], trajectory(0.0))
    seen = []
    for truth, poses in run(renderer, pipeline, trajectory, 30):
        x1 = truth[0][0]
        patches_in_view = x1 - m.patch_offset_mm - m.patch_radius_mm > -half_w + 1
        assert_ids_follow_truth([r for r in truth if r[3] != 1 or patches_in_view], poses)
        robot1 = next(r for r in poses.robots if r.id == 1)
        if x1 + m.body_radius_mm < -half_w:  # wholly out of view
            assert robot1.missing and robot1.confidence == 0.0
        seen.append(not robot1.missing)
    assert seen[0] and not all(seen) and seen[-1], "robot 1 should be seen, lost, then seen again"


def test_id_colours_name_robots_even_after_they_swap_places():
    data = tomllib.loads(default_config_text())
    data["id_patch"] = [
        {"robot_id": 1, "bgr": [200, 40, 200], "hue_min": 135, "hue_max": 165, "sat_min": 90, "val_min": 50},
        {"robot_id": 2, "bgr": [30, 220, 230], "hue_min": 27, "hue_max": 40, "sat_min": 90, "val_min": 50},
        {"robot_id": 3, "bgr": [220, 210, 40], "hue_min": 84, "hue_max": 93, "sat_min": 90, "val_min": 50},
    ]
    config = parse_vision_config(data, "test")
    renderer = Renderer(empty_scene(), config.marker, seed=5)
    spots = [(-500.0, -200.0, 0.2), (100.0, 300.0, 2.0), (400.0, -300.0, -1.0)]
    pipeline = VisionPipeline(config, robot_ids=[1, 2, 3])
    # No seeded tracks and the robots jump between frames: only the colours can tell them apart.
    for i, order in enumerate([(0, 1, 2), (2, 0, 1), (1, 2, 0), (2, 1, 0)]):
        truth = [(*spots[k], rid) for k, rid in zip(order, (1, 2, 3))]
        poses = pipeline.process(renderer.render(truth, i * DT_S), int(i * DT_S * NS), i, MM_PER_PX)
        assert_ids_follow_truth(truth, poses)


def test_velocities_and_latency_prediction():
    config = load_vision_config()
    latency_s = 0.2
    config = replace(config, tracker=replace(config.tracker, predict_latency_s=latency_s))
    renderer = Renderer(empty_scene(), config.marker, seed=6)
    vx, vy, omega = 120.0, -60.0, 0.25
    pipeline = VisionPipeline(config, robot_ids=[7])
    truth_at = lambda t: (-700 + vx * t, 200 + vy * t, 0.1 + omega * t, 7)
    for truth, poses in run(renderer, pipeline, lambda t: [truth_at(t)], 30):
        pass
    (robot,) = poses.robots
    t_last = 29 * DT_S
    ahead = truth_at(t_last + latency_s)
    assert robot.vx_mm_s == pytest.approx(vx, abs=8) and robot.vy_mm_s == pytest.approx(vy, abs=8)
    assert robot.omega_rad_s == pytest.approx(omega, abs=0.05)
    assert robot.x_mm == pytest.approx(ahead[0], abs=3.0) and robot.y_mm == pytest.approx(ahead[1], abs=3.0)
    assert robot.theta_rad == pytest.approx(ahead[2], abs=0.02)
    # A latency measured by the caller adds to the configured one.
    later = pipeline.process(renderer.render([truth_at(3.0)], 3.0), 3 * NS, 31, MM_PER_PX, latency_s=0.1)
    assert later.robots[0].x_mm == pytest.approx(truth_at(3.0 + latency_s + 0.1)[0], abs=3.0)


def test_confidence_drops_when_a_patch_is_partly_hidden():
    renderer = Renderer(empty_scene(noise_sigma=2.0), CONFIG.marker, seed=7)
    pose = (-300.0, 0.0, 0.0, 1)
    clean = VisionPipeline(CONFIG).process(renderer.render([pose], 0.0), 0, 0, MM_PER_PX).robots[0]
    img = renderer.render([pose], 0.0)
    u, v = renderer.to_pixel(pose[0] + CONFIG.marker.patch_offset_mm, pose[1])
    img[int(v) - 10:int(v) + 11, int(u):int(u) + 12] = CONFIG.marker.body_bgr  # cover the front patch's front half
    hidden = VisionPipeline(CONFIG).process(img, 0, 0, MM_PER_PX).robots[0]
    assert clean.confidence > 0.85
    assert not hidden.missing and hidden.confidence < clean.confidence - 0.2


def test_windowed_tracking_between_whole_image_passes_finds_the_same_poses():
    """search.full_pass_every = 4: frames between whole-image passes are measured only in
    windows around the previous finds; the poses come out as with a pass every frame."""
    import dataclasses

    from fieldnav.core.scene import load_scene
    from fieldnav.services.field_emu.render import Renderer
    from fieldnav.services.vision.config import load_vision_config
    from fieldnav.services.vision.pipeline import VisionPipeline
    from pathlib import Path

    config = load_vision_config()
    scene = load_scene(Path(__file__).resolve().parents[1] / "scenes" / "demo.toml")
    renderer = Renderer(scene, config.marker)
    frames = [renderer.render([(-700 + 12.0 * i, -40 + 2.0 * i, 0.02 * i)], 0.1 * i) for i in range(30)]
    results = {}
    for every in (1, 4):
        pipeline = VisionPipeline(dataclasses.replace(config, search=dataclasses.replace(
            config.search, full_pass_every=every)), robot_ids=[1])
        results[every] = [pipeline.process(f, stamp_ns=i * 100_000_000, seq=i, mm_per_px=3.0)
                          for i, f in enumerate(frames)]
    for every_frame, tracked in zip(results[1], results[4]):
        a, b = every_frame.robots[0], tracked.robots[0]
        assert not b.missing
        assert abs(a.x_mm - b.x_mm) < 0.01 and abs(a.y_mm - b.y_mm) < 0.01
        assert len(every_frame.obstacles) == len(tracked.obstacles) == 1
        assert tracked.goal is not None
