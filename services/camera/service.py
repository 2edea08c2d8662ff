"""``fieldnav camera``: a real camera, a video file or a stream, onto ``camera/<cam>/frame``.

``--source`` is an OpenCV VideoCapture source: a device index (``0``), a video file,
or a stream URL (``rtsp://…``, ``http://…``). A reader thread takes frames as the
source delivers them and keeps only the newest, stamped with the wall-clock time it
arrived (the capture time as far as this process can know it); the publishing loop
sends each new frame at most once, and at most ``--fps`` frames a second (a live
camera faster than that has frames skipped, newest kept). A video file has no clock
of its own, so it is read at ``--fps``.

When the camera is unplugged or the stream ends, the reader logs one clear line,
releases the source and reopens it every RETRY_S (a file then plays again from the
start). Meanwhile nothing is published: subscribers see frames stop, never an old
frame presented as fresh.

With ``--inline-vision`` the camera process runs vision on each frame it publishes
(as ssl-vision does) and puts ``field/poses`` on the bus before the frame, which the
console and the recorder still get (services/vision/service.py, docs/latency.md).
"""
from __future__ import annotations

import argparse
import contextlib
import logging
import threading
import time
from typing import Callable

import cv2
import numpy as np

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments, resolve_mode
from fieldnav.core.lifecycle import setup_logging, stop_event_on_signals
from fieldnav.core.messages import CameraFrame
from fieldnav.core.tomlfields import FieldError
from fieldnav.services.vision.service import add_vision_arguments, open_inline_vision, vision_setup

RETRY_S = 1.0        # a closed or failed source is reopened this often
WAIT_PERIOD_S = 0.1  # how often the publishing loop looks at the stop request
MIN_SPACING_FRACTION = 0.9  # of the frame period between two publications (jitter allowance)
LIVE_PREFIXES = ("rtsp://", "rtmp://", "http://", "https://", "udp://", "tcp://")


def parse_source(text: str) -> int | str:
    """A device index for an integer, else a file path or URL as given."""
    return int(text) if text.strip().isdigit() else text


def is_live(source: int | str) -> bool:
    """Devices and network streams deliver frames in real time; files do not."""
    return isinstance(source, int) or source.lower().startswith(LIVE_PREFIXES)


def as_bgr8(frame: np.ndarray) -> np.ndarray:
    if frame.ndim == 2:
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    if frame.shape[2] == 4:
        return cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
    return frame


class CameraSource:
    """An OpenCV capture that reopens itself after a failure, at most every retry_s."""

    def __init__(self, source: int | str, log: logging.Logger, *, retry_s: float = RETRY_S,
                 clock: Callable[[], float] = time.monotonic,
                 open_capture: Callable[[int | str], cv2.VideoCapture] = cv2.VideoCapture):
        self.source = source
        self.log = log
        self.retry_s = retry_s
        self._clock = clock
        self._open_capture = open_capture
        self._capture: cv2.VideoCapture | None = None
        self._next_try = clock()
        self.failures = 0

    @property
    def is_open(self) -> bool:
        return self._capture is not None

    def seconds_until_retry(self) -> float:
        return max(0.0, self._next_try - self._clock())

    def read(self) -> np.ndarray | None:
        """The next frame, or None when the source is closed, failed or ended."""
        if self._capture is None:
            if self._clock() < self._next_try:
                return None
            capture = self._open_capture(self.source)
            if not capture.isOpened():
                capture.release()
                self._fail(f"camera source {self.source!r}: cannot open; retrying every {self.retry_s:g} s")
                return None
            self._capture = capture
            self.log.info("camera source %r: open", self.source)
        ok, frame = self._capture.read()
        if not ok or frame is None:
            self._capture.release()
            self._capture = None
            self._fail(f"camera source {self.source!r}: no frame (camera unplugged or stream ended); "
                       f"reopening in {self.retry_s:g} s")
            return None
        return as_bgr8(frame)

    def _fail(self, message: str) -> None:
        self.failures += 1
        self._next_try = self._clock() + self.retry_s
        self.log.warning("%s", message)

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None


