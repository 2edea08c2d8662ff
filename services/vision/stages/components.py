"""Stage 3, components: each colour class's 8-connected components, with area,
centroid and extent (thesis 3.3.1), and the obstacles' outlines (3.3.3).

- ``WindowComponents.measure``: in windows of a frame, all in one C call
  (``window_components``), the pixels' classes from one lookup table
  (``colour_classes``). Per window: the blobs of at least their class's minimum
  area, and every component of at least TOUCH_AREA_FRACTION of it (windows use
  those to see whether something runs off their edge); ``measure_reaching``: the
  same blobs, and which sides of its window those components reach, from the C call
  itself; a large window whose pixels it measured a few frames before, byte for
  byte, it answers from memory, one that shares rows with such windows gets those
  rows' classes from them, and a large obstacle's mask seen before its outline
  (``window_memo``). Obstacles are outlined from the
  masks the C call gives of them (``mask_outline``).
- ``full_frame_blobs``: the straightforward baseline: HSV of the whole image, one
  ``inRange`` mask per class (``colour_mask``), OpenCV's connected components on
  each (``find_blobs``).
"""
from __future__ import annotations

import cv2
import numpy as np

from fieldnav.services.vision.colour_classes import MAX_CLASSES, ColourClassifier
from fieldnav.services.vision.config import AreaThresholds, ColourThreshold
from fieldnav.services.vision.floor_model import FloorBgr, floor_pixels
from fieldnav.services.vision.stages.blobs import Blob, Found, Rect
from fieldnav.services.vision.stages.window_memo import MEMO_MIN_AREA_PX, Measured, OutlineMemo, WindowMemo
from fieldnav.services.vision.window_components import ComponentFinder

CONTOUR_TOLERANCE_PX = 1.0   # approxPolyDP: simplified outline within 1 px of the pixels
TOUCH_AREA_FRACTION = 0.25   # a component this fraction of its class's min area, cut by a window edge, grows it
OUTLINED = "obstacle"        # the class whose outlines are wanted


def min_areas(area: AreaThresholds, names: list[str]) -> dict[str, int]:
    """Smallest blob area (px) per class: patches (and id patches), goal, obstacles."""
    min_area = {name: area.min_patch_px for name in names}
    min_area.update(goal=area.min_goal_px, obstacle=area.min_obstacle_px)
    return min_area


def outline(labels: np.ndarray, blob: Blob, origin: tuple[int, int]) -> np.ndarray:
    """The blob's outer contour, simplified to CONTOUR_TOLERANCE_PX, full-image pixels.
    labels: a label image whose pixel (0, 0) is full-image pixel origin."""
    u0, v0, u1, v1 = blob.rect
    du, dv = origin
    return mask_outline(cv2.compare(labels[v0 - dv:v1 - dv, u0 - du:u1 - du], blob.label, cv2.CMP_EQ), blob.rect)


