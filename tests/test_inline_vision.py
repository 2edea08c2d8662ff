"""Vision inline in the capture process sees what the vision process sees (docs/latency.md).

The field emulator with ``inline_vision`` hands its rendered image straight to vision's
per-frame step; the separate vision process gets the same image as a CameraFrame
encoded by the emulator, carried as bytes, and decoded in place. Both must give the
same poses, frame after frame (tracker state, learned scale and all), for the same
pixels.
"""
from __future__ import annotations

import math
from pathlib import Path

import msgspec
import numpy as np
import pytest

from fieldnav.core.messages import CameraFrame, CameraFrameView, FieldPoses, decoder, encode
from fieldnav.core.scene import load_scene
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.vision.config import load_vision_config
from fieldnav.services.vision.frame_detector import FrameDetector
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.services.vision.service import frame_image

REPO = Path(__file__).resolve().parents[1]
FRAMES = 15
FRAME_PERIOD_NS = 100_000_000          # 10 fps
T0_NS = 1_700_000_000_000_000_000
SPEED_MM_S = 130.0                     # the demo's cruise speed
TURN_RAD_S = 0.4

CASES = {
    "demo": ("scenes/demo.toml", None),
    "three-robots": ("scenes/three-robots.toml", "deploy/configs/three-robots-vision.toml"),
}


class FixedLatencyClock:
    """A wall clock 3 ms after the frame being detected: both sides see the same latency."""

    def __init__(self) -> None:
        self.stamp_ns = T0_NS

    def __call__(self) -> int:
        return self.stamp_ns + 3_000_000


def detector(config, robots, clock) -> FrameDetector:
    pipeline = VisionPipeline(config, robot_ids=[r.id for r in robots])
    return FrameDetector(pipeline, [(r.id, r.x_mm, r.y_mm, r.theta_rad) for r in robots],
                         clock_ns=clock, perf_ns=lambda: 0)


def without_timing(poses: FieldPoses) -> FieldPoses:
    return msgspec.structs.replace(poses, process_ns=0, vision_in_ns=0, published_ns=0)


@pytest.mark.parametrize("case", sorted(CASES))
def test_inline_vision_gives_the_separate_vision_s_poses_on_the_same_frames(case):
    scene_path, config_path = CASES[case]
    scene = load_scene(REPO / scene_path)
    config = load_vision_config(REPO / config_path if config_path else None)
    renderer = Renderer(scene, config.marker, seed=0)
    clock = FixedLatencyClock()
    inline, separate = detector(config, scene.robots, clock), detector(config, scene.robots, clock)
    received = decoder(CameraFrameView)
    seen = 0
    for n in range(FRAMES):
        t_s = n * FRAME_PERIOD_NS / 1e9
        stamp_ns = clock.stamp_ns = T0_NS + n * FRAME_PERIOD_NS
        # Each robot drives an arc from its start pose: poses change every frame.
        robots = [(r.x_mm + SPEED_MM_S * t_s * math.cos(r.theta_rad + TURN_RAD_S * t_s / 2),
                   r.y_mm + SPEED_MM_S * t_s * math.sin(r.theta_rad + TURN_RAD_S * t_s / 2),
                   r.theta_rad + TURN_RAD_S * t_s, r.id) for r in scene.robots]
        image = renderer.render(robots, t_s)

        # Inline: the rendered image itself, as field-emu --inline-vision hands it over.
        mine = inline.detect(image, stamp_ns=stamp_ns, seq=n + 1, cam="cam0", mm_per_px=scene.camera.mm_per_px,
                             received_ns=stamp_ns + 1_000_000)
        # Separate: the emulator's message, its bytes, vision's in-place decoding.
        wire = encode(CameraFrame(seq=n + 1, stamp_ns=stamp_ns, cam="cam0", width=image.shape[1],
                                  height=image.shape[0], data=memoryview(np.ascontiguousarray(image)).cast("B"),
                                  mm_per_px=scene.camera.mm_per_px))
        frame = received.decode(wire)
        theirs = separate.detect(frame_image(frame), stamp_ns=frame.stamp_ns, seq=n + 1, cam=frame.cam,
                                 mm_per_px=frame.mm_per_px, received_ns=stamp_ns + 2_500_000)

        assert without_timing(mine) == without_timing(theirs), f"frame {n}"
        assert (mine.vision_in_ns, theirs.vision_in_ns) == (stamp_ns + 1_000_000, stamp_ns + 2_500_000)
        assert mine.published_ns == theirs.published_ns == stamp_ns + 3_000_000
        seen += all(not r.missing for r in mine.robots) and mine.goal is not None and len(mine.obstacles) > 0
    # The comparison is of real finds: every robot, the goal and the obstacles in (nearly) every frame.
    assert seen >= FRAMES - 1
    assert sorted(r.id for r in mine.robots) == sorted(r.id for r in scene.robots)
    truth = {rid: (x, y) for x, y, _, rid in robots}
    assert all(math.hypot(r.x_mm - truth[r.id][0], r.y_mm - truth[r.id][1]) < 15.0 for r in mine.robots)