class NewestFrame:
    """The newest frame with its stamp and a counter, shared by reader and publisher."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._frame: tuple[int, int, np.ndarray] | None = None  # (number, stamp_ns, image)
        self._number = 0
        self.arrived = threading.Event()

    def put(self, stamp_ns: int, image: np.ndarray) -> None:
        with self._lock:
            self._number += 1
            self._frame = (self._number, stamp_ns, image)
        self.arrived.set()

    def newer_than(self, number: int) -> tuple[int, int, np.ndarray] | None:
        with self._lock:
            self.arrived.clear()
            if self._frame is None or self._frame[0] <= number:
                return None
            return self._frame


def read_frames(source: CameraSource, newest: NewestFrame, stop: threading.Event, file_period_s: float | None) -> None:
    """Reader thread: frames into ``newest`` until stop; a file is paced at file_period_s."""
    next_read = time.monotonic()
    while not stop.is_set():
        image = source.read()
        if image is None:
            stop.wait(max(0.01, source.seconds_until_retry()))
            continue
        newest.put(time.time_ns(), image)
        if file_period_s:
            # A steady schedule; after a pause (a reopen, a stall) restart it from now
            # rather than bursting frames to catch up.
            now = time.monotonic()
            next_read = next_read + file_period_s if next_read + file_period_s > now else now + file_period_s
            stop.wait(next_read - now)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav camera", description=__doc__.splitlines()[0])
    parser.add_argument("--source", required=True, help="device index (0), video file, or stream URL")
    parser.add_argument("--cam", default="cam0", help="camera name in the key camera/<cam>/frame (default: %(default)s)")
    parser.add_argument("--fps", type=float, default=10.0, help="frames published per second (default 10)")
    parser.add_argument("--mm-per-px", type=float, default=0.0,
                        help="known orthographic scale to pass to vision (default 0: unknown)")
    parser.add_argument("--inline-vision", action="store_true",
                        help="run vision on each frame in this process and publish field/poses first")
    parser.add_argument("--config", help="with --inline-vision: vision configuration file (default: the packaged one)")
    add_vision_arguments(parser)
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging("camera")
    if args.fps <= 0 or args.mm_per_px < 0:
        log.error("--fps must be > 0 and --mm-per-px >= 0 (got %g and %g)", args.fps, args.mm_per_px)
        return 2
    try:
        setup = vision_setup(args) if args.inline_vision else None
    except FieldError as exc:
        log.error("%s", exc)
        return 2
    cv2.setNumThreads(1)
    source_spec = parse_source(args.source)
    source = CameraSource(source_spec, log)
    newest = NewestFrame()
    stop = stop_event_on_signals()
    period_s = 1.0 / args.fps
    reader = threading.Thread(target=read_frames, name="camera-reader", daemon=True,
                              args=(source, newest, stop, None if is_live(source_spec) else period_s))
    with Bus("camera", BusOptions.from_args(args)) as bus, \
            (open_inline_vision(setup, args.cam, BusOptions.from_args(args), log) if setup
             else contextlib.nullcontext()) as vision:
        frames = bus.publisher(bus.keys.frame(args.cam))
        log.info("publishing %r at %g fps onto %s", args.source, args.fps, frames.key)
        reader.start()
        published = 0
        last_put = -float("inf")
        while not stop.is_set():
            if not newest.arrived.wait(WAIT_PERIOD_S):
                continue
            # Live sources may be faster than --fps: hold the newest until its time comes.
            stop.wait(max(0.0, last_put + MIN_SPACING_FRACTION * period_s - time.monotonic()))
            latest = newest.newer_than(published)
            if latest is None:
                continue
            published, stamp_ns, image = latest
            last_put = time.monotonic()
            seq = frames.next_seq()
            if vision is not None:   # the poses go out first; the frame's encoding waits for them
                vision.take_config_changes()
                vision.publish(frames.key, image, frame_seq=seq, stamp_ns=stamp_ns, cam=args.cam,
                               mm_per_px=args.mm_per_px, received_ns=time.time_ns())
            if frames.has_subscribers():   # nobody to receive it (vision inline, no console): not encoded
                frames.put(CameraFrame(seq=seq, stamp_ns=stamp_ns, cam=args.cam,
                                       width=image.shape[1], height=image.shape[0],
                                       data=memoryview(np.ascontiguousarray(image)).cast("B"),
                                       mm_per_px=args.mm_per_px))
        reader.join(timeout=2.0)
    source.close()
    log.info("stopped after %d frames (%d source failures)", frames.seq, source.failures)
    return 0
