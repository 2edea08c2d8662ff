"""Calibration: homography from points on a perspective-warped frame, lens distortion
from chessboards, colour thresholds learned from samples, and a running vision
service that reloads its changed configuration file."""
from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from fieldnav.core.bus import Bus, BusOptions, Latest
from fieldnav.core.messages import CameraFrame, FieldPoses
from fieldnav.core.scene import parse_scene
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.vision.tools import calibrate
from fieldnav.services.vision.config import MarkerConfig, load_vision_config
from fieldnav.services.vision.field_mapping import mapping_for
from fieldnav.services.vision.pipeline import VisionPipeline


CONFIG = load_vision_config()
MM_PER_PX = 3.0
ROBOT = (-350.0, -250.0, 0.7)
GOAL = (600.0, 420.0)
# Where the orthographic image's corners land in the tilted camera's image.
TILTED_CORNERS = np.float32([[40, 20], [610, 50], [630, 470], [10, 440]])


def scene(**camera):
    return parse_scene({
        "camera": {"mm_per_px": MM_PER_PX, "noise_sigma": 2.0, **camera},
        "robot": {"id": 1, "x_mm": ROBOT[0], "y_mm": ROBOT[1]},
        "goal": {"x_mm": GOAL[0], "y_mm": GOAL[1]},
        "obstacles": [{"shape": "circle", "center_mm": [0.0, 100.0], "radius_mm": 90.0},
                      {"shape": "rect", "center_mm": [450.0, -350.0], "size_mm": [200.0, 60.0], "angle_deg": 30.0}],
    }, "t")


def ortho_px(x, y):
    return 320 + x / MM_PER_PX, 240 - y / MM_PER_PX


def tilt():
    return cv2.getPerspectiveTransform(np.float32([[0, 0], [639, 0], [639, 479], [0, 479]]), TILTED_CORNERS)


def tilted_px(p, x, y):
    (u, v), = cv2.perspectiveTransform(np.float64([[ortho_px(x, y)]]), p)[0:1, 0]
    return float(u), float(v)


KNOWN_MARKS_MM = [(-900.0, -660.0), (900.0, -660.0), (900.0, 660.0), (-900.0, 660.0), (0.0, 0.0), (300.0, -300.0)]


def calibrate_geometry(tmp_path, image, to_image) -> Path:
    path = tmp_path / "frame.png"
    cv2.imwrite(str(path), image)
    out = tmp_path / "vision.toml"
    points = [f"{u:.3f},{v:.3f},{x:g},{y:g}" for x, y in KNOWN_MARKS_MM for u, v in [to_image(x, y)]]
    argv = ["--image", str(path), "--out", str(out)] + [a for p in points for a in ("--point", p)]
    assert calibrate.main(argv) == 0
    return out


def test_homography_round_trip_on_a_perspective_warped_frame(tmp_path):
    p = tilt()
    ortho = Renderer(scene(), CONFIG.marker, seed=1).render([ROBOT], 0.0)
    warped = cv2.warpPerspective(ortho, p, (640, 480), flags=cv2.INTER_LINEAR, borderValue=(200, 200, 200))
    out = calibrate_geometry(tmp_path, warped, lambda x, y: tilted_px(p, x, y))
    config = load_vision_config(out)
    assert config.geometry.homography is not None
    mapping = mapping_for(config.geometry, 640, 480, None)
    rng = np.random.default_rng(0)
    for x, y in rng.uniform([-900, -650], [900, 650], size=(20, 2)):
        (fx, fy), = mapping.to_field(np.array([tilted_px(p, x, y)]))
        assert math.hypot(fx - x, fy - y) < 0.05
        (u, v), = mapping.to_image(np.array([[x, y]]))
        assert math.hypot(u - tilted_px(p, x, y)[0], v - tilted_px(p, x, y)[1]) < 1e-3

    poses = VisionPipeline(config).process(warped, 0, 0)   # no scale given: the calibration is the scale
    (robot,) = poses.robots
    assert not robot.missing and poses.valid
    assert math.hypot(robot.x_mm - ROBOT[0], robot.y_mm - ROBOT[1]) < 3.0
    assert abs(math.degrees(robot.theta_rad - ROBOT[2])) < 1.0
    assert math.hypot(poses.goal.x_mm - GOAL[0], poses.goal.y_mm - GOAL[1]) < 3.0
    circle = min(poses.obstacles, key=lambda o: math.hypot(o.x_mm, o.y_mm - 100))
    assert math.hypot(circle.x_mm, circle.y_mm - 100) < 3.0 and circle.radius_mm == pytest.approx(90, rel=0.05)
    # The uncalibrated orthographic default gets the same frame wrong by centimetres.
    naive = VisionPipeline(CONFIG).process(warped, 0, 0, MM_PER_PX).robots[0]
    assert math.hypot(naive.x_mm - ROBOT[0], naive.y_mm - ROBOT[1]) > 30.0
    assert (tmp_path / "vision_overlay.png").stat().st_size > 0


