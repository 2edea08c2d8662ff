"""Highlights inside a patch: specular spots (saturated, washed-out pixels) bite holes
into a patch's colour class and pull its centroid away from the spot (issue #15: up
to 7 mm and 8.5° of heading).

A patch blob is re-measured when it fills less of its bounding ellipse than
FULL_FILL (a whole disc fills it): its centroid becomes that of every pixel within
RECENTRE_REACH × the patch radius (the painted one, or the blob's blurred extent if
larger) of it that is of its class, a highlight (brightest channel ≥
HIGHLIGHT_MIN_LEVEL and HIGHLIGHT_ABOVE_FLOOR above the floor's, below the class's
saturation floor), or washed out with the class's hue (of no class, below its
saturation floor, brighter than the patch's median level, not the floor's colour:
where a spot in dim light is not bright enough to be a highlight), RECENTRE_ROUNDS
times. Around a patch lies the robot's dark body, which is none of these, so the
disc holds the patch and its highlights only.

A highlight across a thin obstacle splits it in two blobs. Light added to a surface
only brightens it and washes its colour out, so the pixels of a spot are of no class,
less saturated than the class's floor, and brighter than both the class's pixels and
the floor around them (the median levels in a window BRIDGE_WINDOW_PAD_PX around the
two pieces); a blend of obstacle and floor — a blurred edge, the gap between two
obstacles — lies between the two levels and is never such a pixel, nor is a colour on
the floor's colour line (``floor_model``) less than FLOOR_DISTANCE_LEVELS above the
floor. Two obstacle blobs whose bounding boxes come within SPLIT_GAP_PX are joined
into one (areas added, centroids area-weighted, outlines' convex hull) when such
pixels connect them (8-connected, with the class's pixels) and the bridge looks like
a spot on them: it holds a core HIGHLIGHT_CORE_ABOVE levels brighter still, covers
at most BRIDGE_MAX_FRACTION of the pieces' area, and stays inside the window (a white
line running past them is no spot).

The test reads a whole window around the two pieces; a static scene's pieces come
every frame. Its early "no" (no classless pixel as bright as the class's median +
HIGHLIGHT_CORE_ABOVE) settles nearly every pair: the near pairs and their early
answers come from one C pass over all of a frame's pairs (``pairs_to_test``).
``BridgeMemo`` keeps the whole test's answers by the pieces (boxes, areas, outlines)
and the window's pixels, and the windows answered "no" early by their place and
pixels (``WindowsAnsweredNo``), byte for byte: the emulated camera's bank of noise
layers repeats them; a live camera's noise does not, and the memo then keeps few (the
window memo's back-off, ``window_memo.keeps_after``).
"""
from __future__ import annotations

import collections
import math

import cv2
import numpy as np

from fieldnav._vision_kernels import ffi as _ffi, lib as _kernels
from fieldnav.services.vision.colour_classes import ColourClassifier, hue_accepts
from fieldnav.services.vision.floor_model import FLOOR_DISTANCE_LEVELS, floor_pixels
from fieldnav.services.vision.stages.blobs import Blob, Found, Rect
from fieldnav.services.vision.stages.window_memo import keeps_after
from fieldnav.services.vision.window_components import int32_rows, pixels_pointer, summary_pointer

FULL_FILL = 0.9              # area / (π/4 · bounding box w · h) of a patch that needs no re-measuring
HIGHLIGHT_MIN_LEVEL = 200    # grey levels, brightest channel
HIGHLIGHT_ABOVE_FLOOR = 20   # grey levels above the floor's brightest channel
HIGHLIGHT_MAX_LEVEL = 250    # the level asked never exceeds this
RECENTRE_REACH = 1.15        # × patch radius
RECENTRE_ROUNDS = 2
PATCH_CLASSES = ("rear_patch", "front_patch")
SPLIT_GAP_PX = 12            # bounding boxes this close may be one obstacle split by a highlight
BRIDGE_WINDOW_PAD_PX = 10    # around the two pieces: a bright region reaching further is no spot on them
BRIDGE_MAX_FRACTION = 0.5    # of the two pieces' area: more is not a spot on them
HIGHLIGHT_CORE_ABOVE = 40    # grey levels above the class and the floor around it
BRIDGE_MEMO_ENTRIES = 96     # answers kept: a dozen pairs of pieces under 8 noise layers (~10 KiB a window)
BRIDGE_NO_WINDOWS = 128      # windows answered "no" kept, as many (~15 KiB each)


