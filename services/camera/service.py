"""``fieldnav camera``: a real camera, a video file or a stream, onto ``camera/<cam>/frame``.

``--source`` is an OpenCV VideoCapture source: a device index (``0``), a video file,
or a stream URL (``rtsp://…``, ``http://…``). A reader thread takes frames as the
source delivers them and keeps only the newest, stamped with the wall-clock time it
arrived (the capture time as far as this process can know it); the publishing loop
sends each new frame at most once, and with ``--fps`` at most that many a second (a
faster source has frames skipped, newest kept).

A video file plays at its own frame rate (the one written in the file, or
FALLBACK_FILE_FPS when it names none), once: at its end the service says "end of
file" and exits 0. With ``--loop`` it plays again from the start at once.

A camera unplugged or a stream that stops is a failure: the reader logs one clear
line, releases the source and reopens it every RETRY_S. Meanwhile nothing is
published: subscribers see frames stop, never an old frame presented as fresh.

It answers ``camera/<cam>/control`` (camera/switch.py): stop (nothing published; a
device or stream is released, a file keeps its place), start, and a new source,
opened before the old one is let go, so a source that cannot be opened ("no such
device 7", "file not found: …") is refused and the old one stays in use.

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
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from fieldnav.core.bus import Bus, BusOptions, add_bus_arguments, resolve_mode
from fieldnav.core.control import declare_answering_queryable
from fieldnav.core.lifecycle import setup_logging, stop_event_on_signals
from fieldnav.core.messages import CameraControl, CameraFrame
from fieldnav.core.tomlfields import FieldError
from fieldnav.services.camera.switch import EMULATED, CameraSwitch
from fieldnav.services.vision.service import add_vision_arguments, open_inline_vision, vision_setup

RETRY_S = 1.0        # a closed or failed source is reopened this often
WAIT_PERIOD_S = 0.1  # how often the publishing loop looks at the stop request
MIN_SPACING_FRACTION = 0.9  # of the frame period between two publications (jitter allowance)
LIVE_PREFIXES = ("rtsp://", "rtmp://", "http://", "https://", "udp://", "tcp://")
FALLBACK_FILE_FPS = 10.0    # frames per second of a file that does not say its rate
MAX_FILE_FPS = 1000.0       # a rate above this in a file's header is garbage, not a rate
STREAM_OPEN_TIMEOUT_MS = 5000   # a URL that does not answer is refused after this


def parse_source(text: str) -> int | str:
    """A device index for an integer, else a file path or URL as given."""
    return int(text) if text.strip().isdigit() else text


def is_live(source: int | str) -> bool:
    """Devices and network streams deliver frames in real time; files do not."""
    return isinstance(source, int) or source.lower().startswith(LIVE_PREFIXES)


def open_capture(source: int | str) -> cv2.VideoCapture:
    """An OpenCV capture; a stream URL gives up after STREAM_OPEN_TIMEOUT_MS instead of hanging."""
    if isinstance(source, str) and is_live(source):
        return cv2.VideoCapture(source, cv2.CAP_ANY, [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, STREAM_OPEN_TIMEOUT_MS])
    return cv2.VideoCapture(source)


def file_period_s(capture: cv2.VideoCapture) -> float:
    """Seconds between a video file's frames at its own rate."""
    fps = capture.get(cv2.CAP_PROP_FPS)
    return 1.0 / (fps if 0.0 < fps <= MAX_FILE_FPS else FALLBACK_FILE_FPS)


def missing_file(source: int | str) -> bool:
    """A file source that is not there (``%`` marks an image sequence, which OpenCV expands)."""
    return not is_live(source) and "%" not in source and not Path(source).is_file()


def as_bgr8(frame: np.ndarray) -> np.ndarray:
    if frame.ndim == 2:
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    if frame.shape[2] == 4:
        return cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
    return frame


