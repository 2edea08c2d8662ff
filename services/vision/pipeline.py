"""The thesis vision pipeline (3.3): find robots, goal and obstacles in one frame.

Per colour (thesis 3.3, fig. 3.6): convert to HSV (OpenCV's HSV stands in for the
thesis's HSI: both separate hue and saturation from brightness, which is what the
segmentation relies on), threshold hue and saturation (and a value floor, so that
near-black pixels with noise-driven hue are rejected), take 8-connected components,
drop those below an area threshold, and take centroids from the moments.

- Robot (3.3.1): a rear (green) patch, and a front (blue) patch within a window
  around it. Centre = midpoint of the two, heading = vector rear → front. When the
  scale is unknown (no calibration, mm_per_px = 0) it is the nominal patch spacing
  divided by the measured spacing, averaged over recent frames. An optional id
  patch beside them names the robot.
- Goal (3.3.2): the largest orange component.
- Obstacles (3.3.3): every red component, with centroid, area-equivalent radius and
  outer contour (simplified to ~1 px).

Pixels become field millimetres through ``field_mapping`` (orthographic by default,
a calibrated homography when the configuration has one).

Two strategies give the same answer:

- ``full_frame``: the straightforward pipeline: HSV of the whole image, one
  ``inRange`` mask per colour, connected components on each (the benchmark's
  baseline).
- ``windowed`` (default): a candidate pass over every f-th pixel of every f-th row
  finds where each colour is; each candidate is then measured at full resolution in
  a window around it: every class's connected components in all of a frame's
  windows in one C call (``window_components``), the pixels' classes from one
  lookup table (``colour_classes``). A window whose object runs off its edge grows until the
  object fits, so thin or partly seen shapes are measured whole. Goal and obstacles
  are re-detected everywhere every frame, so moving ones are never stale. A tracked
  robot that the candidate pass did not find is sought in a window around its
  predicted position (thesis 3.3.1: a circle whose radius follows from top speed).
  The cost follows the area of the coloured things, not the image or the number of
  tracked robots.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import cv2
import numpy as np

from fieldnav.core.messages import FieldPoses, Goal, Obstacle
from fieldnav.services.vision.colour_classes import MAX_CLASSES, ColourClassifier
from fieldnav.services.vision.config import ColourThreshold, VisionConfig
from fieldnav.services.vision.field_mapping import mapping_for
from fieldnav.services.vision.tracker import Detection, RobotTracker
from fieldnav.services.vision.window_components import ComponentFinder

CONTOUR_TOLERANCE_PX = 1.0   # approxPolyDP: simplified outline within 1 px of the pixels
WINDOW_PAD_PX = 2            # around a candidate's extent, for blurred edges
MAX_WINDOW_GROWTH = 8        # times a window may grow to hold its whole object
TOUCH_AREA_FRACTION = 0.25   # a component this fraction of its class's min area, cut by a window edge, grows it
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
    contour: np.ndarray | None = None  # obstacles: simplified outer outline, full-image px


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
    keep = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= min_area) + 1
    for i, (x, y, bw, bh, area), (cu, cv) in zip(keep.tolist(), stats[keep].tolist(), centroids[keep].tolist()):
        blobs.append(Blob(area, cu + du, cv + dv, (x + du, y + dv, x + bw + du, y + bh + dv), i))
    return blobs, (labels if with_labels else None)


def outline(labels: np.ndarray, blob: Blob, origin: tuple[int, int]) -> np.ndarray:
    """The blob's outer contour, simplified to CONTOUR_TOLERANCE_PX, full-image pixels."""
    u0, v0, u1, v1 = blob.rect
    du, dv = origin
    one = cv2.compare(labels[v0 - dv:v1 - dv, u0 - du:u1 - du], blob.label, cv2.CMP_EQ)
    contours, _ = cv2.findContours(one, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    longest = max(contours, key=cv2.contourArea)
    return cv2.approxPolyDP(longest, CONTOUR_TOLERANCE_PX, True).reshape(-1, 2) + np.array([u0, v0])


def _overlap(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def merge_rects(rects: list[Rect]) -> list[Rect]:
    """Union overlapping rectangles until none overlap, so each pixel is measured once.
    A sweep along u finds the overlapping pairs; each round joins whole groups."""
    rects = list(rects)
    while True:
        parent = list(range(len(rects)))

        def root(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        order = sorted(range(len(rects)), key=lambda k: rects[k][0])
        joined = False
        for n, a in enumerate(order):
            a0, b0, a1, b1 = rects[a]
            for b in order[n + 1:]:
                c0, d0, _, d1 = rects[b]
                if c0 >= a1:
                    break  # sorted by u0: no later rectangle reaches back over a
                if d0 < b1 and b0 < d1:
                    parent[root(b)] = root(a)
                    joined = True
        if not joined:
            return rects
        groups: dict[int, Rect] = {}
        for k, r in enumerate(rects):
            g = root(k)
            q = groups.get(g, r)
            groups[g] = (min(q[0], r[0]), min(q[1], r[1]), max(q[2], r[2]), max(q[3], r[3]))
        rects = list(groups.values())


def _clip(rect: Rect, width: int, height: int) -> Rect:
    return max(0, rect[0]), max(0, rect[1]), min(width, rect[2]), min(height, rect[3])


@dataclass
class PatchPair:
    """A robot in pixels: rear and front patch centroids, and its id patch if any."""

    rear: Blob
    front: Blob
    id_name: str | None = None

    @property
    def spacing_px(self) -> float:
        return math.hypot(self.front.u - self.rear.u, self.front.v - self.rear.v)

    @property
    def centre(self) -> tuple[float, float]:
        return (self.rear.u + self.front.u) / 2.0, (self.rear.v + self.front.v) / 2.0


@dataclass
class Found:
    """Everything measured in one frame, in pixels, by class name."""

    blobs: dict[str, list[Blob]] = field(default_factory=dict)
    pairs: list[PatchPair] | None = None  # robots, once paired

    def add(self, name: str, blobs: list[Blob]) -> None:
        self.blobs.setdefault(name, []).extend(blobs)

    def of(self, name: str) -> list[Blob]:
        return self.blobs.get(name, [])


class VisionPipeline:
    """Frame → FieldPoses. Keeps only the tracker and the learned scale between frames."""

    def __init__(self, config: VisionConfig, robot_ids: list[int] | None = None, strategy: str = "windowed",
                 cam: str = "cam0"):
        if strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {', '.join(STRATEGIES)}; got {strategy!r}")
        self.strategy = strategy
        self.cam = cam
        self.tracker = RobotTracker(list(robot_ids) if robot_ids is not None else [1], config.tracker)
        self._scale_estimates: deque[float] = deque(maxlen=config.search.scale_average_frames)
        self._previous: Found | None = None    # what the last frame found, for its windows
        self._frames_since_full_pass = 0
        self._all_robots_seen = False          # every tracked robot was in the last frame
        self.set_config(config)

    def set_config(self, config: VisionConfig) -> None:
        """Use a new configuration from the next frame on; tracks and learned scale stay."""
        self.config = config
        self.tracker.config = config.tracker
        self.classifier = ColourClassifier(config.colour_classes())
        a = config.area
        self._min_area = {name: a.min_patch_px for name in self.classifier.names}
        self._min_area.update(goal=a.min_goal_px, obstacle=a.min_obstacle_px)
        # Components this small still count when they reach a window's edge (it may cut them).
        self._floor_by_class = [max(1, int(self._min_area[name] * TOUCH_AREA_FRACTION)) for name in self.classifier.names]
        self._floor_by_class += [1 << 30] * (MAX_CLASSES - len(self._floor_by_class))
        self._obstacle_class = self.classifier.names.index("obstacle")
        self._components = ComponentFinder(self.classifier, self._floor_by_class, self._obstacle_class)
        self._id_of = {f"id_{p.robot_id}": p.robot_id for p in config.id_patches}

    # --- frame → field -------------------------------------------------------------

    def process(self, image: np.ndarray, stamp_ns: int, seq: int, mm_per_px: float = 0.0,
                latency_s: float = 0.0) -> FieldPoses:
        """One frame captured at stamp_ns. mm_per_px: the orthographic scale if known
        (ignored when the configuration holds a calibration). latency_s: measured time
        from capture until now, added to tracker.predict_latency_s for the prediction."""
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"expected an HxWx3 uint8 BGR image, got shape {image.shape} {image.dtype}")
        if image.strides[1:] != (3, 1):
            image = np.ascontiguousarray(image)   # the C kernels read rows of adjacent pixels
        height, width = image.shape[:2]
        calibrated = self.config.geometry.homography is not None
        given = mm_per_px if mm_per_px > 0 else None
        mapping = mapping_for(self.config.geometry, width, height, given or self._learned_scale())
        if self.strategy == "full_frame":
            found = self._detect_full_frame(image)
        else:
            found = self._detect_windowed(image, mapping, stamp_ns)
        pairs = self._pair_patches(found, width, mapping)

        if not calibrated and given is None:
            spacing_mm = self.config.marker.patch_spacing_mm
            self._scale_estimates.extend(spacing_mm / p.spacing_px for p in pairs if p.spacing_px > 0)
            mapping = mapping_for(self.config.geometry, width, height, self._learned_scale())
        valid = mapping is not None
        if mapping is None:  # nothing to measure the scale against yet: values are pixels
            mapping = mapping_for(self.config.geometry, width, height, 1.0)

        detections = []
        ends = mapping.to_field(np.array([(b.u, b.v) for p in pairs for b in (p.rear, p.front)])).reshape(-1, 4)
        for p, (rx, ry, fx, fy) in zip(pairs, ends.tolist()):
            detections.append(Detection((rx + fx) / 2.0, (ry + fy) / 2.0, math.atan2(fy - ry, fx - rx),
                                        confidence=self._confidence(p, mapping if valid else None),
                                        robot_id=self._id_of.get(p.id_name)))
        predict_s = self.config.tracker.predict_latency_s + max(0.0, latency_s)
        robots = self.tracker.update(detections, stamp_ns, predict_s)
        self._all_robots_seen = all(not r.missing for r in robots)

        goal = None
        goals = found.of("goal")
        if goals:
            g = max(goals, key=lambda b: b.area)
            gx, gy = mapping.point_to_field(g.u, g.v)
            goal = Goal(x_mm=gx, y_mm=gy,
                        radius_mm=math.sqrt(g.area / math.pi) * mapping.mm_per_px_at(g.u, g.v))
        obstacles = []
        for b in found.of("obstacle"):
            ox, oy = mapping.point_to_field(b.u, b.v)
            obstacles.append(Obstacle(x_mm=ox, y_mm=oy,
                                      radius_mm=math.sqrt(b.area / math.pi) * mapping.mm_per_px_at(b.u, b.v),
                                      contour_mm=mapping.to_field(b.contour).tolist()))
        return FieldPoses(seq=seq, stamp_ns=stamp_ns, cam=self.cam, robots=robots, goal=goal,
                          obstacles=obstacles, mm_per_px=mapping.mm_per_px if valid else 0.0, valid=valid)

    def _learned_scale(self) -> float | None:
        if not self._scale_estimates:
            return None
        return float(np.median(self._scale_estimates))

    def _confidence(self, pair: PatchPair, mapping) -> float:
        """How much the pair looks like the marker, 0-1: each patch's area against the
        painted patch's, and the spacing against the nominal one (the worst term).
        With the scale unknown, the two patches' areas against each other."""
        m = self.config.marker
        if mapping is None:
            a, b = pair.rear.area, pair.front.area
            return min(a, b) / max(a, b)
        s = mapping.mm_per_px_at(*pair.centre)
        expected = math.pi * (m.patch_radius_mm / s) ** 2
        terms = [min(b.area, expected) / max(b.area, expected) for b in (pair.rear, pair.front)]
        nominal = m.patch_spacing_mm / s
        terms.append(max(0.0, 1.0 - abs(pair.spacing_px - nominal) / (self.config.search.spacing_tolerance * nominal)))
        return float(min(terms))

    # --- pairing ---------------------------------------------------------------------

    def _pair_patches(self, found: Found, width: int, mapping) -> list[PatchPair]:
        """Each rear patch with the front patch in the window around it (thesis 3.3.1);
        with a known scale the pair's spacing must also match the marker's. Pairs are
        taken best first, each patch used once."""
        if found.pairs is None:
            found.pairs = self._pairs_of(found, width, mapping)
        return found.pairs

    def _pairs_of(self, found: Found, width: int, mapping) -> list[PatchPair]:
        s = self.config.search
        half = s.front_window_frac * width
        rears, fronts = found.of("rear_patch"), found.of("front_patch")
        candidates = []
        for ri, r in enumerate(rears):
            nominal_px = None if mapping is None else \
                self.config.marker.patch_spacing_mm / mapping.mm_per_px_at(r.u, r.v)
            for fi, f in enumerate(fronts):
                du, dv = f.u - r.u, f.v - r.v
                if abs(du) > half or abs(dv) > half:
                    continue
                d = math.hypot(du, dv)
                if nominal_px is None:
                    candidates.append((d, ri, fi))
                elif abs(d - nominal_px) <= s.spacing_tolerance * nominal_px:
                    candidates.append((abs(d - nominal_px), ri, fi))
        candidates.sort()
        pairs, used_r, used_f = [], set(), set()
        for _, ri, fi in candidates:
            if ri not in used_r and fi not in used_f:
                pairs.append(PatchPair(rears[ri], fronts[fi]))
                used_r.add(ri)
                used_f.add(fi)
        self._name_pairs(pairs, found, mapping)
        return pairs

    def _name_pairs(self, pairs: list[PatchPair], found: Found, mapping) -> None:
        """Each pair takes the nearest id patch lying on its body."""
        if not self._id_of or not pairs:
            return
        m = self.config.marker
        for name in self._id_of:
            for blob in found.of(name):
                best, best_d = None, math.inf
                for p in pairs:
                    cu, cv = p.centre
                    reach = m.body_radius_mm / mapping.mm_per_px_at(cu, cv) if mapping else 2.5 * p.spacing_px
                    d = math.hypot(blob.u - cu, blob.v - cv)
                    if d < reach and d < best_d:
                        best, best_d = p, d
                if best is not None and best.id_name is None:
                    best.id_name = name

    # --- measuring -------------------------------------------------------------------

    def _measure(self, masks: dict[str, np.ndarray], origin: tuple[int, int], touch: bool):
        """Blobs of every class in one window; with touch, also the smaller components
        (used to see whether something runs off the window's edge)."""
        found, labels_of, edge_blobs = Found(), {}, []
        for name, mask in masks.items():
            min_area = self._min_area[name]
            floor = max(1, int(min_area * TOUCH_AREA_FRACTION)) if touch else min_area
            blobs, labels = find_blobs(mask, floor, origin, with_labels=name == "obstacle")
            found.add(name, [b for b in blobs if b.area >= min_area])
            edge_blobs += blobs
            if labels is not None:
                labels_of[name] = labels
        return found, labels_of, edge_blobs

    def _with_outlines(self, found: Found, labels_of: dict, origin: tuple[int, int]) -> Found:
        for b in found.of("obstacle"):
            b.contour = outline(labels_of["obstacle"], b, origin)
        return found

    def _detect_full_frame(self, image: np.ndarray) -> Found:
        """The straightforward pipeline: every colour over the whole image."""
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        masks = {name: colour_mask(hsv, t) for name, t in self.config.colour_classes()}
        found, labels_of, _ = self._measure(masks, (0, 0), touch=False)
        return self._with_outlines(found, labels_of, (0, 0))

    def _coarse_factor(self, mapping) -> int:
        s = self.config.search
        if mapping is None:
            return min(s.coarse_factor, s.coarse_factor_unknown_scale)
        patch_radius_px = self.config.marker.patch_radius_mm / mapping.mm_per_px
        return max(1, min(s.coarse_factor, int(patch_radius_px / s.coarse_min_patch_radius_px)))

    def _detect_windowed(self, image: np.ndarray, mapping, stamp_ns: int) -> Found:
        """Windows around last frame's finds where that suffices, else the whole-image pass."""
        s = self.config.search
        previous = self._previous
        # A robot that is missing is searched for in the whole image, every frame.
        if (previous is not None and self._all_robots_seen
                and self._frames_since_full_pass + 1 < s.full_pass_every):
            f = self._coarse_factor(mapping)
            pad = s.track_pad_px + WINDOW_PAD_PX
            rects = [(b.rect[0] - pad, b.rect[1] - pad, b.rect[2] + pad, b.rect[3] + pad)
                     for blobs in previous.blobs.values() for b in blobs]
            found = self._measure_windows(image, rects, f)
            if all(len(found.of(name)) >= len(blobs) for name, blobs in previous.blobs.items()):
                self._frames_since_full_pass += 1
                self._previous = found
                return found
        found = self._detect_whole_image(image, mapping, stamp_ns)
        self._frames_since_full_pass = 0
        self._previous = found
        return found

    def _detect_whole_image(self, image: np.ndarray, mapping, stamp_ns: int) -> Found:
        height, width = image.shape[:2]
        f = self._coarse_factor(mapping)
        offset = f // 2
        # Candidate pass on a sparse grid: pixel j·f + f//2 of each row and column
        # (a strided view, which the classifier reads in place).
        bits = self.classifier.classify(image[offset::f, offset::f])
        # One candidate per region of any class: windows measure every class anyway.
        contours, _ = cv2.findContours(bits, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        pad = f + WINDOW_PAD_PX
        rects = []
        for contour in contours:
            j, i, w, h = cv2.boundingRect(contour)
            # Sparse pixel j is full pixel offset + j·f; the object may reach up to
            # f - 1 pixels beyond the outermost sparse pixels that saw it.
            rects.append((offset + j * f - pad, offset + i * f - pad,
                          offset + (j + w - 1) * f + pad + 1, offset + (i + h - 1) * f + pad + 1))
        found = self._measure_windows(image, rects, f)

        # Tracked robots the candidate pass did not find: search around the prediction.
        missed = self._missed_robot_windows(found, mapping, stamp_ns, width)
        if missed:
            found = self._measure_windows(image, rects + missed, f)
        return found

    def _missed_robot_windows(self, found: Found, mapping, stamp_ns: int, width: int) -> list[Rect]:
        if mapping is None:
            return []
        predictions = self.tracker.predictions(stamp_ns)
        if not predictions:
            return []
        pairs = self._pair_patches(found, width, mapping)
        centres = [mapping.point_to_field(*p.centre) for p in pairs]
        rects = []
        for x, y, _, gate_mm in predictions.values():
            if any(math.hypot(cx - x, cy - y) <= gate_mm for cx, cy in centres):
                continue
            (u, v), = mapping.to_image(np.array([[x, y]]))
            if not (math.isfinite(u) and math.isfinite(v)):
                continue
            reach = int(math.ceil((gate_mm + self.config.marker.body_radius_mm) / mapping.mm_per_px_at(u, v)))
            reach = min(reach, width)
            rects.append((int(u) - reach, int(v) - reach, int(u) + reach + 1, int(v) + reach + 1))
        return rects

    def _measure_windows(self, image: np.ndarray, rects: list[Rect], f: int) -> Found:
        """Measure every class in each window; a window with a component cut by its
        edge grows on that side and is measured again (merged with any it now meets)."""
        height, width = image.shape[:2]
        pending = merge_rects([r for r in (_clip(r, width, height) for r in rects) if r[0] < r[2] and r[1] < r[3]])
        done: dict[Rect, Found] = {}
        step = 2 * f + WINDOW_PAD_PX
        for attempt in range(MAX_WINDOW_GROWTH + 1):
            regrow = []
            for rect, (found, edge_blobs) in zip(pending, self._measure_window_set(image, pending)):
                u0, v0, u1, v1 = rect
                grown = _clip((u0 - step if u0 > 0 and any(b.rect[0] == u0 for b in edge_blobs) else u0,
                               v0 - step if v0 > 0 and any(b.rect[1] == v0 for b in edge_blobs) else v0,
                               u1 + step if u1 < width and any(b.rect[2] == u1 for b in edge_blobs) else u1,
                               v1 + step if v1 < height and any(b.rect[3] == v1 for b in edge_blobs) else v1),
                              width, height)
                if grown != rect and attempt < MAX_WINDOW_GROWTH:
                    regrow.append(grown)
                else:
                    done[rect] = found
            if not regrow:
                break
            # Grown windows may now meet finished ones: measure their union again.
            pending = merge_rects(regrow)
            while True:
                absorbed = [d for d in done if any(_overlap(d, p) for p in pending)]
                if not absorbed:
                    break
                for d in absorbed:
                    del done[d]
                pending = merge_rects(pending + absorbed)
        total = Found()
        for found in done.values():
            for name, blobs in found.blobs.items():
                total.add(name, blobs)
        return total

    def _measure_window_set(self, image: np.ndarray, rects: list[Rect]) -> list[tuple[Found, list[Blob]]]:
        """Measure non-overlapping windows, all in one call (window_components.c):
        per window, its blobs and the components that reach its edges."""
        if not rects:
            return []
        components, label_images = self._components.find(image, rects)
        results = [(Found(), []) for _ in rects]
        names = self.classifier.names
        for k, c, area, u0, v0, u1, v1, label, u, v in components:
            name = names[c]
            blob = Blob(area, u, v, (u0, v0, u1, v1), label)
            found, edge = results[k]
            edge.append(blob)
            if area >= self._min_area[name]:
                if c == self._obstacle_class:
                    blob.contour = outline(label_images[k], blob, rects[k][:2])
                found.add(name, [blob])
        return results