def highlight_pixels(window: np.ndarray, sat_floor: int, floor_bgr) -> np.ndarray:
    """Bright, washed-out pixels, brighter than the floor (a bright floor is no highlight)."""
    level = HIGHLIGHT_MIN_LEVEL if floor_bgr is None else max(HIGHLIGHT_MIN_LEVEL, max(floor_bgr) + HIGHLIGHT_ABOVE_FLOOR)
    hsv = cv2.cvtColor(np.ascontiguousarray(window), cv2.COLOR_BGR2HSV)
    return (hsv[:, :, 2] >= min(level, HIGHLIGHT_MAX_LEVEL)) & (hsv[:, :, 1] < sat_floor)


def washed_out_pixels(window: np.ndarray, hsv: np.ndarray, bits: np.ndarray, level: float, sat_floor: int,
                      floor_bgr) -> np.ndarray:
    """Pixels light was added to: of no class, less saturated than the class's floor and
    brighter than `level` (the surface's own), and not the floor's colour (unless
    brighter than it by more than noise: white under a grey floor is light, not paint)."""
    value = hsv[:, :, 2]
    washed = (bits == 0) & (hsv[:, :, 1] < sat_floor) & (value > level)
    if floor_bgr is not None:
        washed &= ~(floor_pixels(window, floor_bgr) & (value <= level + FLOOR_DISTANCE_LEVELS))
    return washed


def recentre(image: np.ndarray, b: Blob, classifier: ColourClassifier, name: str, radius_px: float) -> None:
    """Moves b's centroid to that of its class and highlight pixels near it."""
    height, width = image.shape[:2]
    threshold = classifier.thresholds[classifier.names.index(name)]
    sat_floor = threshold.sat_min
    bit = classifier.bit[name]
    reach = RECENTRE_REACH * radius_px
    u, v = b.u, b.v
    for _ in range(RECENTRE_ROUNDS):
        u0, v0 = max(0, int(math.floor(u - reach))), max(0, int(math.floor(v - reach)))
        u1, v1 = min(width, int(math.ceil(u + reach)) + 1), min(height, int(math.ceil(v + reach)) + 1)
        window = np.ascontiguousarray(image[v0:v1, u0:u1])
        highlight = highlight_pixels(window, sat_floor, classifier.floor_bgr)
        bits = classifier.classify(window)
        ours = (bits & bit) > 0
        member = ours | highlight
        if ours.any():   # white light added to a surface keeps its hue: washed out, of the class's hue
            hsv = cv2.cvtColor(window, cv2.COLOR_BGR2HSV)
            level = float(np.median(hsv[:, :, 2][ours]))
            member |= (washed_out_pixels(window, hsv, bits, level, sat_floor, classifier.floor_bgr)
                       & hue_accepts(threshold, hsv[:, :, 0]))
        vv, uu = np.mgrid[v0:v1, u0:u1]
        member &= (uu - u) ** 2 + (vv - v) ** 2 <= reach * reach
        count = int(member.sum())
        if count == 0:
            return
        u, v = float(uu[member].mean()), float(vv[member].mean())
    b.u, b.v = u, v


def recentre_patches(image: np.ndarray, found: Found, classifier: ColourClassifier, mapping,
                     patch_radius_mm: float) -> None:
    """Re-measures, in place, every patch blob that a highlight may have bitten."""
    quarter_pi = math.pi / 4.0
    for name in PATCH_CLASSES:
        for b in found.of(name):
            u0, v0, u1, v1 = b.rect
            if b.area / (quarter_pi * (u1 - u0) * (v1 - v0)) >= FULL_FILL:   # its fill (FULL_FILL's)
                continue
            extent = max(u1 - u0, v1 - v0) / 2.0
            # Blur spreads a patch past its painted disc: reach over all of it.
            radius = max(patch_radius_mm / mapping.mm_per_px_at(b.u, b.v), extent) if mapping is not None else extent
            recentre(image, b, classifier, name, radius)


def bridge_window(image: np.ndarray, a: Blob, b: Blob) -> Rect:
    """The window the bridge test reads: both pieces, BRIDGE_WINDOW_PAD_PX around."""
    height, width = image.shape[:2]
    pad = BRIDGE_WINDOW_PAD_PX
    return (max(0, min(a.rect[0], b.rect[0]) - pad), max(0, min(a.rect[1], b.rect[1]) - pad),
            min(width, max(a.rect[2], b.rect[2]) + pad), min(height, max(a.rect[3], b.rect[3]) + pad))


