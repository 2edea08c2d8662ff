"""The thesis vision pipeline (3.3): find robots, goal and obstacles in one frame.

Per colour (thesis 3.3, fig. 3.6): convert to HSV (OpenCV's HSV stands in for the
thesis's HSI: both separate hue and saturation from brightness, which is what the
segmentation relies on), threshold hue and saturation (and a value floor, so that
near-black pixels with noise-driven hue are rejected), take 8-connected components,
drop those below an area threshold, and take centroids from the moments.

- Robot (3.3.1): a rear (green) patch; the front (blue) patch is sought only in a
  window around it. Centre = midpoint of the two, heading = vector rear → front.
  When the scale is unknown (mm_per_px = 0) it is the nominal patch spacing divided
  by the measured spacing, averaged over recent frames.
- Goal (3.3.2): the largest orange component.
- Obstacles (3.3.3): every red component, with centroid, area-equivalent radius and
  outer contour (simplified to ~1 px).

Field frame: the image centre is the origin, x right, y up, angles counter-clockwise:
x_mm = (u - W/2)·s, y_mm = (H/2 - v)·s, with (u, v) pixel centres.

Two strategies give the same answer:

- ``full_frame``: the straightforward pipeline, every colour over the whole image.
- ``windowed`` (default): a candidate pass over every coarse_factor-th pixel finds
  where each colour is, then each candidate is measured at full resolution in a
  window around it (robots: the thesis's window around the rear patch). Obstacles
  and goal are re-detected everywhere every frame, so moving ones are never stale.
  A tracked robot's predicted position is always searched as well, in case the
  candidate pass missed it.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from fieldnav.messages import FieldPoses, Goal, Obstacle
from fieldnav.services.vision.config import ColourThreshold, VisionConfig
from fieldnav.services.vision.tracker import Detection, RobotTracker

CONTOUR_TOLERANCE_PX = 1.0   # approxPolyDP: simplified outline within 1 px of the pixels
WINDOW_PAD_PX = 2            # around a candidate's extent, for blurred edges
MAX_WINDOW_GROWTH = 8        # times an obstacle window may grow to hold its whole object
STRATEGIES = ("windowed", "full_frame")

Rect = tuple[int, int, int, int]  # u0, v0, u1, v1: columns u0..u1-1, rows v0..v1-1


@dataclass
class Blob:
    """A connected component: area (px), centroid and extent in full-image pixels."""

    area: int
    u: float
    v: float
    rect: Rect
    label: int = 0


def colour_mask(hsv: np.ndarray, t: ColourThreshold) -> np.ndarray:
    """Pixels of one colour class (thesis fig. 3.6: hue AND saturation), uint8 0/255."""
    if not t.wraps:
        return cv2.inRange(hsv, (t.hue_min, t.sat_min, t.val_min), (t.hue_max, 255, 255))
    low = cv2.inRange(hsv, (0, t.sat_min, t.val_min), (t.hue_max, 255, 255))
    high = cv2.inRange(hsv, (t.hue_min, t.sat_min, t.val_min), (179, 255, 255))
    return cv2.bitwise_or(low, high)


def find_blobs(mask: np.ndarray, min_area: int, origin: tuple[int, int] = (0, 0),
               with_labels: bool = False) -> tuple[list[Blob], np.ndarray | None]:
    """Connected components of a mask with area >= min_area (thesis 3.3.1)."""
    h, w = mask.shape
    # 16-bit labels halve the cost; 8-connected components number at most ⌈w/2⌉·⌈h/2⌉.
    ltype = cv2.CV_16U if ((w + 1) // 2) * ((h + 1) // 2) < 65535 else cv2.CV_32S
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8, ltype=ltype)
    du, dv = origin
    blobs = []
    for i in range(1, n):
        area = int(stats[i, cv2.CC_STAT_AREA])
        if area < min_area:
            continue
        x, y, w, h = (int(stats[i, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP,
                                                cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
        blobs.append(Blob(area, float(centroids[i, 0]) + du, float(centroids[i, 1]) + dv,
                          (x + du, y + dv, x + w + du, y + h + dv), i))
    return blobs, (labels if with_labels else None)


def merge_rects(rects: list[Rect]) -> list[Rect]:
    """Union overlapping rectangles until none overlap, so each pixel is measured once."""
    rects = list(rects)
    merged = True
    while merged:
        merged = False
        out: list[Rect] = []
        for r in rects:
            for k, q in enumerate(out):
                if r[0] < q[2] and q[0] < r[2] and r[1] < q[3] and q[1] < r[3]:
                    out[k] = (min(r[0], q[0]), min(r[1], q[1]), max(r[2], q[2]), max(r[3], q[3]))
                    merged = True
                    break
            else:
                out.append(r)
        rects = out
    return rects


def _clip(rect: Rect, width: int, height: int) -> Rect:
    return max(0, rect[0]), max(0, rect[1]), min(width, rect[2]), min(height, rect[3])


@dataclass
class PatchPair:
    """A robot in pixels: rear and front patch centroids."""

    rear: Blob
    front: Blob

    @property
    def spacing_px(self) -> float:
        return math.hypot(self.front.u - self.rear.u, self.front.v - self.rear.v)


class VisionPipeline:
    """Frame → FieldPoses. Keeps only the tracker and the learned scale between frames."""

    def __init__(self, config: VisionConfig, robot_ids: list[int] | None = None, strategy: str = "windowed",
                 cam: str = "cam0"):
        if strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {', '.join(STRATEGIES)}; got {strategy!r}")
        self.config = config
        self.strategy = strategy
        self.cam = cam
        self.tracker = RobotTracker(list(robot_ids) if robot_ids is not None else [1], config.tracker)
        self._scale_estimates: deque[float] = deque(maxlen=config.search.scale_average_frames)

    # --- frame → field -------------------------------------------------------------

    def process(self, image: np.ndarray, stamp_ns: int, seq: int, mm_per_px: float = 0.0) -> FieldPoses:
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"expected an HxWx3 uint8 BGR image, got shape {image.shape} {image.dtype}")
        height, width = image.shape[:2]
        known_scale = mm_per_px if mm_per_px > 0 else self._learned_scale()
        if self.strategy == "full_frame":
            pairs, goal_blob, obstacle_blobs = self._detect_full_frame(image, known_scale)
        else:
            pairs, goal_blob, obstacle_blobs = self._detect_windowed(image, known_scale, stamp_ns)

        if mm_per_px <= 0:
            spacing_mm = self.config.marker.patch_spacing_mm
            self._scale_estimates.extend(spacing_mm / p.spacing_px for p in pairs if p.spacing_px > 0)
        scale = mm_per_px if mm_per_px > 0 else self._learned_scale()
        valid = scale is not None
        scale = scale or 1.0  # nothing to measure the scale against yet; values are pixels

        def to_field(u: float, v: float) -> tuple[float, float]:
            return (u - width / 2.0) * scale, (height / 2.0 - v) * scale

        detections = []
        for p in pairs:
            x, y = to_field((p.rear.u + p.front.u) / 2.0, (p.rear.v + p.front.v) / 2.0)
            # Image v points down, field y up: the heading flips the v component.
            theta = math.atan2(-(p.front.v - p.rear.v), p.front.u - p.rear.u)
            detections.append(Detection(x, y, theta))
        robots = self.tracker.update(detections, stamp_ns)

        goal = None
        if goal_blob is not None:
            gx, gy = to_field(goal_blob.u, goal_blob.v)
            goal = Goal(x_mm=gx, y_mm=gy, radius_mm=math.sqrt(goal_blob.area / math.pi) * scale)
        obstacles = []
        for blob, contour_px in obstacle_blobs:
            ox, oy = to_field(blob.u, blob.v)
            contour = ((contour_px - (width / 2.0, height / 2.0)) * (scale, -scale)).tolist()
            obstacles.append(Obstacle(x_mm=ox, y_mm=oy, radius_mm=math.sqrt(blob.area / math.pi) * scale,
                                      contour_mm=contour))
        return FieldPoses(seq=seq, stamp_ns=stamp_ns, cam=self.cam, robots=robots, goal=goal,
                          obstacles=obstacles, mm_per_px=scale if valid else 0.0, valid=valid)

    def _learned_scale(self) -> float | None:
        if not self._scale_estimates:
            return None
        return float(np.median(self._scale_estimates))

    # --- measuring in one window ---------------------------------------------------

    def _pair_patches(self, rears: list[Blob], fronts: list[Blob], width: int,
                      scale: float | None) -> list[PatchPair]:
        """Each rear patch with the front patch in the window around it (thesis 3.3.1);
        with a known scale the pair's spacing must also match the marker's."""
        s = self.config.search
        half = s.front_window_frac * width
        nominal_px = self.config.marker.patch_spacing_mm / scale if scale else None
        candidates = []
        for ri, r in enumerate(rears):
            for fi, f in enumerate(fronts):
                if abs(f.u - r.u) > half or abs(f.v - r.v) > half:
                    continue
                d = math.hypot(f.u - r.u, f.v - r.v)
                if nominal_px is not None:
                    if abs(d - nominal_px) > s.spacing_tolerance * nominal_px:
                        continue
                    candidates.append((abs(d - nominal_px), ri, fi))
                else:
                    candidates.append((d, ri, fi))
        pairs, used_r, used_f = [], set(), set()
        for _, ri, fi in sorted(candidates):
            if ri not in used_r and fi not in used_f:
                pairs.append(PatchPair(rears[ri], fronts[fi]))
                used_r.add(ri)
                used_f.add(fi)
        return pairs

    def _measure_patches(self, hsv: np.ndarray, origin: tuple[int, int]) -> tuple[list[Blob], list[Blob]]:
        c = self.config
        rears, _ = find_blobs(colour_mask(hsv, c.rear_patch), c.area.min_patch_px, origin)
        fronts, _ = find_blobs(colour_mask(hsv, c.front_patch), c.area.min_patch_px, origin)
        return rears, fronts

    def _measure_obstacles(self, hsv: np.ndarray, origin: tuple[int, int]) -> tuple[list, list[Blob]]:
        """Red components with their simplified outer contours (full-image pixels)."""
        mask = colour_mask(hsv, self.config.obstacle)
        blobs, labels = find_blobs(mask, self.config.area.min_obstacle_px, origin, with_labels=True)
        found = []
        for b in blobs:
            u0, v0, u1, v1 = b.rect
            du, dv = origin
            one = (labels[v0 - dv:v1 - dv, u0 - du:u1 - du] == b.label).astype(np.uint8)
            contours, _ = cv2.findContours(one, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            outline = max(contours, key=cv2.contourArea)
            outline = cv2.approxPolyDP(outline, CONTOUR_TOLERANCE_PX, True).reshape(-1, 2)
            found.append((b, outline + np.array([u0, v0])))
        return found, blobs

    @staticmethod
    def _largest(blobs: list[Blob]) -> Blob | None:
        return max(blobs, key=lambda b: b.area) if blobs else None

    # --- strategies ------------------------------------------------------------------

    def _detect_full_frame(self, image: np.ndarray, scale: float | None):
        """The straightforward pipeline: every colour over the whole image."""
        c = self.config
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        rears, fronts = self._measure_patches(hsv, (0, 0))
        goal, _ = find_blobs(colour_mask(hsv, c.goal), c.area.min_goal_px)
        obstacles, _ = self._measure_obstacles(hsv, (0, 0))
        return self._pair_patches(rears, fronts, image.shape[1], scale), self._largest(goal), obstacles

    def _coarse_factor(self, scale: float | None) -> int:
        s = self.config.search
        if scale is None:
            return s.coarse_factor
        patch_radius_px = self.config.marker.patch_radius_mm / scale
        return max(1, min(s.coarse_factor, int(patch_radius_px / s.coarse_min_patch_radius_px)))

    def _detect_windowed(self, image: np.ndarray, scale: float | None, stamp_ns: int):
        c = self.config
        height, width = image.shape[:2]
        f = self._coarse_factor(scale)
        offset = f // 2
        # Candidate pass on a sparse grid of pixels: INTER_NEAREST_EXACT takes pixel
        # j·f + f//2 of each row and column.
        sparse = cv2.resize(image, ((width - offset + f - 1) // f, (height - offset + f - 1) // f),
                            interpolation=cv2.INTER_NEAREST_EXACT) if f > 1 else image
        hsv_sparse = cv2.cvtColor(sparse, cv2.COLOR_BGR2HSV)

        def candidate_rects(threshold: ColourThreshold, pad: int) -> list[Rect]:
            contours, _ = cv2.findContours(colour_mask(hsv_sparse, threshold), cv2.RETR_EXTERNAL,
                                           cv2.CHAIN_APPROX_SIMPLE)
            rects = []
            for contour in contours:
                j, i, w, h = cv2.boundingRect(contour)
                # Sparse pixel j is full pixel offset + j·f; the object may reach up to
                # f - 1 pixels beyond the outermost sparse pixels that saw it.
                rects.append(_clip((offset + j * f - f - pad, offset + i * f - f - pad,
                                    offset + (j + w - 1) * f + f + pad + 1, offset + (i + h - 1) * f + f + pad + 1),
                                   width, height))
            return rects

        # Robots: a window around each rear-patch candidate and each tracked robot's
        # predicted position, wide enough to hold the front patch (thesis 3.3.1).
        half = int(math.ceil(c.search.front_window_frac * width))
        robot_rects = []
        for u0, v0, u1, v1 in candidate_rects(c.rear_patch, 0):
            cu, cv = (u0 + u1) // 2, (v0 + v1) // 2
            robot_rects.append(_clip((cu - half, cv - half, cu + half + 1, cv + half + 1), width, height))
        if scale is not None:
            for x, y, _, gate_mm in self.tracker.predictions(stamp_ns).values():
                cu, cv = int(width / 2 + x / scale), int(height / 2 - y / scale)
                reach = half + int(min(gate_mm / scale, width))
                robot_rects.append(_clip((cu - reach, cv - reach, cu + reach + 1, cv + reach + 1), width, height))
        rears, fronts = [], []
        for u0, v0, u1, v1 in merge_rects([r for r in robot_rects if r[0] < r[2] and r[1] < r[3]]):
            hsv = cv2.cvtColor(image[v0:v1, u0:u1], cv2.COLOR_BGR2HSV)
            r, fr = self._measure_patches(hsv, (u0, v0))
            rears += r
            fronts += fr
        pairs = self._pair_patches(rears, fronts, width, scale)

        goals = []
        for u0, v0, u1, v1 in merge_rects(candidate_rects(c.goal, WINDOW_PAD_PX)):
            hsv = cv2.cvtColor(image[v0:v1, u0:u1], cv2.COLOR_BGR2HSV)
            goals += find_blobs(colour_mask(hsv, c.goal), c.area.min_goal_px, (u0, v0))[0]

        obstacles = self._obstacles_in_windows(image, candidate_rects(c.obstacle, WINDOW_PAD_PX + f))
        return pairs, self._largest(goals), obstacles

    def _obstacles_in_windows(self, image: np.ndarray, rects: list[Rect]) -> list:
        """Measure obstacles window by window; a window whose object runs off its edge
        (a part thinner than the candidate grid) grows until the object fits."""
        height, width = image.shape[:2]
        pending = merge_rects(rects)
        done: list[Rect] = []
        found_by_window: dict[Rect, list] = {}
        for attempt in range(MAX_WINDOW_GROWTH + 1):
            regrow = []
            for rect in pending:
                u0, v0, u1, v1 = rect
                hsv = cv2.cvtColor(image[v0:v1, u0:u1], cv2.COLOR_BGR2HSV)
                found, blobs = self._measure_obstacles(hsv, (u0, v0))
                step = 2 * self.config.search.coarse_factor
                grown = (u0 - step if any(b.rect[0] == u0 for b in blobs) else u0,
                         v0 - step if any(b.rect[1] == v0 for b in blobs) else v0,
                         u1 + step if any(b.rect[2] == u1 for b in blobs) else u1,
                         v1 + step if any(b.rect[3] == v1 for b in blobs) else v1)
                grown = _clip(grown, width, height)
                if grown != rect and attempt < MAX_WINDOW_GROWTH:
                    regrow.append(grown)
                else:
                    done.append(rect)
                    found_by_window[rect] = found
            if not regrow:
                break
            # Grown windows may now overlap finished ones: measure their union again.
            pending = merge_rects(regrow + [d for d in done if any(_overlap(d, g) for g in regrow)])
            for d in [d for d in done if d in pending or any(_overlap(d, p) for p in pending)]:
                done.remove(d)
                found_by_window.pop(d, None)
        return [item for rect in done for item in found_by_window[rect]]


def _overlap(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