class CameraSource:
    """An OpenCV capture that reopens itself after a failure, at most every retry_s; a file
    plays once (``ended`` afterwards) or, with ``loop``, again and again. Thread-safe:
    ``read`` runs on the reader thread, ``switch`` and ``set_running`` on Zenoh's."""

    def __init__(self, source: int | str, log: logging.Logger, *, retry_s: float = RETRY_S,
                 clock: Callable[[], float] = time.monotonic,
                 open_capture: Callable[[int | str], cv2.VideoCapture] = open_capture, loop: bool = False):
        self.source = source
        self.log = log
        self.retry_s = retry_s
        self.loop = loop
        self._clock = clock
        self._open_capture = open_capture
        self._capture: cv2.VideoCapture | None = None
        self._next_try = clock()
        self._lock = threading.Lock()
        self.failures = 0
        self.running = True
        self.ended = False          # a file played to its end, without loop
        self.frames_read = 0        # in the current pass of the source
        self.passes = 0             # ends of a looped file
        self.period_s: float | None = None   # a file's own frame period; None for a live source

    @property
    def is_open(self) -> bool:
        return self._capture is not None

    def seconds_until_retry(self) -> float:
        return max(0.0, self._next_try - self._clock())

    def read(self) -> np.ndarray | None:
        """The next frame, or None when the source is stopped, closed, failed or ended."""
        with self._lock:
            if not self.running or self.ended:
                return None
            return self._read()

    def _read(self, again: bool = True) -> np.ndarray | None:
        if self._capture is None:
            if self._clock() < self._next_try:
                return None
            capture = self._open_capture(self.source)
            if not capture.isOpened():
                capture.release()
                self._fail(f"camera source {self.source!r}: cannot open; retrying every {self.retry_s:g} s")
                return None
            self._install(capture)
            (self.log.info if self.passes == 0 else self.log.debug)("camera source %r: open", self.source)
        ok, frame = self._capture.read()
        if not ok or frame is None:
            self._capture.release()
            self._capture = None
            if not is_live(self.source) and self.frames_read > 0:
                return self._end_of_file(again)
            self._fail(f"camera source {self.source!r}: no frame (camera unplugged or stream stopped); "
                       f"reopening in {self.retry_s:g} s")
            return None
        self.frames_read += 1
        return as_bgr8(frame)

    def _end_of_file(self, again: bool) -> np.ndarray | None:
        played = self.frames_read
        self.frames_read = 0
        if not self.loop:
            self.ended = True
            self.log.info("end of file %r: %d frames played", self.source, played)
            return None
        self.passes += 1
        # Said once, then quietly: a short clip looping would fill the log.
        (self.log.info if self.passes == 1 else self.log.debug)(
            "end of file %r after %d frames; playing it again (--loop)", self.source, played)
        self._next_try = self._clock()
        return self._read(again=False) if again else None

    def _install(self, capture: cv2.VideoCapture) -> None:
        self._capture = capture
        self.frames_read = 0
        self.period_s = None if is_live(self.source) else file_period_s(capture)

    def _fail(self, message: str) -> None:
        self.failures += 1
        self._next_try = self._clock() + self.retry_s
        self.log.warning("%s", message)

    def switch(self, text: str) -> str | None:
        """Re-open the capture on another source; None when done, else why not (old source kept)."""
        if text == EMULATED:
            return ("source 'emulated' refused: this is a camera process; the emulated camera is the "
                    "field-emu process (service = \"field-emu\" in the topology)")
        source = parse_source(text)
        if missing_file(source):
            return f"file not found: {source}"
        capture = self._open_capture(source)   # outside the lock: a stream may take seconds to answer
        if not capture.isOpened():
            capture.release()
            return (f"no such device {source}" if isinstance(source, int)
                    else f"cannot open {source!r}: not a video OpenCV can read, or nothing answers there")
        with self._lock:
            old, self.source = self._capture, source
            self._install(capture)
            self.ended = False
            self.passes = 0
        if old is not None:
            old.release()
        self.log.info("camera source switched to %r", source)
        return None

    def set_running(self, running: bool) -> None:
        """Stop or start reading; a stopped device or stream is released (a file keeps its place)."""
        with self._lock:
            self.running = running
            if not running and is_live(self.source) and self._capture is not None:
                self._capture.release()
                self._capture = None
                self._next_try = self._clock()   # reopened at once on start

    def close(self) -> None:
        with self._lock:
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


