"""Everything a run leaves behind, in one folder (thesis 3.6.1.2 "Capture", chapter 4).

The thesis's GUI could "capture the motion history of robot, capture AVI movies
..., save the values of some variables (forces, orientations, and errors used in
the control algorithm) to text files for further processing"; chapter 4 shows
them as motion-history images and graphs (figures 4.15, 4.16). A RunRecorder
writes the same things for `fieldnav demo` and `fieldnav scenario run --out DIR`:

    motion_history.png   path on the first frame (motion_history.py); every robot's trail in a team
    movie.avi            every frame with the figure 3.17 overlay (annotate.py)
    trace.csv            one row per controller decision of any robot (robot_id column), flushed as it comes
    forces_goal.png      goal force components over time (fig 4.15)
    forces_obstacle.png  obstacle force components over time (fig 4.16)
    angles.png           theta_DTG, theta_OA, theta_ref and the arbitration weights
    wheels.png           V, VL, VR commanded (and measured, with ground truth)
                         (the four plots follow the first robot; each other robot of a team
                         gets its own, named ..._robot<ID>.png)
    summary.json         the caller's summary, written atomically

Times are whatever clock the caller passes (simulated seconds in a lockstep run).
The motion history uses the ground truth when there is any (emulated runs), else
the poses that came with the frames (real hardware has no ground truth).
"""
from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from fieldnav.core.messages import ControllerTrace
from fieldnav.runfolder import annotate
from fieldnav.runfolder.field_to_image import FieldToImage
from fieldnav.runfolder.motion_history import PathSample, render_motion_history
from fieldnav.runfolder.movie import MovieWriter
from fieldnav.runfolder.plots import Panel, Series, render_figure, write_png

MOTION_HISTORY_PNG = "motion_history.png"
MOVIE_STEM = "movie"  # + ".avi" (or ".mp4" where MJPG is unavailable)
TRACE_CSV = "trace.csv"
FORCES_GOAL_PNG = "forces_goal.png"
FORCES_OBSTACLE_PNG = "forces_obstacle.png"
ANGLES_PNG = "angles.png"
WHEELS_PNG = "wheels.png"
SUMMARY_JSON = "summary.json"

_TRACE_FIELDS = tuple(f for f in ControllerTrace.__struct_fields__ if f != "obs_point_mm")
TRACE_COLUMNS = ("t_s",) + _TRACE_FIELDS + ("obs_point_x_mm", "obs_point_y_mm")

# Plot colours that match the frame overlay, so G, O and TetaRef read the same everywhere.
_DTG_BGR = annotate.THETA_DTG_BGR
_OA_BGR = annotate.THETA_OA_BGR
_REF_BGR = annotate.THETA_REF_BGR
_LEFT_BGR = (178, 114, 0)
_RIGHT_BGR = (0, 94, 213)
_MEAN_BGR = (60, 60, 60)
# The other robots' trails in a team's motion history (the followed robot keeps PATH_BGR).
TEAM_TRAIL_BGR = ((40, 160, 40), (160, 40, 160), (0, 140, 255), (200, 160, 0), (40, 40, 200),
                  (120, 120, 0), (0, 200, 200), (200, 80, 80), (80, 80, 80), (150, 0, 255))


def _suffixed(filename: str, suffix: str) -> str:
    """forces_goal.png + _robot3 -> forces_goal_robot3.png"""
    stem, dot, ext = filename.rpartition(".")
    return f"{stem}{suffix}{dot}{ext}"


def _check_bgr(name: str, image: np.ndarray) -> None:
    if not (isinstance(image, np.ndarray) and image.ndim == 3 and image.shape[2] == 3
            and image.dtype == np.uint8 and image.shape[0] > 0 and image.shape[1] > 0):
        shape = getattr(image, "shape", None)
        dtype = getattr(image, "dtype", type(image).__name__)
        raise ValueError(f"{name}: expected an H×W×3 BGR uint8 image, got shape {shape} {dtype}")