def mask_outline(mask: np.ndarray, rect: Rect) -> np.ndarray:
    """The outer contour of a blob given as a uint8 mask of its bounding box rect (255
    on its pixels), simplified to CONTOUR_TOLERANCE_PX, full-image pixels."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    longest = max(contours, key=cv2.contourArea)
    return cv2.approxPolyDP(longest, CONTOUR_TOLERANCE_PX, True).reshape(-1, 2) + np.array(rect[:2])


class WindowComponents:
    """Frame and non-overlapping windows → per window, its blobs and the components
    that may reach its edges. Keeps the C kernel's buffers between frames."""

    def __init__(self, classifier: ColourClassifier, min_area: dict[str, int]):
        self.names = classifier.names
        self.min_area = min_area
        # Components this small still count when they reach a window's edge (it may cut them).
        floors = [max(1, int(min_area[name] * TOUCH_AREA_FRACTION)) for name in self.names]
        floors += [1 << 30] * (MAX_CLASSES - len(floors))
        self.outlined_class = self.names.index(OUTLINED)
        self._finder = ComponentFinder(classifier, floors, self.outlined_class, min_area[OUTLINED])
        self._min_area_by_class = [min_area[name] for name in self.names]
        self._memo = WindowMemo()
        self._outlines = OutlineMemo()

    def measure(self, image: np.ndarray, rects: list[Rect]) -> list[tuple[Found, list[Blob]]]:
        """Measure non-overlapping windows inside the image, all in one call
        (window_components.c): per window, its blobs (obstacles outlined) and every
        component of at least its class's floor area."""
        if not rects:
            return []
        components, masks = self._finder.find(image, rects)
        results = [(Found(), []) for _ in rects]
        names = self.names
        for i, (k, c, area, u0, v0, u1, v1, label, u, v) in enumerate(components):
            name = names[c]
            blob = Blob(area, u, v, (u0, v0, u1, v1), label)
            found, edge = results[k]
            edge.append(blob)
            if area >= self.min_area[name]:
                if c == self.outlined_class:
                    blob.contour = mask_outline(masks[i], blob.rect)
                found.add(name, [blob])
        return results

    def measure_reaching(self, image: np.ndarray, rects: list[Rect]) -> list[tuple[Found, int]]:
        """What ``measure`` gives, with per window, instead of the components that may
        reach its edges, the sides they reach (window_components.SIDE_* bits; the
        image's own edges left out), found in the same C call. A large window whose
        pixels were measured a few frames ago is not measured again, and one whose rows
        were, in part, has those rows' classes recalled (``window_memo``)."""
        if not rects:
            return []
        results: list[tuple[Found, int] | None] = [None] * len(rects)
        keys: dict[int, tuple] = {}   # window index → its memo key: the large windows only
        for k, rect in enumerate(rects):
            if (rect[2] - rect[0]) * (rect[3] - rect[1]) < MEMO_MIN_AREA_PX:
                continue   # too small to remember (WindowMemo.key's own test, without the call)
            key = self._memo.key(image, rect)
            if key is not None:
                remembered = self._memo.get(key, image)
                if remembered is None:
                    keys[k] = key
                else:
                    results[k] = _found_of(remembered)
        # The missed large windows' classes, the rows seen before at the same place
        # recalled; while the memo keeps few windows, the kernel looks them up itself.
        recalled: dict[int, tuple] = {}   # window index → what it was compared with, its classes and their source
        if self._memo.keeps_misses():
            for k, key in keys.items():
                earlier = self._memo.earlier(key)
                classes, source = self._finder.recall_classes(image, rects[k], [seen for _, seen in earlier])
                recalled[k] = earlier, classes, source
        todo = [k for k, result in enumerate(results) if result is None]
        if todo:
            given = {i: recalled[k][1] for i, k in enumerate(todo) if k in recalled}
            for k, result in zip(todo, self._measure_reaching(image, [rects[k] for k in todo], given)):
                results[k] = result
                if k in recalled:
                    earlier, classes, source = recalled[k]
                    self._memo.put(keys[k], image, classes, _measured_of(result), earlier, source)
        return results

    def _measure_reaching(self, image: np.ndarray, rects: list[Rect],
                          classes: dict[int, np.ndarray]) -> list[tuple[Found, int]]:
        """measure_reaching's answer for each window, from one C call (classes: by
        window index, class bits looked up already)."""
        rows, centroids, masks, sides = self._finder.find_rows(image, rects, classes)
        by_name: list[dict[str, list[Blob]]] = [{} for _ in rects]   # per window, as Found.blobs
        names, min_area, outlined = self.names, self._min_area_by_class, self.outlined_class
        for i, ((k, c, area, u0, v0, u1, v1, label, _), (u, v)) in enumerate(zip(rows, centroids)):
            if area >= min_area[c]:
                blob = Blob(area, u, v, (u0, v0, u1, v1), label)
                if c == outlined:
                    blob.contour = self._outline(masks[i], blob)
                by_name[k].setdefault(names[c], []).append(blob)
        return [(Found(blobs), reached) for blobs, reached in zip(by_name, sides)]

    def _outline(self, mask: np.ndarray, blob: Blob) -> np.ndarray:
        """mask_outline, read-only (blobs and memories share outlines: a stage that joins
        blobs makes a new one), a large mask seen before answered from memory
        (``window_memo``)."""
        return self._outlines.outline(mask, blob.rect, blob.area, lambda m: mask_outline(m, blob.rect))


def _measured_of(result: tuple[Found, int]) -> Measured:
    """A window's answer as the memo keeps it: plain values, and the outlines, which are
    read-only (``_outline``)."""
    found, reached = result
    return (tuple((name, tuple((b.area, b.u, b.v, b.rect, b.label, b.contour) for b in blobs))
                  for name, blobs in found.blobs.items()), reached)


def _found_of(measured: Measured) -> tuple[Found, int]:
    """Fresh blobs from what the memo kept (later stages move and join them in place)."""
    blobs, reached = measured
    return (Found({name: [Blob(a, u, v, rect, label, contour) for a, u, v, rect, label, contour in specs]
                   for name, specs in blobs}), reached)


# --- the full-frame baseline -----------------------------------------------------------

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


def full_frame_blobs(image: np.ndarray, thresholds: list[tuple[str, ColourThreshold]],
                     min_area: dict[str, int], floor_bgr: FloorBgr | None = None) -> Found:
    """Every class over the whole BGR image: blobs of at least min_area, obstacles
    outlined; pixels on the floor's colour line (``floor_model``) in no class."""
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    not_floor = None if floor_bgr is None else np.where(floor_pixels(image, floor_bgr), 0, 255).astype(np.uint8)
    found = Found()
    for name, t in thresholds:
        mask = colour_mask(hsv, t)
        if not_floor is not None:
            mask = cv2.bitwise_and(mask, not_floor)
        blobs, labels = find_blobs(mask, min_area[name], with_labels=name == OUTLINED)
        if labels is not None:
            for b in blobs:
                b.contour = outline(labels, b, (0, 0))
        found.add(name, blobs)
    return found