def read_frames(source: CameraSource, newest: NewestFrame, stop: threading.Event) -> None:
    """Reader thread: frames into ``newest`` until stop or a file's end; a file at its own rate."""
    next_read = time.monotonic()
    while not stop.is_set() and not source.ended:
        image = source.read()
        if image is None:
            stop.wait(WAIT_PERIOD_S if not source.running else max(0.01, source.seconds_until_retry()))
            continue
        newest.put(time.time_ns(), image)
        period_s = source.period_s
        if period_s:
            # A steady schedule; after a pause (a reopen, a stall, a stop) restart it from
            # now rather than bursting frames to catch up.
            now = time.monotonic()
            next_read = next_read + period_s if next_read + period_s > now else now + period_s
            stop.wait(next_read - now)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav camera", description=__doc__.splitlines()[0])
    parser.add_argument("--source", required=True, help="device index (0), video file, or stream URL")
    parser.add_argument("--cam", default="cam0", help="camera name in the key camera/<cam>/frame (default: %(default)s)")
    parser.add_argument("--fps", type=float, default=0.0,
                        help="frames published per second at most (default: every frame the source gives; "
                             "a file plays at its own rate either way)")
    parser.add_argument("--loop", action="store_true", help="play a video file again at its end (default: once)")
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
    if args.fps < 0 or args.mm_per_px < 0:
        log.error("--fps and --mm-per-px must be >= 0 (got %g and %g)", args.fps, args.mm_per_px)
        return 2
    source_spec = parse_source(args.source)
    if missing_file(source_spec):
        log.error("--source %s: file not found", args.source)
        return 2
    try:
        setup = vision_setup(args) if args.inline_vision else None
    except FieldError as exc:
        log.error("%s", exc)
        return 2
    cv2.setNumThreads(1)
    source = CameraSource(source_spec, log, loop=args.loop)
    newest = NewestFrame()
    stop = stop_event_on_signals()
    min_spacing_s = MIN_SPACING_FRACTION / args.fps if args.fps else 0.0
    reader = threading.Thread(target=read_frames, name="camera-reader", daemon=True, args=(source, newest, stop))
    with Bus("camera", BusOptions.from_args(args)) as bus, \
            (open_inline_vision(setup, args.cam, BusOptions.from_args(args), log) if setup
             else contextlib.nullcontext()) as vision:
        frames = bus.publisher(bus.keys.frame(args.cam))
        switch = CameraSwitch("camera", args.cam, args.source, source.switch, source.set_running)
        declare_answering_queryable(bus, bus.keys.camera_control(args.cam), CameraControl, switch.handle,
                                    switch.values)
        log.info("publishing %r onto %s%s", args.source, frames.key,
                 f" at {args.fps:g} fps at most" if args.fps else "")
        reader.start()
        published = 0
        last_put = -float("inf")
        while not stop.is_set():
            if not newest.arrived.wait(WAIT_PERIOD_S):
                if source.ended:
                    break
                continue
            # A source faster than --fps: hold the newest until its time comes.
            stop.wait(max(0.0, last_put + min_spacing_s - time.monotonic()))
            latest = newest.newer_than(published)
            if latest is None:
                continue
            published, stamp_ns, image = latest
            if not switch.running:     # read just before a stop: not shown after it
                continue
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
    ending = "at the end of file" if source.ended else "after"
    log.info("stopped %s: %d frames published (%d source failures)", ending, frames.seq, source.failures)
    return 0