def _chessboard(square_px=40, cols=10, rows=7):
    img = np.full(((rows + 2) * square_px, (cols + 2) * square_px), 255, np.uint8)
    for r in range(rows):
        for c in range(cols):
            if (r + c) % 2 == 0:
                img[(r + 1) * square_px:(r + 2) * square_px, (c + 1) * square_px:(c + 2) * square_px] = 0
    return img


def _distort(image, k, dist):
    """What a lens with (k, dist) makes of an ideal image: each distorted pixel shows
    the ideal image at its undistorted position."""
    h, w = image.shape[:2]
    grid = np.stack(np.meshgrid(np.arange(w), np.arange(h)), axis=-1).reshape(-1, 1, 2).astype(np.float64)
    ideal = cv2.undistortPoints(grid, k, dist, P=k).reshape(h, w, 2).astype(np.float32)
    return cv2.remap(image, ideal[..., 0], ideal[..., 1], cv2.INTER_LINEAR, borderValue=(200, 200, 200))


LENS_K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
LENS_DIST = np.array([-0.25, 0.08, 0.0, 0.0, 0.0])


def lens_distort(ideal_px: np.ndarray) -> np.ndarray:
    """Where the lens puts ideal (pinhole) pixels."""
    normalised = (np.linalg.inv(LENS_K) @ np.column_stack((ideal_px, np.ones(len(ideal_px)))).T).T
    out, _ = cv2.projectPoints(normalised.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), LENS_K, LENS_DIST)
    return out.reshape(-1, 2)


def test_lens_distortion_from_chessboards_then_homography(tmp_path):
    square_px, square_mm = 40, 25.0
    board = _chessboard(square_px)
    bh, bw = board.shape
    # The board image's outer corners in board millimetres (origin at the first inner corner).
    outer_mm = (np.float64([[0, 0], [bw, 0], [bw, bh], [0, bh]]) - 2 * square_px) * square_mm / square_px
    outer_mm = np.column_stack((outer_mm, np.zeros(4)))
    views = []
    # Tilted views that between them reach into every part of the image.
    poses = [((0.3, -0.2, 0.1), (-190, -130, 500)), ((-0.3, 0.25, -0.2), (-40, -110, 540)),
             ((0.2, 0.35, 0.3), (-170, -30, 560)), ((-0.2, -0.3, 0.0), (-40, -40, 500)),
             ((0.0, 0.0, 0.05), (-100, -62, 420)), ((0.4, 0.1, -0.1), (-100, -62, 520))]
    for i, (rvec, tvec) in enumerate(poses):
        corners, _ = cv2.projectPoints(outer_mm, np.float64(rvec), np.float64(tvec), LENS_K, None)
        h = cv2.getPerspectiveTransform(np.float32([[0, 0], [bw, 0], [bw, bh], [0, bh]]),
                                        corners.reshape(4, 2).astype(np.float32))
        view = cv2.warpPerspective(board, h, (640, 480), flags=cv2.INTER_AREA, borderValue=200)
        path = tmp_path / f"board{i}.png"
        cv2.imwrite(str(path), _distort(view, LENS_K, LENS_DIST))
        views.append(str(path))
    k, dist, rms = calibrate.lens_from_chessboards(views, (9, 6), 25.0)
    assert rms < 0.5
    # The recovered lens undoes the true one up to a homography (which the field
    # calibration absorbs): a grid of ideal pixels, distorted then undistorted, fits a
    # homography back onto the grid to a fraction of a pixel. Without undistortion it does not.
    ideal = np.stack(np.meshgrid(np.linspace(120, 520, 9), np.linspace(90, 390, 7)), axis=-1).reshape(-1, 2)
    distorted = lens_distort(ideal)
    undone = cv2.undistortPoints(distorted.reshape(-1, 1, 2), k, dist, P=k).reshape(-1, 2)

    def homography_residual_px(points):
        h, _ = cv2.findHomography(points, ideal, 0)
        return float(np.max(np.hypot(*(cv2.perspectiveTransform(points.reshape(-1, 1, 2), h).reshape(-1, 2)
                                       - ideal).T)))
    assert homography_residual_px(undone) < 0.5
    assert homography_residual_px(distorted) > 3.0

    # A field frame seen through the same lens: calibrated with lens + points, vision is right again.
    ortho = Renderer(scene(), CONFIG.marker, seed=2).render([ROBOT], 0.0)
    seen = _distort(ortho, LENS_K, LENS_DIST)
    frame = tmp_path / "field.png"
    cv2.imwrite(str(frame), seen)

    def to_image(x, y):
        return tuple(lens_distort(np.array([ortho_px(x, y)]))[0])
    marks = [(x, y) for x in (-750.0, 0.0, 750.0) for y in (-550.0, 0.0, 550.0)]
    out = tmp_path / "lens.toml"
    argv = ["--image", str(frame), "--out", str(out), "--chessboard", *views, "--board", "9x6"]
    for x, y in marks:
        u, v = to_image(x, y)
        argv += ["--point", f"{u:.3f},{v:.3f},{x:g},{y:g}"]
    assert calibrate.main(argv) == 0
    config = load_vision_config(out)
    assert len(config.geometry.distortion) == 5
    robot = VisionPipeline(config).process(seen, 0, 0).robots[0]
    assert not robot.missing
    assert math.hypot(robot.x_mm - ROBOT[0], robot.y_mm - ROBOT[1]) < 4.0


