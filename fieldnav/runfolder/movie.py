"""The run's movie, encoded on a background thread (thesis 3.6.1.2: "capture AVI movies").

Motion-JPEG in an AVI container: opencv-python-headless on Linux ships an FFmpeg
that writes it, every frame is a key frame (a movie cut short by a crash still
decodes up to its last frame, and text drawn on frames stays crisp), and the
thesis's GUI also captured AVI. MPEG-4 part 2 in .mp4 is the fallback when MJPG
cannot be opened.

Encoding a 640x480 frame costs ~2-3 ms; OpenCV releases the GIL while it
encodes, so doing it on a thread overlaps it with the caller's next frame (a
lockstep runner) instead of adding to it. The queue is bounded, so a slow disk
slows the caller down rather than piling frames up in memory.
"""
from __future__ import annotations

import queue
import threading
from pathlib import Path

import cv2
import numpy as np

CODECS = (("MJPG", ".avi"), ("mp4v", ".mp4"))  # preferred first
QUEUE_FRAMES = 8      # frames waiting to be encoded before write() blocks
_CLOSE = None         # queue sentinel


class MovieWriter:
    """Frames of one size to stem + (".avi" | ".mp4"); close() before reading the file."""

    def __init__(self, stem: Path, size_px: tuple[int, int], fps: float) -> None:
        if not fps > 0:
            raise ValueError(f"movie fps must be positive, got {fps!r}")
        self.size_px = size_px  # width, height
        self.frames_written = 0
        self._error: BaseException | None = None
        self._writer = None
        for fourcc, ext in CODECS:
            path = stem.with_suffix(ext)
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), float(fps), size_px)
            if writer.isOpened():
                self.path, self.codec, self._writer = path, fourcc, writer
                break
            writer.release()
            path.unlink(missing_ok=True)
        if self._writer is None:
            raise OSError(f"{stem}: no video codec could be opened (tried {[c for c, _ in CODECS]})")
        self._queue: queue.Queue = queue.Queue(maxsize=QUEUE_FRAMES)
        self._thread = threading.Thread(target=self._encode, name=f"movie:{self.path.name}", daemon=True)
        self._thread.start()
        self._closed = False

    def _encode(self) -> None:
        while True:
            frame = self._queue.get()
            if frame is _CLOSE:
                return
            if self._error is not None:
                continue  # keep draining so that write() never blocks forever
            try:
                self._writer.write(frame)
                self.frames_written += 1
            except BaseException as error:  # reported to the caller by write()/close()
                self._error = error

    def write(self, frame: np.ndarray) -> None:
        """Queue one BGR uint8 frame; the writer keeps the array, so do not modify it after."""
        if self._closed:
            raise RuntimeError(f"{self.path}: movie already closed")
        if self._error is not None:
            raise OSError(f"{self.path}: encoding failed: {self._error}")
        height, width = frame.shape[:2]
        if (width, height) != self.size_px or frame.ndim != 3 or frame.dtype != np.uint8:
            raise ValueError(f"{self.path}: frame is {width}x{height} {frame.dtype} with shape "
                             f"{frame.shape}, the movie takes {self.size_px[0]}x{self.size_px[1]} BGR uint8")
        self._queue.put(frame)

    def close(self) -> int:
        """Finish encoding, close the file; returns the number of frames written."""
        if self._closed:
            return self.frames_written
        self._closed = True
        self._queue.put(_CLOSE)
        self._thread.join()
        self._writer.release()
        if self._error is not None:
            raise OSError(f"{self.path}: encoding failed: {self._error}")
        return self.frames_written
