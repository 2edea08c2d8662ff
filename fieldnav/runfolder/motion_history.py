"""The motion-history image of a run (thesis 3.6.1.2 and chapter 4).

"The images are taken at the beginning of the experiment and the center of the
robot is marked on the image at each sampling time, thus obtaining the motion
history of the robot" (thesis 4.1). On top of the first frame this draws the path
as a thin line, a dot at each sampling time (the vision period, 100 ms in the
thesis), the start and end poses with their headings, the goal, and every place
where a collision began (a red cross; the path is red while in contact).
A strip at the bottom gives duration, samples, path length, minimum clearance and
the number of collisions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from fieldnav.runfolder.field_to_image import DRAW_SHIFT, FieldToImage, fixed_length, fixed_point
from fieldnav.runfolder.text_box import TextLine, draw_text_block

PATH_BGR = (200, 90, 0)
SAMPLE_BGR = (150, 50, 0)
COLLISION_BGR = (20, 20, 230)
START_BGR = (40, 150, 40)
END_BGR = (20, 20, 20)
GOAL_BGR = (0, 140, 210)
HALO_BGR = (255, 255, 255)
TEXT_BGR = (235, 235, 235)
TEXT_COLLISION_BGR = (90, 90, 255)

SAMPLE_DOT_RADIUS_PX = 1.8
POSE_RING_RADIUS_PX = 9.0
HEADING_ARROW_PX = 26.0
COLLISION_CROSS_PX = 7.0
GOAL_MIN_RADIUS_PX = 6.0
LABEL_OFFSET_PX = 12
LABEL_FONT = cv2.FONT_HERSHEY_SIMPLEX
LABEL_FONT_SCALE = 0.5


@dataclass(frozen=True)
class PathSample:
    t_s: float
    x_mm: float
    y_mm: float
    theta_rad: float
    clearance_mm: float = math.inf
    collided: bool = False


def sampling_indices(times_s: np.ndarray, period_s: float) -> np.ndarray:
    """Index of the first sample in each sampling period, so that truth recorded faster
    than the camera still gets one dot per camera sample, as in the thesis's images."""
    if times_s.size == 0:
        return np.zeros(0, dtype=int)
    if not period_s > 0:
        return np.arange(times_s.size)
    slot = np.floor((times_s - times_s[0]) / period_s + 1e-6)
    _, first = np.unique(slot, return_index=True)
    return np.sort(first)


def path_length_mm(xy_mm: np.ndarray) -> float:
    if len(xy_mm) < 2:
        return 0.0
    return float(np.hypot(*np.diff(xy_mm, axis=0).T).sum())


def collision_onsets(collided: np.ndarray) -> np.ndarray:
    """Indices where contact begins (a run of collided samples counts once)."""
    previous = np.concatenate(([False], collided[:-1]))
    return np.flatnonzero(collided & ~previous)


def _pose_marker(image: np.ndarray, mapping: FieldToImage, sample: PathSample,
                 color: tuple[int, int, int], label: str) -> None:
    u, v = mapping.pixel(sample.x_mm, sample.y_mm)
    c = fixed_point(u, v)
    cv2.circle(image, c, fixed_length(POSE_RING_RADIUS_PX), HALO_BGR, 4, cv2.LINE_AA, DRAW_SHIFT)
    cv2.circle(image, c, fixed_length(POSE_RING_RADIUS_PX), color, 2, cv2.LINE_AA, DRAW_SHIFT)
    if math.isfinite(sample.theta_rad):
        du, dv = FieldToImage.direction(sample.theta_rad)
        tip = fixed_point(u + du * HEADING_ARROW_PX, v + dv * HEADING_ARROW_PX)
        cv2.arrowedLine(image, c, tip, HALO_BGR, 4, cv2.LINE_AA, DRAW_SHIFT, 0.3)
        cv2.arrowedLine(image, c, tip, color, 2, cv2.LINE_AA, DRAW_SHIFT, 0.3)
    _label(image, label, (u + LABEL_OFFSET_PX, v + LABEL_OFFSET_PX + 8), color)


def _label(image: np.ndarray, text: str, org: tuple[float, float], color: tuple[int, int, int]) -> None:
    u, v = int(round(org[0])), int(round(org[1]))
    # The halo is the same thin text shifted around: thicker Hershey text is also
    # wider, so a thick halo would stick out past the last letter.
    for du, dv in ((-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)):
        cv2.putText(image, text, (u + du, v + dv), LABEL_FONT, LABEL_FONT_SCALE, HALO_BGR, 1, cv2.LINE_AA)
    cv2.putText(image, text, (u, v), LABEL_FONT, LABEL_FONT_SCALE, color, 1, cv2.LINE_AA)


