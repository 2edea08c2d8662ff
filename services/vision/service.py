"""``fieldnav vision``: camera frames in, ``field/poses`` out.

Only the newest frame matters: a frame that arrives while one is being processed
replaces any waiting frame, so vision never works through a backlog. A changed
``--config`` file is reloaded between frames (a broken one is logged and the
previous configuration kept). With tracker.predict_latency_s > 0, poses are also
predicted forward by the latency measured from the frame's capture to publication.
Thresholds also change live through a ``ParamsChange`` query on ``params/vision``
(``fieldnav vision set goal.hue_min=10``), answered, in force from the next frame.
"""
from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np

from fieldnav.core.control import declare_params_queryable
from fieldnav.core.bus import Bus, BusOptions, Latest, add_bus_arguments, resolve_mode
from fieldnav.core.lifecycle import add_robots_argument, setup_logging, stop_event_on_signals
from fieldnav.core.messages import CameraFrame, FieldPoses
from fieldnav.services.vision.config import load_vision_config
from fieldnav.services.vision.config_watch import ConfigWatch
from fieldnav.services.vision.live_config import LiveConfig
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.core.tomlfields import FieldError

FRAME_MAX_AGE_S = 0.5  # older frames are dropped: their poses would be stale on arrival
WAIT_PERIOD_S = 0.1    # how often the loop looks at the stop request when no frame comes


def frame_image(frame: CameraFrame) -> np.ndarray:
    expected = frame.width * frame.height * 3
    if frame.encoding != "bgr8" or len(frame.data) != expected:
        raise ValueError(f"frame {frame.seq}: expected bgr8 {frame.width}x{frame.height} "
                         f"({expected} bytes), got {frame.encoding} with {len(frame.data)} bytes")
    return np.frombuffer(frame.data, dtype=np.uint8).reshape(frame.height, frame.width, 3)


def serve_live_config(bus: Bus, config, log) -> LiveConfig:
    """Answer threshold changes on params/vision; the loop takes them between frames."""
    live = LiveConfig(config)

    def on_change(change):
        answer = live.answer(change, time.time_ns())
        if answer.applied:
            log.info("thresholds changed: %s", change.values)
        else:
            log.warning("refused threshold change %s: %s", change.values, answer.reason)
        return answer

    declare_params_queryable(bus, bus.keys.vision_params(), on_change, live.values)
    return live