class WindowsAnsweredNo:
    """The last BRIDGE_NO_WINDOWS windows that the bridge test's levels answered "no",
    by place and pixels, with their levels, for window_components.c's bridge_pairs (see
    the module's text)."""

    def __init__(self) -> None:
        self.rects = np.zeros((BRIDGE_NO_WINDOWS, 4), np.int32)
        self.used = np.zeros(BRIDGE_NO_WINDOWS, np.int64)     # the tick each was last found again
        self.pixels = _ffi.new("uint8_t *[]", BRIDGE_NO_WINDOWS)
        self.levels = _ffi.new("wc_levels_t[]", BRIDGE_NO_WINDOWS)
        self.rects_pointer = _ffi.from_buffer("int32_t[]", self.rects)
        self.used_pointer = _ffi.from_buffer("int64_t[]", self.used)
        # What pixels and levels' row tops point into.
        self._copies: list[np.ndarray | None] = [None] * BRIDGE_NO_WINDOWS
        self._row_tops: list[np.ndarray | None] = [None] * BRIDGE_NO_WINDOWS
        self.count = 0
        self.tick = 0
        self.misses_in_a_row = 0
        self._room = (-1, -1)   # pairs and rows bridge_pairs's outputs have room for (none made yet)
        self._counts = _ffi.new("int32_t[2]")   # windows answered "no" from their levels, and found again

    def keep(self, image: np.ndarray, fresh: list[int], like: list[int], found_again: int) -> None:
        """After a bridge_pairs call that found found_again kept windows again: fresh,
        the windows it answered "no" from their levels (u0, v0, u1, v1 of each, one after
        the other; their levels in the call's fresh levels; like: the kept window each
        one's levels came from, -1: none), are kept. One whose levels came from a kept
        window takes that one's place (the same view, newer: something moved inside it);
        the others (few after MEMO_PROBE_MISSES in a row) each the place of the one found
        again longest ago once there are BRIDGE_NO_WINDOWS."""
        if found_again:
            self.misses_in_a_row = 0
        for f in range(len(fresh) // 4):
            u0, v0, u1, v1 = fresh[4 * f:4 * f + 4]
            e = like[f]
            if e >= 0:
                self.misses_in_a_row = 0
                np.copyto(self._copies[e], image[v0:v1, u0:u1])
                np.copyto(self._row_tops[e], self._fresh_row_tops[f, :v1 - v0])
            else:
                self.misses_in_a_row += 1
                if not keeps_after(self.misses_in_a_row):
                    continue
                e = self.count if self.count < BRIDGE_NO_WINDOWS else int(self.used.argmin())
                self.count = max(self.count, e + 1)
                copy = image[v0:v1, u0:u1].copy()   # C order: rows one after the other
                self._copies[e] = copy
                self.pixels[e] = _ffi.from_buffer("uint8_t[]", copy)
                self._row_tops[e] = self._fresh_row_tops[f, :v1 - v0].copy()
                self.rects_pointer[4 * e:4 * e + 4] = fresh[4 * f:4 * f + 4]
            row_tops = self.levels[e].row_tops if like[f] >= 0 else _ffi.from_buffer("int16_t[]", self._row_tops[e])
            _ffi.memmove(self.levels + e, self._fresh_levels + f, _ffi.sizeof("wc_levels_t"))
            self.levels[e].row_tops = row_tops
            self.used_pointer[e] = self.tick

    def room(self, pairs: int, rows: int):
        """bridge_pairs's outputs with room for this many pairs, of windows of up to this
        many rows (kept between calls)."""
        if pairs > self._room[0] or rows > self._room[1]:
            self._room = (max(pairs, 2 * self._room[0]), max(rows, self._room[1]))
            pairs, rows = self._room
            self._pairs, self._fresh = _ffi.new("int32_t[]", 2 * pairs), _ffi.new("int32_t[]", 4 * pairs)
            self._fresh_levels, self._fresh_like = _ffi.new("wc_levels_t[]", pairs), _ffi.new("int32_t[]", pairs)
            self._fresh_row_tops = np.empty((pairs, rows), np.int16)
            for f in range(pairs):
                self._fresh_levels[f].row_tops = _ffi.from_buffer("int16_t[]", self._fresh_row_tops[f])
        return self._pairs, self._fresh, self._fresh_levels, self._fresh_like, self._counts


class BridgeMemo:
    """The bridge test's answers kept between frames: the last BRIDGE_MEMO_ENTRIES
    answers of the whole test, by the class, the two pieces and the window's pixels,
    and the windows answered "no" from their levels alone (see the module's text)."""

    def __init__(self) -> None:
        # (class, window, each piece's box, area and outline) → (the window's pixels, the answer); oldest first.
        self._entries: collections.OrderedDict[tuple, tuple[np.ndarray, bool]] = collections.OrderedDict()
        self.misses_in_a_row = 0
        self.answered_no = WindowsAnsweredNo()

    def bridged(self, image: np.ndarray, a: Blob, b: Blob, classifier: ColourClassifier, name: str) -> bool:
        """_bridging_highlight(image, a, b, classifier, name), from memory where the
        pieces and the window's pixels are those of an answer kept."""
        rect = bridge_window(image, a, b)
        key = (name, rect) + tuple((p.rect, p.area, p.contour.shape, p.contour.tobytes()) for p in (a, b))
        u0, v0, u1, v1 = rect
        pixels = image[v0:v1, u0:u1]
        entry = self._entries.get(key)
        if entry is not None and cv2.norm(pixels, entry[0], cv2.NORM_INF) == 0:
            self.misses_in_a_row = 0
            self._entries.move_to_end(key)
            return entry[1]
        self.misses_in_a_row += 1
        answer = _bridging_highlight(image, a, b, classifier, name)
        if keeps_after(self.misses_in_a_row):
            self._entries[key] = (pixels.copy(), answer)
            self._entries.move_to_end(key)
            while len(self._entries) > BRIDGE_MEMO_ENTRIES:
                self._entries.popitem(last=False)
        return answer


def _classless_top_and_class_median(classifier: ColourClassifier, window: np.ndarray, name: str) -> tuple[int, float]:
    """The highest value (brightest channel) of a window's pixels of no class (-1: none),
    and the median value of its pixels of class name (as np.median: the mean of the two
    middle ones for an even count; nan for none), in one pass that also classes them
    through the table's summary (window_components.c's level_stats)."""
    middle = _ffi.new("int32_t[2]")
    top = _kernels.level_stats(classifier.table_pointer, summary_pointer(classifier),
                               _ffi.from_buffer("uint8_t[]", window), window.strides[0],
                               window.shape[1], window.shape[0], classifier.bit[name], middle)
    return top, (math.nan if middle[0] < 0 else (middle[0] + middle[1]) / 2)


def _bridging_highlight(image: np.ndarray, a: Blob, b: Blob, classifier: ColourClassifier, name: str) -> bool:
    """Whether a specular spot, and only a spot, separates a and b (see the module's text)."""
    u0, v0, u1, v1 = bridge_window(image, a, b)
    window = np.ascontiguousarray(image[v0:v1, u0:u1])
    # A spot's core is a classless pixel at least HIGHLIGHT_CORE_ABOVE levels above the
    # level below, which is at least the class's own median (value: the brightest
    # channel, as HSV's): with no classless pixel that bright there is none (the usual
    # answer, found without the HSV, floor and component work below).
    classless_top, class_median = _classless_top_and_class_median(classifier, window, name)
    if classless_top < 0 or classless_top < min(class_median + HIGHLIGHT_CORE_ABOVE, 255):
        return False
    bits = classifier.classify(window)
    ours = (bits & classifier.bit[name]) > 0
    hsv = cv2.cvtColor(window, cv2.COLOR_BGR2HSV)
    value = hsv[:, :, 2].astype(np.int16)
    floor = (floor_pixels(window, classifier.floor_bgr) if classifier.floor_bgr is not None
             else np.zeros(ours.shape, bool))
    # Light added to a surface only brightens it: brighter than both the class and the
    # floor around it (a blend of the two, a blurred edge, lies between them).
    level = float(np.median(value[ours]))
    if floor.any():
        level = max(level, float(np.median(value[floor])))
    sat_floor = classifier.thresholds[classifier.names.index(name)].sat_min
    lit = washed_out_pixels(window, hsv, bits, level, sat_floor, classifier.floor_bgr)
    _, labels = cv2.connectedComponents((ours | lit).astype(np.uint8), connectivity=8)

    def label_of(blob: Blob) -> set[int]:
        at = blob.contour - (u0, v0)
        inside = (at[:, 0] >= 0) & (at[:, 0] < u1 - u0) & (at[:, 1] >= 0) & (at[:, 1] < v1 - v0)
        at = at[inside]
        found = labels[at[:, 1], at[:, 0]]
        return {int(k) for k in found[ours[at[:, 1], at[:, 0]]]}

    shared = label_of(a) & label_of(b)
    for k in shared:
        bridge = lit & (labels == k)
        if not bridge.any():
            continue
        vv, uu = np.nonzero(bridge)
        touches_border = (uu.min() == 0 or vv.min() == 0 or uu.max() == u1 - u0 - 1 or vv.max() == v1 - v0 - 1)
        spot_like = int(bridge.sum()) <= BRIDGE_MAX_FRACTION * (a.area + b.area)
        core = int((value[bridge] >= min(level + HIGHLIGHT_CORE_ABOVE, 255)).sum())
        if spot_like and not touches_border and core > 0:
            return True
    return False


def pairs_to_test(image: np.ndarray, blobs: list[Blob], classifier: ColourClassifier, name: str,
                  answered_no: WindowsAnsweredNo | None = None) -> list[tuple[int, int]]:
    """The pairs (i, j), i < j, of blobs whose bridge test's answer is not "no" at once:
    both outlined, bounding boxes within SPLIT_GAP_PX, and their window not answered
    "no" by its levels alone (_bridging_highlight's early answer); in the order i, then
    j. One C pass over every pair's window (window_components.c's bridge_pairs), which
    takes a window that is one of answered_no's (None: none kept) as "no" at once."""
    n = len(blobs)
    kept = answered_no if answered_no is not None else WindowsAnsweredNo()
    kept.tick += 1
    height, width = image.shape[:2]
    pairs, fresh, fresh_levels, fresh_like, counts = kept.room(n * (n - 1) // 2, height)
    found = _kernels.bridge_pairs(classifier.table_pointer, summary_pointer(classifier),
                                  pixels_pointer(image), width, height, image.strides[0],
                                  _ffi.new("int32_t[]", [c for b in blobs for c in b.rect]),
                                  bytes([b.contour is not None for b in blobs]), n, SPLIT_GAP_PX,
                                  BRIDGE_WINDOW_PAD_PX, HIGHLIGHT_CORE_ABOVE, 255, classifier.bit[name],
                                  kept.count, kept.rects_pointer, kept.pixels, kept.levels, kept.used_pointer,
                                  kept.tick, pairs, fresh, fresh_levels, fresh_like, counts, counts + 1)
    if answered_no is not None and counts[0]:
        answered_no.keep(image, _ffi.unpack(fresh, 4 * counts[0]), _ffi.unpack(fresh_like, counts[0]), counts[1])
    ends = _ffi.unpack(pairs, 2 * found)
    return list(zip(ends[0::2], ends[1::2]))


def join_split_obstacles(image: np.ndarray, found: Found, classifier: ColourClassifier, name: str = "obstacle",
                         memo: BridgeMemo | None = None) -> None:
    """Joins, in place, obstacle blobs that a highlight split (see the module's text):
    the first pair in the order i, then j that is bridged, then again from the start,
    until no pair is; memo: answers of the bridge test kept between frames (None: none)."""
    bridged = memo.bridged if memo is not None else _bridging_highlight
    blobs = found.of(name)
    joined = True
    while joined and len(blobs) >= 2:
        joined = False
        for i, j in pairs_to_test(image, blobs, classifier, name, memo.answered_no if memo is not None else None):
            a, b = blobs[i], blobs[j]
            if not bridged(image, a, b, classifier, name):
                continue
            area = a.area + b.area
            a.u, a.v = (a.u * a.area + b.u * b.area) / area, (a.v * a.area + b.v * b.area) / area
            a.area = area
            a.rect = (min(a.rect[0], b.rect[0]), min(a.rect[1], b.rect[1]),
                      max(a.rect[2], b.rect[2]), max(a.rect[3], b.rect[3]))
            a.contour = cv2.convexHull(np.vstack((a.contour, b.contour)).astype(np.int32)).reshape(-1, 2)
            blobs.remove(b)
            joined = True
            break
