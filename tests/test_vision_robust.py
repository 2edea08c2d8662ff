"""Vision on images it did not draw itself (issue #15): one test per defect the issue
found, then the held-out generator's conditions with asserted bounds."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from fieldnav.core.geometry import image_centre_px
from fieldnav.core.scene import parse_scene
from fieldnav.runfolder.field_to_image import FieldToImage
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.vision.config import load_vision_config
from fieldnav.services.vision.field_mapping import Orthographic
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.services.vision.scale import RobustScale
from fieldnav.services.vision.tools.detect import detections_json
from fieldnav.services.vision.tools.heldout import FieldCanvas, heldout_frame
from fieldnav.services.vision.tools.heldout_accuracy import evaluate_condition

CONFIG = load_vision_config()
MARKER = CONFIG.marker
S = 3.0                      # mm per pixel of the test images
W, H = 640, 480
FLOOR = (150, 150, 150)


def to_px(x_mm: float, y_mm: float) -> tuple[float, float]:
    cu, cv = image_centre_px(W, H)
    return cu + x_mm / S, cv - y_mm / S


def disc(canvas: FieldCanvas, x_mm: float, y_mm: float, r_mm: float, bgr) -> None:
    canvas.disc(x_mm, y_mm, r_mm, bgr)


def robot(canvas: FieldCanvas, x: float, y: float, theta: float) -> None:
    d = MARKER.patch_offset_mm
    disc(canvas, x, y, MARKER.body_radius_mm, MARKER.body_bgr)
    disc(canvas, x - d * math.cos(theta), y - d * math.sin(theta), MARKER.patch_radius_mm, MARKER.rear_patch_bgr)
    disc(canvas, x + d * math.cos(theta), y + d * math.sin(theta), MARKER.patch_radius_mm, MARKER.front_patch_bgr)


def field(floor=FLOOR) -> FieldCanvas:
    """A supersampled drawing of the field (the held-out generator's, not the emulated camera's)."""
    return FieldCanvas(W, H, S, floor)


def photo(canvas: FieldCanvas) -> np.ndarray:
    return np.clip(canvas.image() + 0.5, 0, 255).astype(np.uint8)


def seen(canvas, mm_per_px=S):
    image = canvas if isinstance(canvas, np.ndarray) else photo(canvas)
    pipeline = VisionPipeline(CONFIG, robot_ids=[1, 2, 3])
    return pipeline.process(image, 0, 0, mm_per_px), pipeline


def test_the_field_origin_is_the_image_centre_in_vision_the_camera_and_drawing():
    assert image_centre_px(W, H) == (319.5, 239.5)
    assert Orthographic(W, H, S).point_to_field(319.5, 239.5) == (0.0, 0.0)
    assert FieldToImage(W, H, S).pixel(0.0, 0.0) == (319.5, 239.5)
    scene = parse_scene({"camera": {"width_px": W, "height_px": H, "mm_per_px": S},
                         "robot": {"id": 1, "x_mm": 0.0, "y_mm": 0.0}, "goal": {"x_mm": 300.0, "y_mm": 0.0}}, "t")
    assert Renderer(scene, MARKER).to_pixel(0.0, 0.0) == (319.5, 239.5)
    # A robot drawn at the origin by a drawing that knows nothing of vision is found there.
    image = field()
    robot(image, 0.0, 0.0, 0.3)
    poses, _ = seen(image)
    (r,) = [r for r in poses.robots if not r.missing]
    assert math.hypot(r.x_mm, r.y_mm) < 0.3


def test_a_robot_cut_by_the_image_edge_is_flagged_given_no_pose_and_no_scale():
    image = field()
    robot(image, 0.0, 0.0, 0.0)
    right_edge_mm = (W - 1) / 2 * S
    robot(image, right_edge_mm - 45.0, 100.0, 0.0)     # its front patch partly out of the view
    poses, pipeline = seen(image)
    found = [r for r in poses.robots if not r.missing]
    assert len(found) == 1 and math.hypot(found[0].x_mm, found[0].y_mm) < 0.5
    assert len(pipeline.report.edge_cut_px) == 1 and pipeline.report.edge_cut_px[0][0] > W - 30
    # Without a scale, only the whole robots measure it (three: the fewest that give one).
    robot(image, -400.0, 250.0, 1.0)
    robot(image, -400.0, -250.0, -2.0)
    poses, pipeline = seen(image, mm_per_px=0.0)
    assert pipeline.report.scale_source == "patches" and pipeline.report.scale.samples == 3
    assert poses.mm_per_px == pytest.approx(S, rel=0.01)


@pytest.mark.parametrize("du,dv,radius", [(5, -4, 3), (-3, 5, 4)])
def test_a_highlight_on_a_patch_moves_neither_centre_nor_heading(du, dv, radius):
    canvas = field()
    robot(canvas, 0.0, 0.0, 0.0)
    image = photo(canvas)
    front_u, front_v = to_px(MARKER.patch_offset_mm, 0.0)
    # A saturated spot on the front patch's rim (px off its centre): measured as the patch
    # with a bite out of it, the heading was 1.3° and 1.9° off, the centre 1.2 and 1.9 mm.
    cv2.circle(image, (int(front_u + du), int(front_v + dv)), radius, (255, 255, 255), -1)
    poses, _ = seen(image)
    (r,) = [r for r in poses.robots if not r.missing]
    assert abs(math.degrees(r.theta_rad)) < 0.5
    assert math.hypot(r.x_mm, r.y_mm) < 0.5


@pytest.mark.parametrize("seed,frame,x_mm,y_mm", [
    (75, 0, 640.0, 438.0),      # the rear patch washed out (4.4 mm/px)
    (241, 1, 1140.0, 399.0),    # the front patch left as a broken ring round the spot, in the dim corner
])
def test_a_robot_whose_patch_a_spot_washed_out_is_found(seed, frame, x_mm, y_mm):
    # Two of the seven robots that 1000 frames of every effect at once missed
    # (python -m fieldnav.services.vision.tools.heldout_sweep --list).
    drawn = heldout_frame("all at once", seed, MARKER, frame=frame)
    (truth,) = [t for t in drawn.robots if math.hypot(t.x_mm - x_mm, t.y_mm - y_mm) < 2.0]
    poses = VisionPipeline(CONFIG, robot_ids=list(range(1, 12))).process(drawn.image, 0, 0, drawn.mm_per_px)
    near = [r for r in poses.robots if not r.missing and math.hypot(r.x_mm - truth.x_mm, r.y_mm - truth.y_mm) < 60.0]
    assert len(near) == 1
    assert math.hypot(near[0].x_mm - truth.x_mm, near[0].y_mm - truth.y_mm) < 3.0
    assert math.degrees(abs(math.remainder(near[0].theta_rad - truth.theta_rad, math.tau))) < 3.0


@pytest.mark.parametrize("seed,frame,x_mm,y_mm", [(26, 1, 671.0, 95.0), (95, 2, 1423.0, -80.0)])
def test_a_robot_whose_front_patch_is_out_of_view_is_not_rescued_from_the_floor(seed, frame, x_mm, y_mm):
    # Its rear patch whole, its front one past the image edge, a few blurred blue
    # pixels at the border, and a purplish floor whose noisy hue comes near the blue
    # class's: the floor is no washed-out patch (three phantoms of the first rescue).
    drawn = heldout_frame("all at once", seed, MARKER, frame=frame)
    (truth,) = [t for t in drawn.robots if math.hypot(t.x_mm - x_mm, t.y_mm - y_mm) < 2.0]
    poses = VisionPipeline(CONFIG, robot_ids=list(range(1, 12))).process(drawn.image, 0, 0, drawn.mm_per_px)
    assert not [r for r in poses.robots
                if not r.missing and math.hypot(r.x_mm - truth.x_mm, r.y_mm - truth.y_mm) < 150.0]


def test_a_white_spot_on_the_body_is_no_washed_out_patch():
    # A rear patch alone on a body (its front patch painted over) and a spot where the
    # front patch would be: white on dark grey has no blue in it, so no robot.
    canvas = FieldCanvas(W, H, 4.4, FLOOR)
    x, y, theta, d = 100.0, -50.0, 0.7, MARKER.patch_offset_mm
    canvas.disc(x, y, MARKER.body_radius_mm, MARKER.body_bgr)
    canvas.disc(x - d * math.cos(theta), y - d * math.sin(theta), MARKER.patch_radius_mm, MARKER.rear_patch_bgr)
    canvas.disc(x + d * math.cos(theta), y + d * math.sin(theta), 5.0, (255, 255, 255))
    image = canvas.image()
    cu, cv = (W - 1) / 2 + (x + d * math.cos(theta)) / 4.4, (H - 1) / 2 - (y + d * math.sin(theta)) / 4.4
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float32)
    image += (300.0 * np.exp(-((uu - cu) ** 2 + (vv - cv) ** 2) / (2 * 3.0 ** 2)))[:, :, None]
    poses = VisionPipeline(CONFIG, robot_ids=[1]).process(np.clip(image + 0.5, 0, 255).astype(np.uint8), 0, 0, 4.4)
    assert all(r.missing for r in poses.robots)


def test_a_highlight_across_a_thin_obstacle_leaves_it_one_obstacle():
    canvas = field()
    canvas.polygon(np.array([[-60.0, -15.0], [60.0, -15.0], [60.0, 15.0], [-60.0, 15.0]]) + (200.0, 100.0),
                   MARKER.obstacle_bgr)
    image = photo(canvas)
    u, v = to_px(200.0, 100.0)
    cv2.rectangle(image, (int(u) - 1, int(v) - 8), (int(u) + 1, int(v) + 8), (255, 255, 255), -1)   # cuts it in two
    poses, _ = seen(image)
    (o,) = poses.obstacles
    assert math.hypot(o.x_mm - 200.0, o.y_mm - 100.0) < 1.0


@pytest.mark.parametrize("seed,frame", [(7, 0), (95, 3)])
def test_a_spot_cutting_a_thin_rectangle_wider_than_a_few_pixels_leaves_it_one_obstacle(seed, frame):
    # All effects at once at 4.4 mm/px: a blurred specular spot across a 9 px wide
    # rectangle, in the dim half of the light, cut it into two (1 missed, 2 phantoms).
    drawn = heldout_frame("all at once", seed, MARKER, frame=frame)
    poses = VisionPipeline(CONFIG, robot_ids=list(range(1, 12))).process(drawn.image, 0, 0, drawn.mm_per_px)
    assert len(poses.obstacles) == len(drawn.obstacles)
    for x, y, r in drawn.obstacles:
        assert min(math.hypot(o.x_mm - x, o.y_mm - y) for o in poses.obstacles) <= max(15.0, r / 4)


def blurred_on_beige(canvas: FieldCanvas) -> np.ndarray:
    kernel = np.zeros((9, 9), np.float32)
    kernel[4, :] = 1.0 / 9.0                            # 9 px of motion blur across the gap
    return np.clip(cv2.filter2D(canvas.image(), -1, kernel) + 0.5, 0, 255).astype(np.uint8)


def test_separate_obstacles_stay_separate_across_a_blurred_gap_a_spot_and_a_white_line():
    beige = (150, 185, 205)
    canvas = field(floor=beige)
    left = np.array([[-60.0, -15.0], [0.0, -15.0], [0.0, 15.0], [-60.0, 15.0]])
    canvas.polygon(left + (150.0, 100.0), MARKER.obstacle_bgr)
    canvas.polygon(left + (228.0, 100.0), MARKER.obstacle_bgr)        # 18 mm (6 px) apart, blurred to 4
    image = blurred_on_beige(canvas)
    for x_mm in (120.0, 198.0):                                       # a spot on each
        u, v = to_px(x_mm, 100.0)
        cv2.circle(image, (int(u), int(v)), 2, (255, 255, 255), -1)
    poses, _ = seen(image)
    assert len(poses.obstacles) == 2
    # A white line on the field (tape) touching both: light-coloured, but running past them.
    canvas = field()
    canvas.polygon(left + (150.0, 100.0), MARKER.obstacle_bgr)
    canvas.polygon(left + (240.0, 100.0), MARKER.obstacle_bgr)
    canvas.polygon(np.array([[150.0, -200.0], [180.0, -200.0], [180.0, 300.0], [150.0, 300.0]]), (245, 245, 245))
    poses, _ = seen(canvas)
    assert len(poses.obstacles) == 2


def test_a_blob_the_size_of_the_field_is_neither_goal_nor_obstacle():
    # A red (obstacle-coloured) floor: too saturated for a floor model, so the red class
    # covers the image — one blob the size of the field.
    image = field(floor=MARKER.obstacle_bgr)
    robot(image, 0.0, 0.0, 0.0)
    poses, _ = seen(image)
    assert poses.obstacles == [] and poses.goal is None
    # And an orange one is no goal.
    image = field(floor=MARKER.goal_bgr)
    robot(image, 0.0, 0.0, 0.0)
    poses, _ = seen(image)
    assert poses.goal is None and poses.obstacles == []


def test_a_warm_lit_beige_floor_does_not_leak_into_the_goal_class():
    image = field(floor=(117, 176, 230))            # beige under warm light: orange-ish, saturation ~125
    robot(image, -300.0, 0.0, 0.0)
    disc(image, 400.0, 200.0, 45.0, MARKER.goal_bgr)
    disc(image, 100.0, -250.0, 80.0, MARKER.obstacle_bgr)
    poses, _ = seen(image)
    assert poses.goal is not None and math.hypot(poses.goal.x_mm - 400.0, poses.goal.y_mm - 200.0) < 1.0
    (o,) = poses.obstacles
    assert math.hypot(o.x_mm - 100.0, o.y_mm + 250.0) < 1.0


def test_without_a_scale_there_are_no_millimetres():
    image = field()
    disc(image, 200.0, 100.0, 45.0, MARKER.goal_bgr)
    disc(image, -200.0, -100.0, 80.0, MARKER.obstacle_bgr)
    poses, pipeline = seen(image, mm_per_px=0.0)
    assert not poses.valid and poses.mm_per_px == 0.0
    assert poses.goal is None and poses.obstacles == [] and all(r.missing for r in poses.robots)
    report = detections_json(poses, report=pipeline.report)
    assert report["scale_known"] is False and report["robots"] == [] and report["goal"] is None
    assert report["scale_source"] == "none"
    (goal_px,) = report["pixels"]["goal"]
    assert goal_px == pytest.approx(to_px(200.0, 100.0), abs=0.2)


def test_the_robust_scale_rejects_outliers_and_reports_its_uncertainty():
    scale = RobustScale(frames=10)
    assert scale.estimate() is None
    rng = np.random.default_rng(1)
    spacings = list(80.0 / (3.0 + rng.normal(0, 0.01, 40)))
    scale.add(spacings + [80.0 / 3.78, 80.0 / 2.2], 80.0)      # two bad pairs
    e = scale.estimate()
    assert e.rejected >= 2 and e.samples + e.rejected == 42   # both bad pairs (and a normal tail, maybe)
    assert e.mm_per_px == pytest.approx(3.0, abs=0.01) and 0 < e.sigma_mm_per_px < 0.005


def test_one_pair_gives_no_scale_until_others_agree_and_outvote_a_bitten_one():
    scale = RobustScale(frames=10)
    spacing_mm, true = 80.0, 4.4
    reach_px = 400.0                                    # a 640×480 view's corner
    scale.add([spacing_mm / true * 1.087], spacing_mm)   # one pair, a highlight made it 8.7 % long
    assert scale.estimate() is not None and scale.settled(reach_px) is None
    scale.add([spacing_mm / true * 0.998], spacing_mm)   # a second one disagreeing: which is right?
    assert scale.settled(reach_px) is None
    scale.add([spacing_mm / true * s for s in (1.002, 0.999, 1.001)], spacing_mm)
    e = scale.settled(reach_px)
    assert e is not None and e.rejected == 1 and e.mm_per_px == pytest.approx(true, rel=0.003)
    assert e.sigma_mm_per_px * reach_px <= 12.0


def test_three_pairs_agreeing_to_a_hundredth_of_a_pixel_do_not_make_the_scale_surer_than_the_pixel_grid():
    scale = RobustScale(frames=10)
    scale.add([20.0, 20.0, 20.0], 80.0)
    e = scale.estimate()
    assert e.mm_per_px == 4.0 and e.sigma_mm_per_px == pytest.approx(0.05 * 4.0 * 4.0 / 80.0 / math.sqrt(3))


def test_a_clip_whose_first_pair_a_highlight_bit_gives_no_millimetres_then_the_right_ones():
    # Seed 8 of every effect at once: the first frame's only whole pair is 8.7 % long
    # (a spot on a patch in the dim corner); given as the scale, it put the frame's
    # robot, goal and obstacles beyond their match radii, and the next frame 2 % off.
    first = heldout_frame("all at once", 8, MARKER, frame=0)
    pipeline = VisionPipeline(CONFIG, robot_ids=list(range(1, 12)))
    poses = pipeline.process(first.image, 0, 0, 0.0)
    assert not poses.valid and poses.mm_per_px == 0.0 and poses.goal is None and poses.obstacles == []
    assert pipeline.report.scale_source == "none" and len(pipeline.report.robots_px) == 1
    row = evaluate_condition("all at once", CONFIG, seeds=1, scale_given=False, first_seed=8)
    assert row.frames_without_scale >= 1 and row.robots > 0
    assert (row.robots_missed, row.phantom_robots, row.goals_missed, row.phantom_goals) == (0, 0, 0, 0)
    assert (row.obstacles_missed, row.phantom_obstacles) == (0, 0)
    assert row.max_position_mm <= 12.0


@pytest.mark.parametrize("condition,scale_given,p95_mm,p95_deg", [
    ("plain", True, 3.0, 2.0),
    ("warm cast, pinkish floor", True, 3.0, 2.0),
    ("specular spots", True, 3.0, 2.0),
    ("robots at the edge", True, 3.0, 2.0),
    ("JPEG q40", False, 6.0, 2.0),
    ("all at once", True, 5.0, 3.0),
    ("all at once", False, 10.0, 3.0),
])
def test_held_out_frames_are_found_within_bounds(condition, scale_given, p95_mm, p95_deg):
    row = evaluate_condition(condition, CONFIG, seeds=3, scale_given=scale_given)
    assert row.robots > 0 and row.robots_missed == 0 and row.phantom_robots == 0
    assert row.goals_missed == 0 and row.phantom_goals == 0
    assert row.p95_position_mm <= p95_mm and row.p95_heading_deg <= p95_deg
    # From the patches, the first frames of a clip may have no scale yet (scale.py); a single effect's never.
    assert row.frames_without_scale <= (row.frames // 4 if condition == "all at once" else 0)
    if scale_given:
        assert row.obstacles_missed == 0 and row.phantom_obstacles == 0


def test_a_subscriber_sees_where_the_scale_came_from_and_how_sure_it_is(free_port):
    """Over real Zenoh: frames without a scale (an uncalibrated camera) give poses whose
    mm_per_px is measured from the patches, with its standard error; a given scale is
    published as given, with no error."""
    import subprocess
    import sys
    import time

    from fieldnav.core.bus import Bus, BusOptions, Latest
    from fieldnav.core.messages import CameraFrame, FieldPoses
    from fieldnav.services.vision.tools.heldout import heldout_frame

    drawn = [heldout_frame("2-4.5 mm/px", 1, MARKER, frame=k) for k in range(4)]   # one camera, 4 frames
    true_scale = drawn[0].mm_per_px
    endpoint = f"tcp/127.0.0.1:{free_port()}"

    def published(extra_args: list[str]) -> FieldPoses | None:
        poses: Latest[FieldPoses] = Latest()
        with Bus("test", BusOptions(listen=[endpoint], mode="router")) as bus:
            bus.subscribe(bus.keys.poses(), poses.put)
            frames = bus.publisher(bus.keys.frame("cam0"))
            proc = subprocess.Popen([sys.executable, "-m", "fieldnav", "vision", "--connect", endpoint, "--cam", "cam0",
                                     "--robots", "1,2,3,4", *extra_args], stderr=subprocess.PIPE, text=True)
            latest = None
            try:
                deadline = time.monotonic() + 30
                n = 0
                while time.monotonic() < deadline:
                    image = drawn[n % len(drawn)].image
                    n += 1
                    frames.put(CameraFrame(seq=frames.next_seq(), stamp_ns=time.time_ns(), cam="cam0",
                                           width=image.shape[1], height=image.shape[0], data=image.tobytes(),
                                           mm_per_px=0.0))
                    time.sleep(0.05)
                    latest = poses.snapshot().get(bus.keys.poses())
                    if latest is not None and latest.seq >= 8:
                        break
            finally:
                proc.terminate()
                _, err = proc.communicate(timeout=10)
            assert proc.returncode == 0, err[-2000:]
        return latest

    measured = published([])
    assert measured is not None, "no poses from vision"
    assert measured.valid and measured.scale_source == "patches"
    assert measured.mm_per_px == pytest.approx(true_scale, rel=0.01)
    # Several frames of four robots: a real spread, well under a per cent of the scale.
    assert 0.0 < measured.mm_per_px_sigma < 0.005 * true_scale
    given = published(["--scale-mm-per-px", f"{true_scale:.6f}"])
    assert given is not None and given.valid and given.scale_source == "given"
    assert given.mm_per_px == pytest.approx(true_scale, rel=1e-6) and given.mm_per_px_sigma == 0.0


def test_the_inline_vision_path_fills_the_scale_s_source_and_uncertainty():
    from fieldnav.services.vision.frame_detector import FrameDetector
    from fieldnav.services.vision.tools.heldout import heldout_frame

    detector = FrameDetector(VisionPipeline(CONFIG, robot_ids=[1, 2, 3, 4]), clock_ns=lambda: 0, perf_ns=lambda: 0)
    frames = [heldout_frame("plain", 2, MARKER, frame=k) for k in range(3)]
    for k, frame in enumerate(frames):
        poses = detector.detect(frame.image, stamp_ns=k, seq=k, cam="cam0", mm_per_px=0.0, received_ns=k)
    assert poses.scale_source == "patches" and poses.mm_per_px == pytest.approx(3.0, rel=0.005)
    assert 0.0 < poses.mm_per_px_sigma < 0.01
    poses = detector.detect(frames[0].image, stamp_ns=9, seq=9, cam="cam0", mm_per_px=3.0, received_ns=9)
    assert (poses.scale_source, poses.mm_per_px, poses.mm_per_px_sigma) == ("given", 3.0, 0.0)
    empty = np.full_like(frames[0].image, 150)
    poses = FrameDetector(VisionPipeline(CONFIG), clock_ns=lambda: 0, perf_ns=lambda: 0).detect(
        empty, stamp_ns=0, seq=0, cam="cam0", mm_per_px=0.0, received_ns=0)
    assert (poses.valid, poses.scale_source, poses.mm_per_px_sigma) == (False, "none", 0.0)


def test_a_red_speck_is_no_obstacle_in_the_frame_that_first_gives_the_scale():
    # Checked before any scale was known, a speck has no size in mm; the frame's own
    # pairs (three: the fewest that give a scale) then give it, and the speck must be
    # checked again (12 mm < 15 mm).
    image = field()
    for x, y, theta in ((-200.0, 0.0, 0.4), (-450.0, 300.0, 2.0), (-400.0, -300.0, -1.0)):
        robot(image, x, y, theta)
    disc(image, 250.0, 150.0, 12.0, MARKER.obstacle_bgr)
    disc(image, 250.0, -200.0, 80.0, MARKER.obstacle_bgr)
    poses, pipeline = seen(image, mm_per_px=0.0)
    assert pipeline.report.scale_source == "patches" and poses.valid
    (o,) = poses.obstacles
    assert math.hypot(o.x_mm - 250.0, o.y_mm + 200.0) < 2.0


def test_the_held_out_sweep_prints_its_row_and_progress_and_names_a_bad_config(tmp_path, capsys):
    from fieldnav.services.vision.tools.heldout_sweep import main as sweep
    assert sweep(["--seeds", "2", "--frames", "1"]) == 0
    out, err = capsys.readouterr()
    assert "| all at once | given | 2 |" in out
    assert "heldout_sweep: 2/2 seeds" in err
    bad = tmp_path / "vision.toml"
    bad.write_text("[threshold.goal]\nhue_min = 'red'\n")
    assert sweep(["--config", str(bad)]) == 2
    out, err = capsys.readouterr()
    assert err.startswith("heldout_sweep: ") and str(bad) in err and len(err.strip().splitlines()) == 1


def test_the_bridge_test_is_answered_from_memory_only_for_the_same_pieces_and_pixels(monkeypatch):
    """A frame seen again (the emulated camera's noise bank repeats a static scene)
    takes the bridge test's answers from memory, and they are the ones computed: the
    split obstacle joined (its whole test remembered), the separate ones left apart
    (their window remembered as answered "no" by its levels); one pixel changed in a
    window, that pair is tested again."""
    from fieldnav.services.vision.stages import highlights
    computed = []
    test = highlights._bridging_highlight
    monkeypatch.setattr(highlights, "_bridging_highlight", lambda *a: computed.append(a[1].rect) or test(*a))
    split = heldout_frame("all at once", 7, MARKER, frame=0)
    pipeline = VisionPipeline(CONFIG, robot_ids=list(range(1, 12)))
    first = pipeline.process(split.image, 0, 0, split.mm_per_px)
    tested = len(computed)
    assert tested > 0 and len(first.obstacles) == len(split.obstacles)
    again = pipeline.process(split.image.copy(), 100_000_000, 1, split.mm_per_px)
    assert len(computed) == tested                     # from memory
    assert again.obstacles == first.obstacles
    changed = split.image.copy()
    changed[computed[-1][1], computed[-1][0]] ^= 1     # one pixel of the last pair's first piece
    pipeline.process(changed, 200_000_000, 2, split.mm_per_px)
    assert len(computed) > tested                      # tested again

    canvas = field(floor=(150, 185, 205))
    left = np.array([[-60.0, -15.0], [0.0, -15.0], [0.0, 15.0], [-60.0, 15.0]])
    canvas.polygon(left + (150.0, 100.0), MARKER.obstacle_bgr)
    canvas.polygon(left + (228.0, 100.0), MARKER.obstacle_bgr)
    apart = blurred_on_beige(canvas)
    tested = len(computed)
    pipeline = VisionPipeline(CONFIG, robot_ids=list(range(1, 12)))
    first = pipeline.process(apart, 0, 0, S)
    answered_no = pipeline._bridges.answered_no    # (made anew with the classifier, once the floor is known)
    assert len(first.obstacles) == 2 and answered_no.count == 1   # the pair's window, answered by its levels
    again = pipeline.process(apart.copy(), 100_000_000, 1, S)
    assert again.obstacles == first.obstacles
    assert answered_no.count == 1 and answered_no.used[0] == answered_no.tick   # found again
    u0, v0, u1, v1 = answered_no.rects[0].tolist()
    changed = apart.copy()
    changed[v0, u0] ^= 1
    assert pipeline.process(changed, 200_000_000, 2, S).obstacles == first.obstacles
    # Tested again from the kept window's levels, and in its place: the same view, newer.
    assert answered_no.count == 1 and np.array_equal(answered_no._copies[0], changed[v0:v1, u0:u1])
    assert len(computed) == tested                     # no whole test for a pair answered "no" by its levels


def _pairs_numpy_leaves(image, blobs, classifier, name):
    """The pairs the bridge test asks about, by the Python definition: outlined, near,
    and not answered "no" by _bridging_highlight's early levels."""
    from fieldnav.services.vision.stages import highlights as hl
    pairs = []
    for i, a in enumerate(blobs):
        for j in range(i + 1, len(blobs)):
            b = blobs[j]
            near = max(a.rect[0] - b.rect[2], b.rect[0] - a.rect[2], a.rect[1] - b.rect[3], b.rect[1] - a.rect[3])
            if near > hl.SPLIT_GAP_PX or a.contour is None or b.contour is None:
                continue
            u0, v0, u1, v1 = hl.bridge_window(image, a, b)
            top, median = hl._classless_top_and_class_median(classifier, np.ascontiguousarray(image[v0:v1, u0:u1]),
                                                             name)
            if top < 0 or top < min(median + hl.HIGHLIGHT_CORE_ABOVE, 255):
                continue
            pairs.append((i, j))
    return pairs


@pytest.mark.parametrize("seed", range(4))
def test_the_pairs_the_bridge_test_asks_about_are_those_its_early_levels_leave(seed):
    """window_components.c's bridge_pairs, which finds the near pairs and answers their
    early "no" for a whole frame in one pass, and takes a window remembered as "no" as
    "no" at once, leaves the pairs that the Python definition leaves: on frames of
    random pieces over a grey floor with bright washed-out spots, seen again, and seen
    with pixels changed."""
    from fieldnav.services.vision.colour_classes import ColourClassifier
    from fieldnav.services.vision.stages.blobs import Blob
    from fieldnav.services.vision.stages.highlights import WindowsAnsweredNo, pairs_to_test
    classifier = ColourClassifier(CONFIG.colour_classes(), (200, 200, 200))
    rng = np.random.default_rng(seed)
    height, width = 120, 160
    image = np.clip(200 + rng.normal(0, 3, (height, width, 3)), 0, 255).astype(np.uint8)
    blobs = []
    for _ in range(12):
        u0, v0 = int(rng.integers(-5, width - 10)), int(rng.integers(-5, height - 10))
        u1, v1 = u0 + int(rng.integers(4, 30)), v0 + int(rng.integers(4, 30))
        u0, v0, u1, v1 = max(0, u0), max(0, v0), min(width, u1), min(height, v1)
        image[v0:v1, u0:u1] = np.clip(np.array(MARKER.obstacle_bgr) + rng.integers(-60, 61, 3), 0, 255)
        outline = None if rng.random() < 0.15 else np.array([[u0, v0], [u1 - 1, v1 - 1]], np.int32)
        blobs.append(Blob((u1 - u0) * (v1 - v0), (u0 + u1) / 2, (v0 + v1) / 2, (u0, v0, u1, v1), 1, outline))
    for _ in range(int(rng.integers(0, 6))):   # washed-out spots, brighter than the floor
        u, v = int(rng.integers(0, width - 4)), int(rng.integers(0, height - 4))
        image[v:v + 3, u:u + 3] = int(rng.integers(210, 256))
    answered_no = WindowsAnsweredNo()
    frames = [image, image.copy()]
    for _ in range(3):
        changed = image.copy()
        v, u = int(rng.integers(0, height)), int(rng.integers(0, width))
        changed[v, u] = 255 - changed[v, u]
        frames += [changed, image]
    for _ in range(3):   # a bright thing moving across: kept windows' levels with its rows looked at again
        moved = frames[-1].copy()
        v, u = int(rng.integers(0, height - 8)), int(rng.integers(0, width - 8))
        moved[v:v + 8, u:u + 8] = int(rng.integers(150, 256))
        frames += [moved]
    for frame in frames:
        expected = _pairs_numpy_leaves(frame, blobs, classifier, "obstacle")
        assert pairs_to_test(frame, blobs, classifier, "obstacle") == expected
        assert pairs_to_test(frame, blobs, classifier, "obstacle", answered_no) == expected
    assert 0 < answered_no.count <= len(blobs) * (len(blobs) - 1) // 2
    assert (answered_no.used[:answered_no.count] == answered_no.tick).any()   # the last frame's found again


def _numpy_levels(classifier, window, name):
    """A window's levels as numpy gives them: its class's pixels counted by value
    (the brightest channel), and per row the brightest classless pixel's value (-1: none)."""
    bits, value = classifier.classify(window), window.max(axis=2)
    histogram = np.bincount(value[(bits & classifier.bit[name]) > 0], minlength=256)
    row_tops = [int(row[b == 0].max()) if (b == 0).any() else -1 for row, b in zip(value, bits)]
    return histogram.tolist(), int(histogram.sum()), row_tops


def test_a_window_answered_no_keeps_its_levels_and_one_that_moved_inside_gets_them_from_it():
    """bridge_pairs keeps each window answered "no" with its levels; a window at the same
    place with something moved inside has its levels from the kept window's, its changed
    rows looked at again: every kept window's levels are numpy's, found either way."""
    from fieldnav.services.vision.colour_classes import ColourClassifier
    from fieldnav.services.vision.stages.blobs import Blob
    from fieldnav.services.vision.stages.highlights import WindowsAnsweredNo, pairs_to_test
    classifier = ColourClassifier(CONFIG.colour_classes(), (110, 110, 110))
    rng = np.random.default_rng(3)
    height, width = 120, 160
    image = np.clip(110 + rng.normal(0, 3, (height, width, 3)), 0, 255).astype(np.uint8)   # a dark floor: "no"
    blobs = []
    for u0, v0 in ((20, 20), (52, 24), (90, 60), (118, 66)):   # two near pairs
        image[v0:v0 + 26, u0:u0 + 24] = np.clip(np.array(MARKER.obstacle_bgr) + rng.integers(-10, 11, (26, 24, 3)),
                                                0, 255)
        blobs.append(Blob(26 * 24, u0 + 12, v0 + 13, (u0, v0, u0 + 24, v0 + 26), 1,
                          np.array([[u0, v0], [u0 + 23, v0 + 25]], np.int32)))
    answered_no = WindowsAnsweredNo()
    frame = image
    for step in range(6):
        assert pairs_to_test(frame, blobs, classifier, "obstacle", answered_no) == []
        for e in range(answered_no.count):
            u0, v0, u1, v1 = answered_no.rects[e].tolist()
            levels = answered_no.levels[e]
            kept = (list(levels.histogram), levels.count, [levels.row_tops[v] for v in range(v1 - v0)])
            assert kept == _numpy_levels(classifier, frame[v0:v1, u0:u1] if answered_no.used[e] == answered_no.tick
                                         else answered_no._copies[e], "obstacle")
        frame = image.copy()   # obstacle red and darker grey moving through both windows' rows
        frame[30 + 5 * step:36 + 5 * step, 30:140] = (MARKER.obstacle_bgr, (90, 90, 90))[step % 2]
    assert answered_no.count == 2   # each frame's window in the place of the one it got its levels from


@pytest.mark.parametrize("seed", range(6))
def test_the_bridge_tests_early_levels_are_those_numpy_gives(seed):
    """The bridge test's early "no" reads two levels from one C pass that also classes
    the pixels (window_components.c's level_stats): the brightest classless pixel and the class's median
    value, equal to numpy's max and np.median over the classifier's classes, on windows
    of every shape, with no classless pixel, or no pixel of the class."""
    from fieldnav.services.vision.colour_classes import ColourClassifier
    from fieldnav.services.vision.stages.highlights import _classless_top_and_class_median
    classifier = ColourClassifier(CONFIG.colour_classes())
    rng = np.random.default_rng(seed)
    marker = CONFIG.marker
    palette = np.array([marker.obstacle_bgr, marker.goal_bgr, (200, 200, 200), (250, 250, 250), (30, 30, 30)], np.int16)
    for _ in range(40):
        height, width = int(rng.integers(1, 60)), int(rng.integers(1, 60))
        weights = rng.dirichlet(np.ones(len(palette)) * rng.choice([0.2, 1.0, 5.0]))
        base = palette[rng.choice(len(palette), (height, width), p=weights)]
        noise = int(rng.choice([3, 40]))   # little: runs of grey pixels, taken five at a time
        window = np.clip(base + rng.integers(-noise, noise + 1, base.shape), 0, 255).astype(np.uint8)
        name = str(rng.choice(["obstacle", "goal"]))
        bits = classifier.classify(window)
        value = window.max(axis=2)
        top, median = _classless_top_and_class_median(classifier, window, name)
        classless = value[bits == 0]
        assert top == (int(classless.max()) if classless.size else -1)
        ours = value[(bits & classifier.bit[name]) > 0]
        if ours.size:
            assert median == float(np.median(ours))
        else:
            assert math.isnan(median)
    solid = np.full((7, 9, 3), marker.obstacle_bgr, np.uint8)   # every pixel of the class: none classless
    assert classifier.classify(solid).all()
    assert _classless_top_and_class_median(classifier, solid, "obstacle") == (-1, float(max(marker.obstacle_bgr)))