# --- colours -------------------------------------------------------------------------------

# A field painted in other colours than the defaults expect.
REPAINTED = MarkerConfig(rear_patch_bgr=(200, 50, 200),     # magenta
                         front_patch_bgr=(200, 200, 40),    # cyan
                         goal_bgr=(40, 220, 230),           # yellow
                         obstacle_bgr=(220, 60, 120))       # violet


def test_learned_thresholds_find_a_repainted_field(tmp_path, capsys):
    lit = {"gradient": 0.25, "vignette": 0.2, "noise_sigma": 3.0}
    renderer = Renderer(scene(**lit), REPAINTED, seed=3)
    first = renderer.render([ROBOT], 0.0)
    assert VisionPipeline(CONFIG).process(first, 0, 0, MM_PER_PX).robots[0].missing  # defaults are blind to it
    path = tmp_path / "first.png"
    cv2.imwrite(str(path), first)
    x, y, th = ROBOT
    off = REPAINTED.patch_offset_mm
    clicks = {"rear_patch": [(x - off * math.cos(th), y - off * math.sin(th))],
              "front_patch": [(x + off * math.cos(th), y + off * math.sin(th))],
              "goal": [GOAL], "obstacle": [(0.0, 100.0), (450.0, -350.0), (-40.0, 130.0)]}
    argv = ["--image", str(path), "--out", str(tmp_path / "colours.toml")]
    for name, points in clicks.items():
        for px, py in points:
            u, v = ortho_px(px, py)
            argv += ["--sample", f"{name}:{u:.1f},{v:.1f},4"]
    assert calibrate.main(argv) == 0
    assert "threshold.rear_patch: hue" in capsys.readouterr().out
    learned = load_vision_config(tmp_path / "colours.toml")
    assert 135 <= learned.rear_patch.hue_min <= learned.rear_patch.hue_max <= 165

    # Another frame: robot elsewhere, 25 % darker.
    other = (300.0, -100.0, -2.0)
    darker = Renderer(scene(**lit, brightness=0.75), REPAINTED, seed=4).render([other], 0.0)
    poses = VisionPipeline(learned).process(darker, 0, 0, MM_PER_PX)
    robot = poses.robots[0]
    assert not robot.missing
    assert math.hypot(robot.x_mm - other[0], robot.y_mm - other[1]) < 1.5
    assert abs(math.degrees(math.atan2(math.sin(robot.theta_rad - other[2]), math.cos(robot.theta_rad - other[2])))) < 1
    assert poses.goal is not None and math.hypot(poses.goal.x_mm - GOAL[0], poses.goal.y_mm - GOAL[1]) < 1.5
    assert len(poses.obstacles) == 2
    overlay = cv2.imread(str(tmp_path / "colours_overlay.png"))
    u, v = (int(round(c)) for c in ortho_px(0.0, 100.0))
    assert tuple(overlay[v, u]) != tuple(first[v, u])  # the obstacle is painted over