def start_pose(text: str) -> tuple[int, float, float, float]:
    """``ID=X,Y,THETA_DEG`` → (id, x_mm, y_mm, theta_rad)."""
    try:
        rid, _, pose = text.partition("=")
        x, y, theta = (float(v) for v in pose.split(","))
        return int(rid), x, y, math.radians(theta)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected ID=X,Y,THETA_DEG (mm, mm, degrees), got {text!r}") from None


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="fieldnav vision", description=__doc__.splitlines()[0],
        epilog="Where the scale and calibration come from, first that applies: a [geometry] homography in "
               "--config (written by fieldnav vision calibrate ...: geometry and colours, see its --help); "
               "--scale-mm-per-px; the mm_per_px a camera frame carries (the emulated camera's, or "
               "fieldnav camera --mm-per-px); else measured from the robots' patch spacing over the last "
               "frames (outliers rejected by their median absolute deviation). Until one is known, field/poses carries valid=false "
               "and no positions. Pixel (u, v) centres are integers; the field origin is the image "
               "centre ((W-1)/2, (H-1)/2).")
    parser.add_argument("--cam", default="cam0", help="camera name (key camera/<cam>/frame; default: %(default)s)")
    add_robots_argument(parser, "robot ids to track (default: 1)")
    parser.add_argument("--config", help="vision configuration file (default: the packaged one)")
    parser.add_argument("--scale-mm-per-px", type=float, default=0.0, metavar="MM",
                        help="the camera's known scale, mm per pixel (overrides the frames'; "
                             "0, the default: the frames' own, else measured from the patches)")
    parser.add_argument("--start", action="append", default=[], type=start_pose, metavar="ID=X,Y,THETA_DEG",
                        help="where a robot starts (mm, degrees): its track begins there, so the first "
                             "frame binds the id to the right robot (thesis 3.3.1); repeatable")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging("vision")
    cv2.setNumThreads(1)  # one core per service; OpenCV's thread pool would fight the others
    # Watch from before the first load, so a change made meanwhile is not missed.
    watch = ConfigWatch(args.config, load_vision_config) if args.config else None
    try:
        config = load_vision_config(args.config)
    except FieldError as exc:
        log.error("%s", exc)
        return 2
    if not (args.scale_mm_per_px >= 0 and math.isfinite(args.scale_mm_per_px)):
        log.error("--scale-mm-per-px: must be a number >= 0, got %g", args.scale_mm_per_px)
        return 2
    robot_ids = args.robots
    unknown = [rid for rid, *_ in args.start if rid not in robot_ids]
    if unknown:
        log.error("--start: robot %d is not tracked (--robots %s)", unknown[0], ",".join(map(str, robot_ids)))
        return 2
    pipeline = VisionPipeline(config, robot_ids=robot_ids)
    starts = args.start   # seeded at the first frame, with its stamp (a track older than that is lost)
    last_process_s = 0.0
    stop = stop_event_on_signals()
    frames: Latest[tuple[int, CameraFrame]] = Latest()   # (arrival wall-clock ns, frame)

    def on_frame(key: str, frame: CameraFrame) -> None:
        frames.put(key, (time.time_ns(), frame))

    with Bus("vision", BusOptions.from_args(args)) as bus:
        bus.subscribe(bus.keys.frame(args.cam), on_frame, max_age_s=FRAME_MAX_AGE_S)
        poses = bus.publisher(bus.keys.poses())
        live = serve_live_config(bus, config, log)
        log.info("watching %s for robots %s", bus.keys.frame(args.cam), robot_ids)
        while not stop.is_set():
            if not frames.updated.wait(WAIT_PERIOD_S):
                continue
            if watch is not None:
                new_config, error = watch.poll()
                if new_config is not None:
                    pipeline.set_config(new_config)
                    live.reloaded(new_config)
                    log.info("reloaded %s", watch.path)
                elif error is not None:
                    log.error("%s", error)
            if (live_config := live.take()) is not None:
                pipeline.set_config(live_config)
            for key, (arrived_ns, frame) in frames.take_fresh().items():
                try:
                    image = frame_image(frame)
                except ValueError as exc:
                    bus.drops.drop(key, str(exc))
                    continue
                for rid, x_mm, y_mm, theta_rad in starts:
                    pipeline.tracker.seed(rid, x_mm, y_mm, theta_rad, stamp_ns=frame.stamp_ns)
                starts = []
                started = time.perf_counter_ns()
                latency_s = 0.0
                if pipeline.config.tracker.predict_latency_s > 0:
                    latency_s = (time.time_ns() - frame.stamp_ns) / 1e9 + last_process_s
                try:
                    result = pipeline.process(image, stamp_ns=frame.stamp_ns, seq=poses.next_seq(),
                                              mm_per_px=args.scale_mm_per_px or frame.mm_per_px,
                                              latency_s=latency_s)
                except Exception as exc:  # a bug on one frame: say so downstream, keep watching
                    log.exception("frame %d could not be processed", frame.seq)
                    bus.drops.drop(key, f"vision failed: {exc!r}")
                    poses.put(FieldPoses(seq=poses.seq, stamp_ns=frame.stamp_ns, cam=frame.cam, valid=False))
                    continue
                result.cam = frame.cam
                result.process_ns = time.perf_counter_ns() - started
                last_process_s = result.process_ns / 1e9
                result.vision_in_ns = arrived_ns
                result.published_ns = time.time_ns()
                poses.put(result)
    log.info("stopped after %d frames", poses.seq)
    return 0