def test_a_camera_with_vision_inline_publishes_poses_and_still_its_frames(tmp_path, free_port):
    """`fieldnav camera --inline-vision` on an image sequence (lossless, as a camera's raw
    frames): poses of every frame it reads, from its vision session, and the same frames
    on camera/<cam>/frame for the console and the recorder."""
    import subprocess
    import sys
    import time

    import cv2

    from fieldnav.core.bus import Bus, BusOptions
    from fieldnav.core.messages import CameraFrame

    scene = load_scene(REPO / "scenes" / "demo.toml")
    start = scene.robots[0]
    renderer = Renderer(scene, load_vision_config().marker, seed=0)
    # Steps small enough that no jump between the frames seen is outside the tracker's gate:
    # the camera keeps the newest frame, so a faster vision skips fewer or more of them, and
    # --loop jumps back to the first (stamps are wall-clock, so are the velocities).
    truth = [(start.x_mm + 3.0 * n, start.y_mm, start.theta_rad, start.id) for n in range(5)]
    for n, pose in enumerate(truth):
        cv2.imwrite(str(tmp_path / f"frame_{n:03d}.png"), renderer.render([pose], n / 10))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    poses: list[FieldPoses] = []
    frames: list[CameraFrame] = []
    with Bus("test", BusOptions(listen=[endpoint], mode="router")) as bus:
        bus.subscribe(bus.keys.poses(), lambda _k, m: poses.append(m))
        bus.subscribe(bus.keys.frame("cam0"), lambda _k, m: frames.append(m))
        commands: list = []
        bus.subscribe(bus.keys.cmd(1), lambda _k, m: commands.append(m))
        # A planner given no field size: it takes the field inside the camera's view.
        planner = subprocess.Popen([sys.executable, "-m", "fieldnav", "planner", "--connect", endpoint,
                                    "--robots", "1"], stderr=subprocess.PIPE, text=True)
        proc = subprocess.Popen([sys.executable, "-m", "fieldnav", "camera", "--connect", endpoint,
                                 "--source", str(tmp_path / "frame_%03d.png"), "--loop",
                                 "--mm-per-px", f"{scene.camera.mm_per_px:g}", "--inline-vision", "--robots", "1",
                                 "--start", f"1={start.x_mm:g},{start.y_mm:g},{math.degrees(start.theta_rad):g}"],
                                stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline and (len(poses) < 4 or len(frames) < 4 or not commands):
                time.sleep(0.05)
        finally:
            proc.terminate()
            _, err = proc.communicate(timeout=10)
            planner.terminate()
            _, planner_log = planner.communicate(timeout=10)
    assert proc.returncode == 0, err[-2000:]
    assert len(poses) >= 4 and len(frames) >= 4, err[-2000:]
    assert "vision inline for robots [1] onto field/poses" in err
    by_stamp = {f.stamp_ns: f for f in frames}
    for p in poses[:4]:
        robot = p.robots[0]
        assert p.cam == "cam0" and p.valid and not robot.missing and p.goal is not None
        assert p.stamp_ns in by_stamp and p.vision_in_ns >= p.stamp_ns and p.published_ns >= p.vision_in_ns
        assert min(math.hypot(robot.x_mm - x, robot.y_mm - y) for x, y, _, _ in truth) < 10.0
    # The poses carry where the image ends on the field: the scene's whole field here.
    from fieldnav.services.planner.field_walls import VIEW_CELL_MM, field_in_view
    width, height = field_in_view(poses[0].view_mm)
    assert scene.field_size_mm[0] - 4 * VIEW_CELL_MM <= width <= scene.field_size_mm[0]
    assert scene.field_size_mm[1] - 4 * VIEW_CELL_MM <= height <= scene.field_size_mm[1]
    assert planner.returncode == 0, planner_log[-2000:]
    assert f"field from the camera's view: {width:g} x {height:g} mm" in planner_log, planner_log[-2000:]