def test_labels_image_and_bad_input(tmp_path, capsys):
    renderer = Renderer(scene(), REPAINTED, seed=5)
    img = renderer.render([ROBOT], 0.0)
    cv2.imwrite(str(tmp_path / "f.png"), img)
    labels = np.zeros(img.shape[:2], np.uint8)
    for k, (px, py, r) in enumerate([(0.0, 100.0, 20)], start=4):  # 4 = obstacle
        u, v = ortho_px(px, py)
        cv2.circle(labels, (int(u), int(v)), r, k, -1)
    cv2.imwrite(str(tmp_path / "labels.png"), labels)
    assert calibrate.main(["--image", str(tmp_path / "f.png"), "--out", str(tmp_path / "c.toml"),
                           "--labels", str(tmp_path / "labels.png")]) == 0
    assert load_vision_config(tmp_path / "c.toml").obstacle.hue_min > 100
    capsys.readouterr()
    for argv, needle in [(["--point", "1,2,3"], "u,v,x_mm,y_mm"),
                         (["--point", "1,2,3,4"] * 2, "at least 4 points"),
                         (["--sample", "pink:1,2"], "unknown class 'pink'"),
                         (["--sample", "goal:9999,2"], "outside the 640x480 image"),
                         ([], "nothing to calibrate")]:
        assert calibrate.main(["--image", str(tmp_path / "f.png"), "--out", str(tmp_path / "x.toml"), *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and "\n" not in err, err


# --- the running service reloads its configuration ------------------------------------------

def test_vision_service_reloads_a_changed_config_and_keeps_the_old_one_on_a_broken_file(tmp_path, free_port):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config_path = tmp_path / "live.toml"
    config_path.write_text("[area]\nmin_obstacle_px = 30\n")
    image = Renderer(scene(), CONFIG.marker, seed=6).render([ROBOT], 0.0)
    poses: Latest[FieldPoses] = Latest()
    with Bus("test", BusOptions(listen=[endpoint], mode="router")) as bus:
        bus.subscribe(bus.keys.poses(), poses.put)
        frames = bus.publisher(bus.keys.frame("cam0"))
        proc = subprocess.Popen([sys.executable, "-m", "fieldnav", "vision", "--connect", endpoint, "--cam", "cam0",
                                 "--robots", "1", "--config", str(config_path)],
                                stderr=subprocess.PIPE, text=True)
        try:
            def wait_for(predicate, timeout_s=15.0):
                deadline = time.monotonic() + timeout_s
                while time.monotonic() < deadline:
                    frames.put(CameraFrame(seq=frames.next_seq(), stamp_ns=time.time_ns(), cam="cam0", width=640,
                                           height=480, data=image.tobytes(), mm_per_px=MM_PER_PX))
                    time.sleep(0.05)
                    latest = poses.snapshot().get(bus.keys.poses())
                    if latest is not None and predicate(latest):
                        return latest
                return None
            assert wait_for(lambda p: len(p.obstacles) == 2 and not p.robots[0].missing), "no poses from vision"
            # Obstacles now need more pixels than they have: they disappear without a restart.
            config_path.write_text("[area]\nmin_obstacle_px = 100000\n")
            assert wait_for(lambda p: len(p.obstacles) == 0), "the changed configuration was not used"
            config_path.write_text("[area]\nmin_obstacle_px = 'many'\n")
            time.sleep(0.5)
            after = wait_for(lambda p: p.seq > 0)
            assert after is not None and len(after.obstacles) == 0 and not after.robots[0].missing
        finally:
            proc.terminate()
            _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err[-2000:]
    assert f"reloaded {config_path}" in err
    assert f"{config_path}: area.min_obstacle_px: expected an integer" in err
    assert "keeping the previous configuration" in err
