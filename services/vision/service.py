"""``fieldnav vision``: camera frames in, ``field/poses`` out.

Only the newest frame matters: a frame that arrives while one is being processed
replaces any waiting frame, so vision never works through a backlog. A changed
``--config`` file is reloaded between frames (a broken one is logged and the
previous configuration kept). With tracker.predict_latency_s > 0, poses are also
predicted forward by the latency measured from the frame's capture to publication.
Thresholds also change live through a ``ParamsChange`` query on ``params/vision``
(``fieldnav vision set goal.hue_min=10``), answered, in force from the next frame.
With ``--fusion`` (one of several cameras) the poses go to ``field/poses/<cam>``
for the fusion service to merge. Either way they carry the camera's view outline on
the field (``view_mm``), from which a planner given no field size takes its field.

With ``--inline-vision`` a capture process (field-emu, camera) runs this same work on
the frames it captures and publishes ``field/poses`` itself, from a session of its own
as the vision role (``open_inline_vision``), before it puts the frame on the bus: the
loop's largest hop, the frame crossing to vision, is gone (docs/latency.md).
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import time

import cv2
import numpy as np

from fieldnav.core.control import declare_params_queryable
from fieldnav.core.bus import Bus, BusOptions, Latest, add_bus_arguments, plain_loop, resolve_mode
from fieldnav.core.lifecycle import add_robots_argument, setup_logging, stop_event_on_signals
from fieldnav.core.messages import CameraFrame, CameraFrameView, FieldPoses
from fieldnav.services.vision.config import VisionConfig, load_vision_config
from fieldnav.services.vision.config_watch import ConfigWatch
from fieldnav.services.vision.frame_detector import FrameDetector
from fieldnav.services.vision.live_config import LiveConfig
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.services.vision.view import view_outline_mm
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


def add_vision_arguments(parser: argparse.ArgumentParser) -> None:
    """What vision tracks: the robots and where they start (the vision service's flags,
    and a capture process's that runs vision inline)."""
    add_robots_argument(parser, "robot ids to track (default: 1)")
    parser.add_argument("--start", action="append", default=[], type=start_pose, metavar="ID=X,Y,THETA_DEG",
                        help="where a robot starts (mm, degrees): its track begins there, so the first "
                             "frame binds the id to the right robot (thesis 3.3.1); repeatable")
    parser.add_argument("--fusion", action="store_true",
                        help="one of several cameras: publish on field/poses/<cam> for the fusion service "
                             "instead of on field/poses")


@dataclasses.dataclass
class VisionSetup:
    """What vision starts from, read before any session opens (a bad file exits at once)."""

    config: VisionConfig
    watch: ConfigWatch | None        # the --config file, reloaded when it changes
    robot_ids: list[int]
    starts: list[tuple[int, float, float, float]]
    fusion: bool = False             # one of several cameras: field/poses/<cam>


def vision_setup(args: argparse.Namespace) -> VisionSetup:
    """From the flags of add_vision_arguments and --config; FieldError naming the problem."""
    # Watch from before the first load, so a change made meanwhile is not missed.
    watch = ConfigWatch(args.config, load_vision_config) if args.config else None
    config = load_vision_config(args.config)
    unknown = [rid for rid, *_ in args.start if rid not in args.robots]
    if unknown:
        raise FieldError(f"--start: robot {unknown[0]} is not tracked (--robots {','.join(map(str, args.robots))})")
    return VisionSetup(config, watch, list(args.robots), list(args.start), fusion=args.fusion)


class VisionOnBus:
    """Vision's shell on one session: the configuration's reloads and live threshold
    changes between frames, the detection, ``field/poses``. Fed by the vision service
    with the frames it receives, or by a capture process with its own (inline)."""

    def __init__(self, bus: Bus, setup: VisionSetup, cam: str, log) -> None:
        self.bus, self.log, self.watch = bus, log, setup.watch
        self.detector = FrameDetector(VisionPipeline(setup.config, robot_ids=setup.robot_ids), setup.starts)
        self.poses = bus.publisher(bus.keys.cam_poses(cam) if setup.fusion else bus.keys.poses())
        self.fusion = setup.fusion
        self._outlines: dict[tuple, list] = {}   # (geometry, width, height, mm/px) -> the view's outline
        self.live = serve_live_config(bus, setup.config, log)

    @property
    def pipeline(self) -> VisionPipeline:
        return self.detector.pipeline

    def take_config_changes(self) -> None:
        """A changed --config file or a live threshold change, in force from the next frame."""
        if self.watch is not None:
            new_config, error = self.watch.poll()
            if new_config is not None:
                self.pipeline.set_config(new_config)
                self.live.reloaded(new_config)
                self.log.info("reloaded %s", self.watch.path)
            elif error is not None:
                self.log.error("%s", error)
        if (live_config := self.live.take()) is not None:
            self.pipeline.set_config(live_config)

    def publish(self, key: str, image: np.ndarray, *, frame_seq: int, stamp_ns: int, cam: str,
                mm_per_px: float, received_ns: int) -> None:
        """Detects in one frame and publishes its poses; a frame that fails is said downstream."""
        try:
            result = self.detector.detect(image, stamp_ns=stamp_ns, seq=self.poses.next_seq(), cam=cam,
                                          mm_per_px=mm_per_px, received_ns=received_ns)
        except Exception as exc:  # a bug on one frame: say so downstream, keep watching
            self.log.exception("frame %d could not be processed", frame_seq)
            self.bus.drops.drop(key, f"vision failed: {exc!r}")
            self.poses.put(FieldPoses(seq=self.poses.seq, stamp_ns=stamp_ns, cam=cam, valid=False))
            return
        if result.valid:   # where the sight ends: fusion's weights, the planner's field when given no size
            view = (self.pipeline.config.geometry, image.shape[1], image.shape[0], result.mm_per_px)
            if view not in self._outlines:
                self._outlines.clear()
                self._outlines[view] = view_outline_mm(*view)
            result.view_mm = self._outlines[view]
        self.poses.put(result)


@contextlib.contextmanager
def open_inline_vision(setup: VisionSetup, cam: str, options: BusOptions, log):
    """Vision inside a capture process: its own session, as the vision role (on a
    secured bus with that role's credentials from the same keys folder), so it may
    publish field/poses and answer params/vision as the vision service would."""
    cv2.setNumThreads(1)
    vision_options = dataclasses.replace(options, role="vision" if options.role is not None else None)
    with Bus("vision", vision_options, label=f"vision:{cam}", role="vision") as bus:
        vision = VisionOnBus(bus, setup, cam, log)
        log.info("vision inline for robots %s onto %s", setup.robot_ids, vision.poses.key)
        yield vision


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="fieldnav vision", description=__doc__.splitlines()[0],
        epilog="Where the scale and calibration come from, first that applies: a [geometry] homography in "
               "--config (written by fieldnav vision calibrate ...: geometry and colours, see its --help); "
               "--scale-mm-per-px; the mm_per_px a camera frame carries (the emulated camera's, or "
               "fieldnav camera --mm-per-px); else measured from the robots' patch spacing over the last "
               "frames (outliers rejected by their median absolute deviation), given once two or more pairs "
               "agree (its standard error moving the view's corner by 12 mm at most). Until then field/poses carries valid=false "
               "and no positions. Pixel (u, v) centres are integers; the field origin is the image "
               "centre ((W-1)/2, (H-1)/2).")
    parser.add_argument("--cam", default="cam0", help="camera name (key camera/<cam>/frame; default: %(default)s)")
    parser.add_argument("--config", help="vision configuration file (default: the packaged one)")
    parser.add_argument("--scale-mm-per-px", type=float, default=0.0, metavar="MM",
                        help="the camera's known scale, mm per pixel (overrides the frames'; "
                             "0, the default: the frames' own, else measured from the patches)")
    add_vision_arguments(parser)
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging("vision")
    cv2.setNumThreads(1)  # one core per service; OpenCV's thread pool would fight the others
    try:
        setup = vision_setup(args)
    except FieldError as exc:
        log.error("%s", exc)
        return 2
    if not (args.scale_mm_per_px >= 0 and math.isfinite(args.scale_mm_per_px)):
        log.error("--scale-mm-per-px: must be a number >= 0, got %g", args.scale_mm_per_px)
        return 2
    stop = stop_event_on_signals()
    frames: Latest[tuple[int, CameraFrame]] = Latest()   # (arrival wall-clock ns, frame)

    def on_frame(key: str, frame: CameraFrame) -> None:
        frames.put(key, (time.time_ns(), frame))

    with Bus("vision", BusOptions.from_args(args)) as bus:
        vision = VisionOnBus(bus, setup, args.cam, log)
        # Pixels read in place from the received buffer (FIELDNAV_LOOP=plain: copied, as before).
        bus.subscribe(bus.keys.frame(args.cam), on_frame, max_age_s=FRAME_MAX_AGE_S,
                      decode_as=None if plain_loop() else CameraFrameView)
        log.info("watching %s for robots %s", bus.keys.frame(args.cam), setup.robot_ids)
        while not stop.is_set():
            if not frames.updated.wait(WAIT_PERIOD_S):
                continue
            vision.take_config_changes()
            for key, (arrived_ns, frame) in frames.take_fresh().items():
                try:
                    image = frame_image(frame)
                except ValueError as exc:
                    bus.drops.drop(key, str(exc))
                    continue
                vision.publish(key, image, frame_seq=frame.seq, stamp_ns=frame.stamp_ns, cam=frame.cam,
                               mm_per_px=args.scale_mm_per_px or frame.mm_per_px, received_ns=arrived_ns)
    log.info("stopped after %d frames", vision.poses.seq)
    return 0
