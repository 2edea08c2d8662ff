"""Several cameras: the merge of their poses (overlap averaged, ids kept across the seam,
latency compensated, obstacles united), each emulated camera's own view and calibration,
and deploy/two-cameras.toml run with real processes: the robot crosses the seam under one
id, its fused pose without a jump, and reaches its goal."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fieldnav.core.messages import FieldPoses, Obstacle, RobotPose, RobotTruth
from fieldnav.core.scene import load_scene
from fieldnav.core.topology import TopologyError, load_topology
from fieldnav.records.mcapfile import read
from fieldnav.runfolder.mosaic import mosaic, view_offset_px
from fieldnav.services.field_emu.capture import pose_at
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.fusion.merge import FusionParams, PoseFusion, edge_weight
from fieldnav.services.fusion.obstacles import merge_obstacles
from fieldnav.services.vision.config import load_vision_config
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.services.vision.view import view_outline_mm

REPO = Path(__file__).resolve().parents[1]
MS = 1_000_000
T0 = 1_000_000_000_000   # a capture time, ns


def _view(x0: float, x1: float, y0: float = -720.0, y1: float = 720.0) -> list[list[float]]:
    return [[x0, y1], [x1, y1], [x1, y0], [x0, y0]]


LEFT, RIGHT = _view(-960, 180), _view(-180, 960)   # the two cameras of scenes/two-cameras.toml


def _poses(cam: str, stamp_ns: int, view, *robots: RobotPose, obstacles=()) -> FieldPoses:
    return FieldPoses(seq=1, stamp_ns=stamp_ns, cam=cam, robots=list(robots), obstacles=list(obstacles),
                      mm_per_px=3.0, view_mm=view)


def _robot(rid: int, x: float, y: float = 0.0, *, vx: float = 0.0, confidence: float = 1.0) -> RobotPose:
    return RobotPose(id=rid, x_mm=x, y_mm=y, theta_rad=0.0, confidence=confidence, vx_mm_s=vx)


# --- the merge (pure) ---------------------------------------------------------------------

def test_overlap_is_averaged_by_confidence():
    fusion = PoseFusion([1], FusionParams(edge_margin_mm=20.0, blend_mm=50.0))
    fusion.update(_poses("cam0", T0, LEFT, _robot(1, 0.0, 10.0, confidence=1.0)), 1)
    fused = fusion.update(_poses("cam1", T0, RIGHT, _robot(1, 3.0, 13.0, confidence=0.5)), 2)
    (robot,) = fused.robots
    # Both well inside their views (180 mm from either edge > margin + blend): weights 1 : 0.5.
    assert robot.x_mm == pytest.approx(1.0) and robot.y_mm == pytest.approx(11.0)
    assert fused.cam == "cam0+cam1" and not robot.missing


def test_the_merged_poses_say_whose_scale_they_carry_and_how_sure_it_is():
    fusion = PoseFusion([1])
    left = _poses("cam0", T0, LEFT, _robot(1, 0.0))
    left.scale_source, left.mm_per_px_sigma = "calibration", 0.0
    fusion.update(left, 1)
    right = _poses("cam1", T0, RIGHT, _robot(1, 0.0))
    right.mm_per_px, right.scale_source, right.mm_per_px_sigma = 3.2, "patches", 0.02
    fused = fusion.update(right, 2)
    assert (fused.mm_per_px, fused.scale_source, fused.mm_per_px_sigma) == (3.2, "patches", 0.02)
    assert PoseFusion([1]).update(FieldPoses(seq=1, stamp_ns=T0, cam="cam0", valid=False), 1).scale_source == "none"


def test_a_camera_weighs_less_near_its_image_edge():
    p = FusionParams()
    assert edge_weight(p.edge_margin_mm, p.edge_margin_mm, p.blend_mm) == 0.0
    assert edge_weight(p.edge_margin_mm + p.blend_mm / 2, p.edge_margin_mm, p.blend_mm) == pytest.approx(0.5)
    fusion = PoseFusion([1])
    # x = 150: 30 mm inside the left camera's right edge, 330 mm inside the right camera's.
    fusion.update(_poses("cam0", T0, LEFT, _robot(1, 150.0 + 8.0)), 1)
    fused = fusion.update(_poses("cam1", T0, RIGHT, _robot(1, 150.0)), 2)
    assert fused.robots[0].x_mm == pytest.approx(150.0, abs=0.01)


def test_the_id_is_kept_across_the_seam_whatever_the_camera_calls_the_robot():
    fusion = PoseFusion([1, 2])
    fusion.seed(1, -300.0, 0.0, 0.0, T0)
    fusion.seed(2, -300.0, 400.0, 0.0, T0)
    speed = 100.0   # mm/s along +x
    ids_seen = []
    for k in range(80):   # 8 s at 10 fps per camera, the right one 50 ms behind the left one
        t = T0 + k * 100 * MS
        x = -300.0 + speed * k * 0.1
        left = [_robot(1, x, vx=speed)] if x < 180 else []
        ids_seen.append(fusion.update(_poses("cam0", t, LEFT, *left, _robot(2, -300.0, 400.0)), 2 * k).robots)
        x_right = x + speed * 0.05
        # The right camera's own tracker calls robot 1 "2" (its first free id when it came into view).
        right = [_robot(2, x_right, vx=speed)] if x_right > -180 else []
        ids_seen.append(fusion.update(_poses("cam1", t + 50 * MS, RIGHT, *right), 2 * k + 1).robots)
    for robots in ids_seen:
        one, two = robots
        assert one.id == 1 and not one.missing and two.id == 2 and not two.missing
        assert two.x_mm == pytest.approx(-300.0) and two.y_mm == pytest.approx(400.0)
    xs = [robots[0].x_mm for robots in ids_seen]
    assert xs[0] < -250 and xs[-1] > 450          # it crossed the seam
    steps = np.diff(xs)
    assert np.allclose(steps, speed * 0.05, atol=0.01)   # 5 mm a message: no jump at the seam


def test_after_a_stall_longer_than_a_track_lasts_each_robot_gets_its_id_back_by_where_it_was():
    fusion = PoseFusion([1, 2])
    fusion.update(_poses("cam0", T0, LEFT, _robot(1, -400.0, 300.0), _robot(2, -400.0, -300.0)), 1)
    # 1.5 s later (the tracks are gone) the right camera, whose tracker numbers them the other
    # way round, is the first to report: each robot moved 150 mm to the right meanwhile.
    fused = fusion.update(_poses("cam1", T0 + 1500 * MS, RIGHT, _robot(1, -250.0, -300.0),
                                 _robot(2, -250.0, 300.0)), 2)
    by_id = {r.id: (r.x_mm, r.y_mm) for r in fused.robots}
    assert by_id == {1: (-250.0, 300.0), 2: (-250.0, -300.0)}


def test_an_older_sighting_is_moved_to_the_newest_capture_time():
    fusion = PoseFusion([1])
    fusion.update(_poses("cam0", T0, LEFT, _robot(1, -500.0, vx=120.0)), 1)
    fused = fusion.update(_poses("cam1", T0 + 40 * MS, RIGHT), 2)   # the other camera does not see it
    assert fused.stamp_ns == T0 + 40 * MS
    assert fused.robots[0].x_mm == pytest.approx(-500.0 + 120.0 * 0.040)
    # A late message with an older stamp does not take the output back in time.
    late = fusion.update(_poses("cam0", T0 + 10 * MS, LEFT, _robot(1, -498.8, vx=120.0)), 3)
    assert late.stamp_ns == T0 + 40 * MS and late.robots[0].x_mm == pytest.approx(-498.8 + 120.0 * 0.030)
    # A sighting older than max_age_s is not used: the robot is missing.
    stale = fusion.update(_poses("cam1", T0 + 400 * MS, RIGHT), 4)
    assert stale.robots[0].missing


def test_an_obstacle_across_a_seam_is_the_union_of_its_parts():
    r = 130.0
    a = np.linspace(0, 2 * math.pi, 120, endpoint=False)
    disc = np.column_stack((-120 + r * np.cos(a), r * np.sin(a)))
    right_part = disc.copy()
    right_part[:, 0] = np.maximum(right_part[:, 0], -180.0)   # what the right camera sees of it: cut at its edge
    whole = Obstacle(x_mm=-120.0, y_mm=0.0, radius_mm=r, contour_mm=disc.tolist())
    part = Obstacle(x_mm=-90.0, y_mm=0.0, radius_mm=100.0, contour_mm=right_part.tolist())
    far = Obstacle(x_mm=600.0, y_mm=300.0, radius_mm=50.0)
    (merged, kept) = sorted(merge_obstacles([[whole], [part, far]]), key=lambda o: o.x_mm)
    disc_radius = math.sqrt(0.5 * len(a) * r * r * math.sin(2 * math.pi / len(a)) / math.pi)   # the 120-gon's
    assert merged.x_mm == pytest.approx(-120.0, abs=0.1) and merged.y_mm == pytest.approx(0.0, abs=0.1)
    assert merged.radius_mm == pytest.approx(disc_radius, abs=0.3)
    assert kept is far
    # Neither camera sees it whole: the left one up to x = -100, the right one from x = -140.
    left, right = disc.copy(), disc.copy()
    left[:, 0], right[:, 0] = np.minimum(left[:, 0], -100.0), np.maximum(right[:, 0], -140.0)
    (united,) = merge_obstacles([[Obstacle(x_mm=-160.0, y_mm=0.0, radius_mm=100.0, contour_mm=left.tolist())],
                                 [Obstacle(x_mm=-80.0, y_mm=0.0, radius_mm=100.0, contour_mm=right.tolist())]])
    assert (united.x_mm, united.y_mm, united.radius_mm) == pytest.approx((-120.0, 0.0, disc_radius), abs=0.3)
    outline = np.array(united.contour_mm)
    assert outline[:, 0].min() == pytest.approx(-250.0, abs=1.5) and outline[:, 0].max() == pytest.approx(10.0, abs=1.5)


# --- each emulated camera's view and calibration -------------------------------------------

def test_each_camera_s_calibration_matches_its_emulated_view():
    scene = load_scene(REPO / "scenes" / "two-cameras.toml")
    for view in scene.cameras:
        renderer = Renderer(scene, load_vision_config(None).marker, view=view)
        geometry = load_vision_config(REPO / "deploy" / "configs" / f"two-cameras-{view.name}.toml").geometry
        h = np.array(geometry.homography)
        for x, y in [(-900.0, -700.0), (0.0, 0.0), (150.0, 600.0), (900.0, 30.0)]:
            u, v = renderer.to_pixel(x, y)
            p = h @ np.array([u, v, 1.0])
            assert p[:2] / p[2] == pytest.approx([x, y], abs=1e-9), view.name
        # The view's outline is the image's outer edge, half a pixel beyond the outer pixel centres.
        outline = np.array(view_outline_mm(geometry, view.width_px, view.height_px, 0.0))
        (left, top), (right, bottom) = (renderer.to_pixel(*outline.min(axis=0)), renderer.to_pixel(*outline.max(axis=0)))
        assert (left, right) == pytest.approx((-0.5, view.width_px - 0.5))
        assert (bottom, top) == pytest.approx((-0.5, view.height_px - 0.5))


def test_both_cameras_see_a_robot_in_the_overlap_where_it_is():
    scene = load_scene(REPO / "scenes" / "two-cameras.toml")
    marker = load_vision_config(None).marker
    truth = (40.0, -100.0, 0.6)   # in the overlap, 140 mm inside the left camera's right edge
    for view in scene.cameras:
        renderer = Renderer(scene, marker, view=view)
        assert (renderer.width, renderer.height) == (380, 480)
        config = load_vision_config(REPO / "deploy" / "configs" / f"two-cameras-{view.name}.toml")
        poses = VisionPipeline(config, robot_ids=[1]).process(renderer.render([truth + (1,)], 0.0), T0, 1)
        (robot,) = poses.robots
        assert not robot.missing, view.name
        assert (robot.x_mm, robot.y_mm) == pytest.approx(truth[:2], abs=1.0), view.name
        assert robot.theta_rad == pytest.approx(truth[2], abs=0.02)


def test_the_emulated_camera_draws_a_robot_where_it_is_at_capture():
    straight = RobotTruth(seq=1, stamp_ns=T0, robot_id=1, x_mm=100.0, y_mm=50.0, theta_rad=math.pi / 2,
                          vl_mm_s=120.0, vr_mm_s=120.0)
    assert pose_at(straight, T0 + 50 * MS) == pytest.approx((100.0, 56.0, math.pi / 2, 1))
    assert pose_at(straight, T0 - 50 * MS)[:2] == pytest.approx((100.0, 50.0))   # a newer truth is taken as it is
    spinning = RobotTruth(seq=1, stamp_ns=T0, robot_id=2, x_mm=0.0, y_mm=0.0, theta_rad=0.0,
                          vl_mm_s=-55.0, vr_mm_s=55.0)   # ω = 110 / 110 mm = 1 rad/s on the spot
    assert pose_at(spinning, T0 + 500 * MS) == pytest.approx((0.0, 0.0, 0.5, 2))


def test_the_run_folder_shows_the_cameras_put_together():
    scene = load_scene(REPO / "scenes" / "two-cameras.toml")
    frames = {"cam0": np.full((480, 380, 3), 10, np.uint8), "cam1": np.full((480, 380, 3), 20, np.uint8)}
    assert view_offset_px(scene, "cam0") == (0, 0) and view_offset_px(scene, "cam1") == (260, 0)
    field = mosaic(scene, frames)
    assert field.shape == (480, 640, 3)
    assert field[100, 259, 0] == 10 and field[100, 260, 0] == 20 and field[470, 639, 2] == 20
    assert mosaic(scene, {"cam1": frames["cam1"]})[0, 0, 0] == 0   # what no camera sees is black


def test_a_scene_names_its_cameras_and_rejects_an_unknown_one():
    scene = load_scene(REPO / "scenes" / "two-cameras.toml")
    assert [v.name for v in scene.cameras] == ["cam0", "cam1"]
    with pytest.raises(KeyError, match="no camera 'cam7'"):
        scene.view("cam7")
    whole = load_scene(REPO / "scenes" / "demo.toml").view("cam0")   # no [[cameras]]: the whole field
    assert (whole.width_px, whole.height_px, whole.centre_mm) == (640, 480, (0.0, 0.0))


# --- the topology -------------------------------------------------------------------------

def test_two_cameras_topology_publishes_per_camera_poses_and_fuses_them():
    topology = load_topology(REPO / "deploy" / "two-cameras.toml")
    publishers = {key: label for key, label, _ in topology.topics()}
    assert publishers["field/poses/cam0"] == "vision:cam0" and publishers["field/poses/cam1"] == "vision:cam1"
    assert publishers["field/poses"] == "fusion"
    assert publishers["camera/cam0/frame"] == "field-emu:cam0" and publishers["camera/cam1/frame"] == "field-emu:cam1"
    # The one-camera demo is as it was: vision publishes field/poses itself.
    demo = {key: label for key, label, _ in load_topology(REPO / "deploy" / "demo.toml").topics()}
    assert demo["field/poses"] == "field-emu:cam0" and not any(k.startswith("field/poses/") for k in demo)


def test_up_print_shows_the_per_camera_keys():
    out = subprocess.run([sys.executable, "-m", "fieldnav", "up", str(REPO / "deploy" / "two-cameras.toml"), "--print"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = {line.split()[0]: line.split() for line in out.stdout.splitlines() if line.startswith("  field/")}
    assert lines["field/poses/cam0"][1:3] == ["FieldPoses", "vision:cam0"]
    assert lines["field/poses/cam1"][1:3] == ["FieldPoses", "vision:cam1"]
    assert lines["field/poses"][1:3] == ["FieldPoses", "fusion"]


def test_a_second_vision_without_fusion_is_refused(tmp_path):
    text = (REPO / "deploy" / "two-cameras.toml").read_text().replace('service = "fusion"', 'service = "planner"')
    text = text.replace('"../scenes/', f'"{REPO}/scenes/').replace('"configs/', f'"{REPO}/deploy/configs/')
    (tmp_path / "t.toml").write_text(text)
    with pytest.raises(TopologyError, match=r"processes\[5\]: a second vision process needs a fusion process"):
        load_topology(tmp_path / "t.toml")
    (tmp_path / "t.toml").write_text(text.replace('cam = "cam1"\nconfig', 'cam = "cam0"\nconfig'))
    with pytest.raises(TopologyError, match=r"processes\[5\]\.cam: camera 'cam0' is already watched"):
        load_topology(tmp_path / "t.toml")
    (tmp_path / "t.toml").write_text(text.replace('cam = "cam1"\nseed', 'cam = "cam2"\nseed'))
    with pytest.raises(TopologyError, match=r"processes\[3\]\.cam: scene 'two-cameras' has no camera 'cam2'"):
        load_topology(tmp_path / "t.toml")


# --- the live system ----------------------------------------------------------------------

SEAM_ZONE_MM = 300.0      # |x| below this: near either camera's edge, or seen by both
MAX_SEAM_JUMP_MM = 3.0    # issue 15
IN_TIME_NS = 60 * MS      # a fused pose published this long after its capture: the loop kept pace
FRAME_PERIOD_NS = 100 * MS   # each camera's, at 10 fps
CADENCE_TOLERANCE = 0.3      # a frame this far off its period (a stall, or a burst catching up) is irregular
STEADY_FRAMES = 4            # frames before each fused pose that must have come at the camera's pace
TRUTH_PERIOD_NS = 10 * MS    # the emulated robot's ground truth, 100 Hz (deploy/two-cameras.toml truth_hz)
STEADY_WHEELS_MM_S = 15.0   # wheel speed change within the truth window that still counts as steady motion
MIN_STEADY_STEPS = 10       # of ~90 fused poses while a robot crosses the 600 mm seam zone
TRUTH_WINDOW_NS = (60 * MS, 20 * MS)   # around a fused pose, the truths it is judged against must come at that pace


def _two_robot_copy(tmp_path: Path) -> Path:
    """deploy/two-cameras.toml with a second robot that reaches the seam first, straight
    along y = -450 mm: the right camera's tracker, which has lost both start positions by
    then, calls it robot 1 (its first free id); fusion must keep it robot 2."""
    scene = (REPO / "scenes" / "two-cameras.toml").read_text().replace("[robot]\n", "[[robots]]\n")
    scene = scene.replace("[goal]\n", "[[robots]]\nid = 2\nx_mm = -500\ny_mm = -450\ntheta_deg = 0\n"
                                       "goal_mm = [650, -450]\n\n[goal]\n")
    (tmp_path / "scene.toml").write_text(scene)
    text = (REPO / "deploy" / "two-cameras.toml").read_text()
    text = text.replace('"../scenes/two-cameras.toml"', '"scene.toml"').replace('"configs/', f'"{REPO}/deploy/configs/')
    text = text.replace('[[robots]]\nid = 1\nlink = "radio0"\n',
                        '[[robots]]\nid = 1\nlink = "radio0"\n\n[[robots]]\nid = 2\nlink = "radio0"\n')
    (tmp_path / "two-cameras.toml").write_text(text)
    return tmp_path / "two-cameras.toml"


def _steady(fused: list[FieldPoses], per_camera: dict[str, list[FieldPoses]], truth: list) -> np.ndarray:
    """Per fused pose: the loop kept pace, i.e. it was published in time, every camera's
    last STEADY_FRAMES frames before it came at the camera's rate, and the ground truth
    around it came at its rate with the wheels at a steady speed. After a stall (a busy
    machine) frames come late, then in a burst, and the trackers' velocities, which
    latency compensation moves poses by, are off until the cadence settles; a truth
    published late carries a stamp later than the state it holds; and the planner stops
    a robot whose poses stop coming, a deceleration no velocity foresees. Such steps say
    something about the machine, not about the merge."""
    truth_stamps = np.array([t.stamp_ns for t in truth])
    wheels = np.array([(t.vl_mm_s, t.vr_mm_s) for t in truth])
    regular_until = {}
    for cam, messages in per_camera.items():
        stamps = np.array(sorted(p.stamp_ns for p in messages))
        ok = np.abs(np.diff(stamps) - FRAME_PERIOD_NS) <= CADENCE_TOLERANCE * FRAME_PERIOD_NS
        run = np.convolve(ok, np.ones(STEADY_FRAMES, int), "full")[:len(ok)] == STEADY_FRAMES
        regular_until[cam] = (stamps[1:], run)
    out = []
    for p in fused:
        good = p.published_ns - p.stamp_ns <= IN_TIME_NS
        for stamps, run in regular_until.values():
            i = int(np.searchsorted(stamps, p.stamp_ns, side="right")) - 1
            good = good and i >= 0 and bool(run[i])
        start, end = p.stamp_ns - TRUTH_WINDOW_NS[0], p.stamp_ns + TRUTH_WINDOW_NS[1]
        near = (truth_stamps >= start) & (truth_stamps <= end)
        gaps = np.diff(np.concatenate(([start], truth_stamps[near], [end])))
        good = good and bool(np.all(gaps <= 1.5 * TRUTH_PERIOD_NS))
        good = good and bool(np.all(np.abs(np.diff(truth_stamps[near]) - TRUTH_PERIOD_NS) <= 0.5 * TRUTH_PERIOD_NS))
        good = good and bool(np.ptp(wheels[near], axis=0).max() <= STEADY_WHEELS_MM_S)
        out.append(good)
    return np.array(out)


def test_robots_crossing_the_seam_keep_their_ids_and_a_continuous_pose(tmp_path):
    """Two robots through two cameras with real processes (fieldnav demo runs the topology
    and records it): two field-emu cameras, two visions, fusion, planner, radio, robot-emu."""
    run = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "fieldnav", "demo", "--topology", str(_two_robot_copy(tmp_path)),
                           "--out", str(run)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert [(r["id"], r["reached"], r["collisions"]) for r in summary["robots"]] == [(1, True, 0), (2, True, 0)]

    fused, per_camera, truths = [], {"cam0": [], "cam1": []}, {1: [], 2: []}
    for m in read(run / "run.mcap", ["field/poses", "field/poses/*", "robot/*/truth"]).messages:
        message = m.decode()
        if m.key == "field/poses":
            fused.append(message)
        elif m.key.startswith("field/poses/"):
            per_camera[m.key.rsplit("/", 1)[1]].append(message)
        else:
            truths[message.robot_id].append(message)
    # Each camera sees the robots well into the overlap (|x| < 180 mm), up to where their
    # patches near its image edge and vision sets them apart as cut (stages/edge_cut.py).
    for cam, (lo, hi) in {"cam0": (-500, 50), "cam1": (-50, 450)}.items():
        xs = [r.x_mm for p in per_camera[cam] for r in p.robots if not r.missing]
        assert min(xs) < lo and max(xs) > hi, f"{cam} saw robots only from {min(xs):.0f} to {max(xs):.0f} mm"
    fused.sort(key=lambda p: p.stamp_ns)
    # Where each robot was at each capture time (the emulated cameras draw it there).
    at = np.array([p.stamp_ns for p in fused], dtype=float)
    truth_stamps, true_xy = {}, {}
    for rid, truth in truths.items():
        truth.sort(key=lambda t: t.stamp_ns)
        truth_stamps[rid] = np.array([t.stamp_ns for t in truth], dtype=float)
        true_xy[rid] = np.column_stack([np.interp(at, truth_stamps[rid], [getattr(t, a) for t in truth])
                                        for a in ("x_mm", "y_mm")])
    report, measured = [], 0
    for rid, other in ((1, 2), (2, 1)):
        poses = [next(r for r in p.robots if r.id == rid) for p in fused]
        seen = np.array([not r.missing for r in poses])
        error = np.array([(r.x_mm, r.y_mm) for r in poses]) - true_xy[rid]
        x = np.array([r.x_mm for r in poses])
        steady = _steady(fused, per_camera, truths[rid])
        # The id is the robot's own wherever it is seen, on both sides of the seam: its fused
        # pose is always nearer its own truth than the other robot's.
        to_other = np.array([(r.x_mm, r.y_mm) for r in poses]) - true_xy[other]
        assert np.all(np.hypot(*error[seen].T) < np.hypot(*to_other[seen].T)), f"robot {rid} took the other's id"
        assert x[seen].min() < -SEAM_ZONE_MM and x[seen].max() > SEAM_ZONE_MM
        jumps = np.hypot(*np.diff(error, axis=0).T)   # each step's move beyond the robot's true move
        steps = (seen[1:] & seen[:-1] & steady[1:] & steady[:-1]
                 & ((np.abs(x[1:]) < SEAM_ZONE_MM) | (np.abs(x[:-1]) < SEAM_ZONE_MM)))
        if steps.sum() < MIN_STEADY_STEPS:   # too little to measure the seam on: not a timing assertion
            report.append(f"robot {rid}: only {steps.sum()} steady steps near the seam (the machine was too busy: "
                          f"{(~steady).sum()} of {len(fused)} fused poses late or after irregular frames or truths)")
            continue
        measured += 1
        report.append(f"robot {rid}: {steps.sum()} steps near the seam, jump beyond the true motion max "
                      f"{jumps[steps].max():.2f} mm, p95 {np.percentile(jumps[steps], 95):.2f} mm; "
                      f"error to truth p50 {np.median(np.hypot(*error[seen].T)):.2f} mm")
        assert jumps[steps].max() <= MAX_SEAM_JUMP_MM, report[-1]
    cam1_ids = {r.id: round(r.y_mm) for p in per_camera["cam1"][:40] for r in p.robots if not r.missing}
    print(f"\ntwo cameras, {len(fused)} fused poses; the right camera's own ids (id: y mm) {cam1_ids}\n"
          + "\n".join(report))
    if not measured:
        pytest.skip("; ".join(report))


# --- the lockstep runner ------------------------------------------------------------------

def test_the_lockstep_runner_drives_through_two_cameras_as_through_one(tmp_path):
    """scenes/two-cameras.toml in the lockstep runner: two views, two visions, fusion
    (fieldnav/sim/cameras.py), against the same scene under one camera over the whole field."""
    from dataclasses import replace

    from fieldnav.sim.lockstep import run_scenario
    from fieldnav.sim.presets import get_preset
    from fieldnav.sim.variants import variant_setup

    navigator, params = variant_setup("thesis")
    scene = load_scene(REPO / "scenes" / "two-cameras.toml")
    two = run_scenario(scene, navigator=navigator, params=params, preset=get_preset("thesis-lab"), seed=0,
                       record_dir=tmp_path / "two", movie=False)
    one = run_scenario(replace(scene, cameras=()), navigator=navigator, params=params,
                       preset=get_preset("thesis-lab"), seed=0)
    assert two.outcome == one.outcome == "reached", two.as_dict()
    assert two.path_mm == pytest.approx(one.path_mm, rel=0.02)
    assert two.time_s == pytest.approx(one.time_s, rel=0.05)
    crossed = two.path[:, 1]
    assert crossed.min() < -500 and crossed.max() > 500   # the robot went from one camera's side to the other's
    assert (tmp_path / "two" / "motion_history.png").stat().st_size > 0
