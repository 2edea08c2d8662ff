"""``fieldnav field-emu``: the emulated field and its overhead camera.

Holds the scene (goal, obstacles, their motion, the ball), takes each robot's ground
truth from ``robot/<id>/truth`` (moved on to the capture time, capture.py) and renders
the camera frames the real camera would see, at the configured frame rate, onto
``camera/<cam>/frame``. The ball (scene ``[ball]``) rolls and is pushed by the robots
between frames (ball.py). A scene with ``[[cameras]]`` has several cameras: ``--cam``
names the one this process renders (each its own part of the field, run one field-emu
per camera). It answers ``camera/<cam>/control``: stop and start publish no frames /
frames again (the scene goes on moving meanwhile); its only source is ``emulated``
(camera/switch.py).
With ``--inline-vision`` it also runs vision on each frame it renders and publishes
``field/poses`` (or ``field/poses/<cam>`` with ``--fusion``) before the frame
(services/vision/service.py, docs/latency.md).
"""
from __future__ import annotations

import argparse
import contextlib
import math
import time

import numpy as np

from fieldnav.core.bus import Bus, BusOptions, Latest, add_bus_arguments, plain_loop, resolve_mode
from fieldnav.core.control import declare_answering_queryable
from fieldnav.core.lifecycle import setup_logging, stop_event_on_signals
from fieldnav.core.messages import CameraControl, CameraFrame, RobotTruth
from fieldnav.core.scene import load_scene
from fieldnav.core.tomlfields import FieldError
from fieldnav.services.camera.switch import EMULATED, CameraSwitch, emulated_only
from fieldnav.services.field_emu.ball import BallState, Pusher, step_ball
from fieldnav.services.field_emu.capture import pose_at
from fieldnav.services.field_emu.render import CanvasBank, Renderer
from fieldnav.services.vision.config import load_vision_config
from fieldnav.services.vision.service import add_vision_arguments, open_inline_vision, vision_setup

TRUTH_MAX_AGE_S = 0.5  # a robot whose truth is older than this is not drawn
# The encoder reads the image's own buffer: a copy of 0.9 MB (about 0.6 ms on a busy
# core) less on the hot path, and a frame nobody subscribes to is not encoded
# (docs/latency.md). FIELDNAV_LOOP=plain keeps the old copy and encodes every frame,
# for `fieldnav bench loop` to compare.
COPY_FRAMES = plain_loop()
BALL_STEP_S = 0.01     # the ball's physics step: a push at 130 mm/s moves the robot 1.3 mm a step


def pusher_of(truth: RobotTruth) -> Pusher:
    v = 0.5 * (truth.vl_mm_s + truth.vr_mm_s)
    return Pusher(truth.x_mm, truth.y_mm, v * math.cos(truth.theta_rad), v * math.sin(truth.theta_rad))