def _json_safe(value):
    """The summary as strict JSON: non-finite floats become null, numpy scalars plain numbers."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Path):
        return str(value)
    return value


def write_json_atomically(path: Path, data: dict) -> Path:
    """Temp file in the same folder, fsync, rename: readers see the old file or the whole new one."""
    text = json.dumps(_json_safe(data), indent=2, sort_keys=True, allow_nan=False)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text + "\n")
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


class RunRecorder:
    """Collects one run's frames, traces and ground truth; finish() writes the folder.

    Use as ``with RunRecorder(...) as rec: ...; rec.finish(summary)``; leaving the
    block without finish() (an exception, Ctrl-C) still writes everything, with a
    summary that says the run was interrupted.
    """

    def __init__(self, folder: Path, first_frame: np.ndarray, mm_per_px: float, fps: float, *,
                 goal_mm: tuple[float, float] | None = None, goal_radius_mm: float = 0.0,
                 sensor_range_mm: float | None = None, sensor_half_angle_rad: float | None = None,
                 movie: bool = True, robot_id: int | None = None) -> None:
        _check_bgr("RunRecorder first_frame", first_frame)
        if not (isinstance(fps, (int, float)) and fps > 0 and math.isfinite(fps)):
            raise ValueError(f"RunRecorder fps: expected a positive number, got {fps!r}")
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.first_frame = first_frame.copy()
        self.mapping = FieldToImage(first_frame.shape[1], first_frame.shape[0], float(mm_per_px))
        self.fps = float(fps)
        self.goal_mm = goal_mm
        self.goal_radius_mm = goal_radius_mm
        self.sensor_range_mm = sensor_range_mm
        self.sensor_half_angle_rad = sensor_half_angle_rad
        self._movie_wanted = movie
        self._movie: MovieWriter | None = None
        self._traces: list[tuple[float, ControllerTrace]] = []
        self._truth: list[tuple[float, float, float, float, float, float, float, bool]] = []
        self._first_truth_id: int | None = robot_id   # the robot followed (None: the first one given)
        self._other_truth: dict[int, list[tuple]] = {}   # the rest of a team, by robot id
        self._seen_poses: list[PathSample] = []
        self._result: dict[str, Path] | None = None
        self._csv_file = open(self.folder / TRACE_CSV, "w", newline="", encoding="utf-8")
        self._csv = csv.writer(self._csv_file)
        self._csv.writerow(TRACE_COLUMNS)
        self._csv_file.flush()

    # -- collecting ---------------------------------------------------------------

    def _check_open(self, what: str) -> None:
        if self._result is not None:
            raise RuntimeError(f"RunRecorder.{what}: the run folder {self.folder} is already finished")

    def add_frame(self, image: np.ndarray, t_s: float,
                  pose: tuple[float, float, float] | None,
                  trace: ControllerTrace | None) -> None:
        """Annotate a copy of the frame (figure 3.17) and append it to the movie."""
        self._check_open("add_frame")
        _check_bgr("RunRecorder.add_frame image", image)
        if pose is not None:
            if len(pose) != 3:
                raise ValueError(f"RunRecorder.add_frame pose: expected (x_mm, y_mm, theta_rad), got {pose!r}")
            self._seen_poses.append(PathSample(float(t_s), *map(float, pose)))
        if not self._movie_wanted:
            return
        if self._movie is None:
            self._movie = MovieWriter(self.folder / MOVIE_STEM, (image.shape[1], image.shape[0]), self.fps)
        frame = annotate.draw_controller_overlay(image.copy(), self.mapping, pose, trace, t_s=t_s,
                                                 sensor_range_mm=self.sensor_range_mm,
                                                 sensor_half_angle_rad=self.sensor_half_angle_rad)
        self._movie.write(frame)

    def add_truth(self, t_s: float, x_mm: float, y_mm: float, theta_rad: float,
                  vl_mm_s: float, vr_mm_s: float, clearance_mm: float, collided: bool,
                  robot_id: int | None = None) -> None:
        """One ground-truth sample (emulator): the path of the motion history. In a team,
        ``robot_id`` says whose; the first id given is the robot the history and plots follow."""
        self._check_open("add_truth")
        if robot_id is None:
            robot_id = self._first_truth_id if self._first_truth_id is not None else 0
        if self._first_truth_id is None:
            self._first_truth_id = robot_id
        row = (float(t_s), float(x_mm), float(y_mm), float(theta_rad),
               float(vl_mm_s), float(vr_mm_s), float(clearance_mm), bool(collided))
        (self._truth if robot_id == self._first_truth_id else self._other_truth.setdefault(robot_id, [])).append(row)

    def add_trace(self, t_s: float, trace: ControllerTrace) -> None:
        """One row of trace.csv, flushed at once so an interrupted run keeps its log."""
        self._check_open("add_trace")
        point = trace.obs_point_mm
        if point is not None and len(point) != 2:
            raise ValueError(f"ControllerTrace.obs_point_mm: expected [x_mm, y_mm], got {point!r}")
        x, y = (point[0], point[1]) if point is not None else ("", "")
        self._csv.writerow([t_s] + [getattr(trace, f) for f in _TRACE_FIELDS] + [x, y])
        self._csv_file.flush()
        self._traces.append((float(t_s), trace))

    # -- writing ------------------------------------------------------------------

    def _path_samples(self) -> tuple[list[PathSample], str]:
        if self._truth:
            return [PathSample(t, x, y, th, c, hit) for t, x, y, th, _, _, c, hit in self._truth], "ground truth"
        return self._seen_poses, "vision poses"

    def _trace_ids(self) -> list[int]:
        """The traced robots: the first one followed first, then the others by id."""
        ids = sorted({trace.robot_id for _, trace in self._traces})
        if self._first_truth_id in ids:
            ids.remove(self._first_truth_id)
            ids.insert(0, self._first_truth_id)
        return ids

    def _trace_columns(self, robot_id: int | None = None) -> tuple[dict[str, np.ndarray], str]:
        """Per-field arrays for the plots, from one robot (default: the first one traced)."""
        robot_ids = self._trace_ids()
        if robot_id is None and robot_ids:
            robot_id = robot_ids[0]
        chosen = [(t, tr) for t, tr in self._traces if tr.robot_id == robot_id] if robot_ids else []
        columns = {"t_s": np.array([t for t, _ in chosen], dtype=float)}
        for name in ("goal_fr", "goal_ftheta", "obs_fr", "obs_ftheta", "goal_dist_mm", "obs_dist_mm",
                     "theta_dtg_rad", "theta_oa_rad", "theta_ref_rad", "weight_oa", "weight_gtr",
                     "v_mm_s", "vl_mm_s", "vr_mm_s"):
            columns[name] = np.array([getattr(tr, name) for _, tr in chosen], dtype=float)
        if not robot_ids:
            who = "no controller trace"
        elif len(robot_ids) == 1:
            who = f"robot {robot_id}"
        else:
            who = f"robot {robot_id} of {len(robot_ids)}"
        return columns, who

    def _truth_of(self, robot_id: int | None) -> list[tuple]:
        if robot_id is None or robot_id == self._first_truth_id or self._first_truth_id is None:
            return self._truth
        return self._other_truth.get(robot_id, [])

    def _all_plots(self) -> dict[str, Path]:
        """The first robot's plots under the plain names, every other traced robot's with _robot<ID>."""
        ids = self._trace_ids()
        written = self._plots(ids[0] if ids else None)
        for robot_id in ids[1:]:
            written.update(self._plots(robot_id, f"_robot{robot_id}"))
        return written

    def _plots(self, robot_id: int | None = None, suffix: str = "") -> dict[str, Path]:
        c, who = self._trace_columns(robot_id)
        t = c["t_s"]
        truth = np.array([row[:7] for row in self._truth_of(robot_id)], dtype=float).reshape(-1, 7)
        t_truth = truth[:, 0]
        time_label = "time (s)"
        written = {}

        figure = render_figure([
            Panel((Series("F_r (along heading)", t, c["goal_fr"]),
                   Series("F_theta (across heading)", t, c["goal_ftheta"])),
                  "force (model units)", title="goal force components"),
            Panel((Series("distance to goal", t, c["goal_dist_mm"], _MEAN_BGR),),
                  "distance (mm)"),
        ], title=f"Attractive force from the goal, {who} (thesis fig. 4.15)", x_label=time_label)
        written["forces_goal" + suffix] = write_png(self.folder / _suffixed(FORCES_GOAL_PNG, suffix), figure)

        distance_series = [Series("distance to obstacle (controller)", t, c["obs_dist_mm"], _OA_BGR)]
        if len(truth):
            distance_series.append(Series("clearance (ground truth)", t_truth, truth[:, 6], _MEAN_BGR))
        figure = render_figure([
            Panel((Series("F_r (along heading)", t, c["obs_fr"]),
                   Series("F_theta (across heading)", t, c["obs_ftheta"])),
                  "force (model units)", title="obstacle force components"),
            Panel(tuple(distance_series), "distance (mm)"),
        ], title=f"Repulsive force from the obstacles, {who} (thesis fig. 4.16)", x_label=time_label)
        written["forces_obstacle" + suffix] = write_png(self.folder / _suffixed(FORCES_OBSTACLE_PNG, suffix), figure)

        figure = render_figure([
            Panel((Series("G (theta_DTG)", t, np.degrees(c["theta_dtg_rad"]), _DTG_BGR),
                   Series("O (theta_OA)", t, np.degrees(c["theta_oa_rad"]), _OA_BGR),
                   Series("TetaRef (theta_ref)", t, np.degrees(c["theta_ref_rad"]), _REF_BGR)),
                  "angle from heading (deg)", title="reference orientations"),
            Panel((Series("OA", t, c["weight_oa"], _OA_BGR), Series("GTr", t, c["weight_gtr"], _DTG_BGR)),
                  "weight", y_range=(-0.05, 1.05), title="behaviour arbitration weights"),
        ], title=f"Orientations and arbitration, {who} (thesis 2.4-2.5)", x_label=time_label)
        written["angles" + suffix] = write_png(self.folder / _suffixed(ANGLES_PNG, suffix), figure)

        panels = [Panel((Series("VL", t, c["vl_mm_s"], _LEFT_BGR), Series("VR", t, c["vr_mm_s"], _RIGHT_BGR),
                         Series("V", t, c["v_mm_s"], _MEAN_BGR)),
                        "speed (mm/s)", title="commanded (controller references)")]
        if len(truth):
            panels.append(Panel((Series("VL", t_truth, truth[:, 4], _LEFT_BGR),
                                 Series("VR", t_truth, truth[:, 5], _RIGHT_BGR),
                                 Series("V", t_truth, (truth[:, 4] + truth[:, 5]) / 2, _MEAN_BGR)),
                                "speed (mm/s)", title="measured (ground truth)"))
        figure = render_figure(panels, title=f"Wheel velocities, {who}", x_label=time_label, shared_y=True)
        written["wheels" + suffix] = write_png(self.folder / _suffixed(WHEELS_PNG, suffix), figure)
        return written

    def finish(self, summary: dict) -> dict[str, Path]:
        """Close the movie and the log, write images, plots and summary.json; returns their paths.

        Calling it again returns the same paths without writing anything.
        """
        if self._result is not None:
            return self._result
        if not isinstance(summary, dict):
            raise ValueError(f"RunRecorder.finish summary: expected a dict, got {type(summary).__name__}")
        written: dict[str, Path] = {}
        try:
            self._csv_file.close()
            written["trace"] = self.folder / TRACE_CSV
            if self._movie is not None:
                self._movie.close()
                written["movie"] = self._movie.path
            samples, source = self._path_samples()
            goal = self.goal_mm if self.goal_mm is not None else summary.get("goal_mm")
            background = self._team_trails(self.first_frame.copy())
            history = render_motion_history(background, self.mapping.mm_per_px, samples,
                                            sample_period_s=1.0 / self.fps, goal_mm=goal,
                                            goal_radius_mm=self.goal_radius_mm, source=source)
            written["motion_history"] = write_png(self.folder / MOTION_HISTORY_PNG, history)
            written.update(self._all_plots())
            written["summary"] = write_json_atomically(self.folder / SUMMARY_JSON, summary)
        finally:
            self._result = written
        return written

    def _team_trails(self, image: np.ndarray) -> np.ndarray:
        """The other robots' trails (ground truth), each in its own colour with its id at the end;
        the followed robot's path, marks and summary strip are drawn over them."""
        for k, (robot_id, rows) in enumerate(sorted(self._other_truth.items())):
            xy = np.array([(r[1], r[2]) for r in rows if math.isfinite(r[1]) and math.isfinite(r[2])],
                          dtype=float).reshape(-1, 2)
            if len(xy) < 2:
                continue
            colour = TEAM_TRAIL_BGR[k % len(TEAM_TRAIL_BGR)]
            uv = np.round(self.mapping.pixels(xy)).astype(np.int32)
            cv2.polylines(image, [uv], False, colour, 1, cv2.LINE_AA)
            cv2.circle(image, tuple(int(v) for v in uv[0]), 4, colour, 1, cv2.LINE_AA)
            cv2.circle(image, tuple(int(v) for v in uv[-1]), 4, colour, -1, cv2.LINE_AA)
            cv2.putText(image, str(robot_id), (int(uv[-1][0]) + 6, int(uv[-1][1]) - 6),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)
        return image

    @property
    def frames_written(self) -> int:
        return self._movie.frames_written if self._movie is not None else 0

    def __enter__(self) -> "RunRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._result is None:
            if exc_type is None:
                self.finish({"finished": True, "note": "finish() was not called"})
            else:
                self.finish({"finished": False, "interrupted_by": f"{exc_type.__name__}: {exc}"})