def _goal_marker(image: np.ndarray, mapping: FieldToImage, goal_mm: tuple[float, float],
                 goal_radius_mm: float) -> None:
    u, v = mapping.pixel(*goal_mm)
    r = max(GOAL_MIN_RADIUS_PX, mapping.length_px(goal_radius_mm))
    c = fixed_point(u, v)
    cv2.circle(image, c, fixed_length(r), HALO_BGR, 4, cv2.LINE_AA, DRAW_SHIFT)
    cv2.circle(image, c, fixed_length(r), GOAL_BGR, 2, cv2.LINE_AA, DRAW_SHIFT)
    for du, dv in ((1, 0), (0, 1)):
        a = fixed_point(u - du * (r + 4), v - dv * (r + 4))
        b = fixed_point(u + du * (r + 4), v + dv * (r + 4))
        cv2.line(image, a, b, GOAL_BGR, 1, cv2.LINE_AA, DRAW_SHIFT)
    _label(image, "goal", (u + r + 6, v - r - 4), GOAL_BGR)


def _collision_marker(image: np.ndarray, u: float, v: float) -> None:
    for sign in (1, -1):
        a = fixed_point(u - COLLISION_CROSS_PX, v - sign * COLLISION_CROSS_PX)
        b = fixed_point(u + COLLISION_CROSS_PX, v + sign * COLLISION_CROSS_PX)
        cv2.line(image, a, b, HALO_BGR, 5, cv2.LINE_AA, DRAW_SHIFT)
        cv2.line(image, a, b, COLLISION_BGR, 2, cv2.LINE_AA, DRAW_SHIFT)


def _summary_lines(samples: list[PathSample], xy: np.ndarray, n_marks: int, n_collisions: int,
                   source: str) -> list[TextLine]:
    if not samples:
        return [TextLine("no path recorded", TEXT_COLLISION_BGR)]
    clearances = np.array([s.clearance_mm for s in samples], dtype=float)
    finite = clearances[np.isfinite(clearances)]
    clearance = f"{finite.min():.0f} mm" if finite.size else "--"
    collisions = TextLine("collisions", TEXT_COLLISION_BGR if n_collisions else TEXT_BGR,
                          str(n_collisions))
    return [
        TextLine("path from", TEXT_BGR, source),
        TextLine("time", TEXT_BGR, f"{samples[0].t_s:.1f} - {samples[-1].t_s:.1f} s"),
        TextLine("samples marked", TEXT_BGR, str(n_marks)),
        TextLine("path length", TEXT_BGR, f"{path_length_mm(xy):.0f} mm"),
        TextLine("min clearance", TEXT_BGR, clearance),
        collisions,
    ]


def render_motion_history(first_frame: np.ndarray, mm_per_px: float, samples: list[PathSample], *,
                          sample_period_s: float, goal_mm: tuple[float, float] | None = None,
                          goal_radius_mm: float = 0.0, source: str = "ground truth") -> np.ndarray:
    """A new BGR image: first_frame with the path, marks and the summary strip drawn on it."""
    image = first_frame.copy()
    mapping = FieldToImage(image.shape[1], image.shape[0], mm_per_px)
    samples = [s for s in samples if math.isfinite(s.x_mm) and math.isfinite(s.y_mm)]
    xy = np.array([(s.x_mm, s.y_mm) for s in samples], dtype=float).reshape(-1, 2)
    uv = mapping.pixels(xy)
    fixed = np.round(uv * (1 << DRAW_SHIFT)).astype(np.int32)
    collided = np.array([s.collided for s in samples], dtype=bool)
    times = np.array([s.t_s for s in samples], dtype=float)

    if goal_mm is not None:
        _goal_marker(image, mapping, goal_mm, goal_radius_mm)
    if len(samples) >= 2:
        cv2.polylines(image, [fixed], False, PATH_BGR, 1, cv2.LINE_AA, DRAW_SHIFT)
        # Segments that end in contact are drawn over in the collision colour.
        in_contact = [fixed[i - 1:i + 1] for i in np.flatnonzero(collided[1:]) + 1]
        if in_contact:
            cv2.polylines(image, in_contact, False, COLLISION_BGR, 2, cv2.LINE_AA, DRAW_SHIFT)
    marks = sampling_indices(times, sample_period_s)
    dot = fixed_length(SAMPLE_DOT_RADIUS_PX)
    for i in marks:
        color = COLLISION_BGR if collided[i] else SAMPLE_BGR
        cv2.circle(image, (int(fixed[i, 0]), int(fixed[i, 1])), dot, color, -1, cv2.LINE_AA, DRAW_SHIFT)
    onsets = collision_onsets(collided)
    for i in onsets:
        _collision_marker(image, *uv[i])
    if samples:
        _pose_marker(image, mapping, samples[0], START_BGR, "start")
        if len(samples) >= 2:
            _pose_marker(image, mapping, samples[-1], END_BGR, "end")

    lines = _summary_lines(samples, xy, len(marks), len(onsets), source)
    draw_text_block(image, lines, (6, image.shape[0]))  # bottom-left, clipped upward
    return image