def advance_ball(ball: BallState, dt_s: float, robots: list[RobotTruth], half_field_mm) -> BallState:
    """The ball dt_s later, in steps of at most BALL_STEP_S, with the robots where they are now."""
    pushers = [pusher_of(t) for t in robots]
    steps = max(1, math.ceil(dt_s / BALL_STEP_S))
    for _ in range(steps):
        ball = step_ball(ball, dt_s / steps, pushers, half_field_mm)
    return ball


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav field-emu", description=__doc__.splitlines()[0])
    parser.add_argument("--scene", required=True, help="scene file (TOML)")
    parser.add_argument("--cam", default="cam0", help="camera name in the key camera/<cam>/frame (default: %(default)s)")
    parser.add_argument("--fps", type=float, default=0.0, help="frame rate (default: the scene's camera fps)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the camera noise (default: %(default)s)")
    parser.add_argument("--config", help="vision configuration whose marker (colours, id patches) is painted "
                                         "(and, with --inline-vision, that vision uses)")
    parser.add_argument("--inline-vision", action="store_true",
                        help="run vision on each rendered frame in this process and publish field/poses first")
    add_vision_arguments(parser)
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging("field-emu")
    try:
        scene = load_scene(args.scene)
        marker = load_vision_config(args.config).marker
        view = scene.view(args.cam)
        setup = vision_setup(args) if args.inline_vision else None
    except FieldError as exc:
        log.error("%s", exc)
        return 2
    except KeyError as exc:
        log.error("--cam %s: %s", args.cam, exc.args[0])
        return 2
    fps = args.fps or scene.camera.fps
    renderer = Renderer(scene, marker, seed=args.seed, view=view)
    canvases = CanvasBank((renderer.height, renderer.width, 3))   # each frame is handed on before it is drawn over
    stop = stop_event_on_signals()
    truths: Latest[RobotTruth] = Latest()
    with Bus("field-emu", BusOptions.from_args(args)) as bus, \
            (open_inline_vision(setup, args.cam, BusOptions.from_args(args), log) if setup
             else contextlib.nullcontext()) as vision:
        bus.subscribe(bus.keys.truth("*"), truths.put, max_age_s=TRUTH_MAX_AGE_S)
        frames = bus.publisher(bus.keys.frame(args.cam))
        switch = CameraSwitch("field-emu", args.cam, EMULATED, emulated_only,
                              on_running=lambda on: log.info("camera %s %s", args.cam, "started" if on else "stopped"))
        declare_answering_queryable(bus, bus.keys.camera_control(args.cam), CameraControl, switch.handle,
                                    switch.values)
        log.info("rendering %s at %g fps onto %s", scene.name, fps, frames.key)
        period_s = 1.0 / fps
        start = time.monotonic()
        next_frame = start
        ball = None if scene.ball is None else BallState.from_scene(scene.ball)
        ball_s = start
        half_field = (scene.field_size_mm[0] / 2.0, scene.field_size_mm[1] / 2.0)
        while not stop.is_set():
            stamp_ns = time.time_ns()
            now_ns = stamp_ns
            robots = [t for t in truths.snapshot().values()
                      if now_ns - t.stamp_ns < TRUTH_MAX_AGE_S * 1e9 and t.running]
            if ball is not None:
                now_s = time.monotonic()
                ball = advance_ball(ball, min(now_s - ball_s, 0.5), robots, half_field)
                ball_s = now_s
            if not switch.running:   # stopped from the console: the scene goes on, unseen
                next_frame = time.monotonic()
                stop.wait(period_s)
                continue
            try:
                image = renderer.render([pose_at(t, stamp_ns) for t in robots], time.monotonic() - start, ball=ball,
                                        out=canvases)
                seq = frames.next_seq()
                if vision is not None:   # the poses go out first; the frame's encoding waits for them
                    vision.take_config_changes()
                    vision.publish(frames.key, image, frame_seq=seq, stamp_ns=stamp_ns, cam=args.cam,
                                   mm_per_px=scene.camera.mm_per_px, received_ns=time.time_ns())
                # Nobody to receive the frame (no console, no recorder): not encoded at all.
                if COPY_FRAMES or frames.has_subscribers():
                    frames.put(CameraFrame(seq=seq, stamp_ns=stamp_ns, cam=args.cam,
                                           width=image.shape[1], height=image.shape[0],
                                           data=image.tobytes() if COPY_FRAMES
                                           else memoryview(np.ascontiguousarray(image)).cast("B"),
                                           mm_per_px=scene.camera.mm_per_px,
                                           scene_time_s=time.monotonic() - start))
            except Exception as exc:   # a frame that cannot be drawn is skipped, counted; the camera goes on
                bus.drops.failed(frames.key, exc)
            next_frame += period_s
            delay = next_frame - time.monotonic()
            if delay < -period_s:  # fell behind by more than a frame: do not burst to catch up
                next_frame = time.monotonic()
                delay = 0.0
            stop.wait(max(0.0, delay))
    log.info("stopped after %d frames", frames.seq)
    return 0
