"""The console's Capture menu (thesis 3.6.1.2): snapshot, motion history, movie, variable log.

Files land in the console's run folder with a time in their names, written by the run
folder's own writers (fieldnav/runfolder/): the movie by MovieWriter, the motion history
by render_motion_history, the variable log with trace.csv's columns. Called from the
render thread (frames) and from Zenoh's threads (traces), and from worker threads of
the web side (start/stop): one lock keeps them apart.
"""
from __future__ import annotations

import csv
import math
import re
import threading
import time
from collections import deque
from pathlib import Path

import cv2
import numpy as np

from fieldnav.core.messages import CameraFrame, ControllerTrace
from fieldnav.runfolder.motion_history import PathSample, render_motion_history
from fieldnav.runfolder.movie import MovieWriter
from fieldnav.runfolder.recorder import TRACE_COLUMNS

HISTORY_SAMPLES = 6000        # per robot: 10 minutes of poses at 10 fps
HISTORY_MARK_PERIOD_S = 1.0   # one dot a second on the motion history (the thesis's images)
SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def _stamp() -> str:
    return time.strftime("%Y%m%d-%H%M%S") + f"-{int(time.time() * 1000) % 1000:03d}"


class Capture:
    def __init__(self, folder: Path, fps: float) -> None:
        self.folder = folder
        self.fps = fps
        self._lock = threading.Lock()
        self._last: tuple[np.ndarray, CameraFrame] | None = None     # newest annotated frame
        self._first: tuple[np.ndarray, float] | None = None          # first raw frame and its scale
        self._paths: dict[int, deque] = {}
        self._goal: tuple[float, float, float] | None = None
        self._movie: MovieWriter | None = None
        self._log = None
        self._log_writer = None
        self._log_path: Path | None = None

    # -- feeding --------------------------------------------------------------------

    def add_frame(self, cam: str, image: np.ndarray, frame: CameraFrame, raw: np.ndarray | None) -> None:
        with self._lock:
            self._last = (image, frame)
            if self._first is None and raw is not None and frame.mm_per_px > 0:
                self._first = (raw.copy(), frame.mm_per_px)
            if self._movie is not None:
                self._movie.write(image.copy())

    def add_pose(self, robot_id: int, t_s: float, x_mm: float, y_mm: float, theta_rad: float) -> None:
        with self._lock:
            path = self._paths.setdefault(robot_id, deque(maxlen=HISTORY_SAMPLES))
            path.append(PathSample(t_s, x_mm, y_mm, theta_rad))

    def set_goal(self, x_mm: float, y_mm: float, radius_mm: float) -> None:
        self._goal = (x_mm, y_mm, radius_mm)

    def add_trace(self, t_s: float, trace: ControllerTrace) -> None:
        with self._lock:
            if self._log_writer is None:
                return
            point = trace.obs_point_mm
            x, y = (point[0], point[1]) if point is not None and len(point) == 2 else ("", "")
            self._log_writer.writerow([t_s] + [getattr(trace, f) for f in TRACE_COLUMNS[1:-2]] + [x, y])
            self._log.flush()

    # -- the operator's requests -------------------------------------------------------

    def _path(self, stem: str, ext: str) -> Path:
        self.folder.mkdir(parents=True, exist_ok=True)
        return self.folder / f"{stem}-{_stamp()}{ext}"

    def snapshot(self) -> Path:
        with self._lock:
            last = self._last
        if last is None:
            raise LookupError("no camera frame yet")
        path = self._path("snapshot", ".png")
        if not cv2.imwrite(str(path), last[0]):
            raise OSError(f"{path}: cannot write the snapshot")
        return path

    def motion_history(self) -> Path:
        with self._lock:
            first = self._first
            paths = {rid: list(p) for rid, p in self._paths.items()}
        if first is None:
            raise LookupError("no camera frame with a known scale yet")
        if not any(paths.values()):
            raise LookupError("no robot seen yet")
        image = first[0]
        goal = self._goal
        for rid, samples in sorted(paths.items()):
            image = render_motion_history(image, first[1], samples, sample_period_s=HISTORY_MARK_PERIOD_S,
                                          goal_mm=goal[:2] if goal else None, goal_radius_mm=goal[2] if goal else 0.0,
                                          source=f"robot {rid}, poses seen")
        path = self._path("motion_history", ".png")
        if not cv2.imwrite(str(path), image):
            raise OSError(f"{path}: cannot write the motion history")
        return path

    def movie_start(self) -> Path:
        with self._lock:
            if self._movie is not None:
                return self._movie.path
            if self._last is None:
                raise LookupError("no camera frame yet")
            image = self._last[0]
            self.folder.mkdir(parents=True, exist_ok=True)
            self._movie = MovieWriter(self.folder / f"movie-{_stamp()}", (image.shape[1], image.shape[0]), self.fps)
            return self._movie.path

    def movie_stop(self) -> Path | None:
        with self._lock:
            movie, self._movie = self._movie, None
        if movie is None:
            return None
        movie.close()
        return movie.path

    def log_start(self) -> Path:
        with self._lock:
            if self._log_path is not None:
                return self._log_path
            self._log_path = self._path("variables", ".csv")
            self._log = self._log_path.open("w", newline="")
            self._log_writer = csv.writer(self._log)
            self._log_writer.writerow(TRACE_COLUMNS)
            self._log.flush()
            return self._log_path

    def log_stop(self) -> Path | None:
        with self._lock:
            path, log = self._log_path, self._log
            self._log = self._log_writer = self._log_path = None
        if log is not None:
            log.close()
        return path

    def recording(self) -> dict:
        return {"movie": self._movie.path.name if self._movie else None,
                "log": self._log_path.name if self._log_path else None}

    def close(self) -> None:
        self.movie_stop()
        self.log_stop()

    def files(self) -> list[dict]:
        if not self.folder.is_dir():
            return []
        return [{"name": p.name, "bytes": p.stat().st_size}
                for p in sorted(self.folder.iterdir(), key=lambda p: p.stat().st_mtime, reverse=True)
                if p.is_file() and SAFE_NAME.match(p.name) and p.name != "console.url"]

    def file(self, name: str) -> Path:
        """A file of the run folder by its bare name; LookupError for anything else."""
        if not SAFE_NAME.match(name) or not (self.folder / name).is_file():
            raise LookupError(f"no file {name!r} in {self.folder}")
        return self.folder / name


def finite(value: float) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)
