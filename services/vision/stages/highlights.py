"""Highlights inside a patch: specular spots (saturated, washed-out pixels) bite holes
into a patch's colour class and pull its centroid away from the spot (issue #15: up
to 7 mm and 8.5° of heading).

A patch blob is re-measured when it fills less of its bounding ellipse than
FULL_FILL (a whole disc fills it): its centroid becomes that of every pixel within
RECENTRE_REACH × the patch radius of it that is of its class or a highlight
(brightest channel ≥ HIGHLIGHT_MIN_LEVEL and HIGHLIGHT_ABOVE_FLOOR above the floor's,
below the class's saturation floor),
RECENTRE_ROUNDS times. Around a patch lies the robot's dark body, which is neither,
so the disc holds the patch and its highlights only.

A highlight across a thin obstacle splits it in two blobs: obstacle blobs whose
outlines come within SPLIT_GAP_PX of each other with at least SPLIT_MIN_HIGHLIGHT_PX
highlight pixels on the shortest segment between them are joined into one (areas
added, centroids area-weighted, outlines' convex hull).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from fieldnav.services.vision.colour_classes import ColourClassifier
from fieldnav.services.vision.stages.blobs import Blob, Found

FULL_FILL = 0.9              # area / (π/4 · bounding box w · h) of a patch that needs no re-measuring
HIGHLIGHT_MIN_LEVEL = 200    # grey levels, brightest channel
HIGHLIGHT_ABOVE_FLOOR = 20   # grey levels above the floor's brightest channel
HIGHLIGHT_MAX_LEVEL = 250    # the level asked never exceeds this
RECENTRE_REACH = 1.15        # × patch radius
RECENTRE_ROUNDS = 2
PATCH_CLASSES = ("rear_patch", "front_patch")
SPLIT_GAP_PX = 6             # bounding boxes this close may be one obstacle split by a highlight
SPLIT_MIN_HIGHLIGHT_PX = 2   # highlight pixels on the segment between them that make them one


def _highlights(window: np.ndarray, sat_floor: int, floor_bgr) -> np.ndarray:
    """Bright, washed-out pixels, brighter than the floor (a bright floor is no highlight)."""
    level = HIGHLIGHT_MIN_LEVEL if floor_bgr is None else max(HIGHLIGHT_MIN_LEVEL, max(floor_bgr) + HIGHLIGHT_ABOVE_FLOOR)
    hsv = cv2.cvtColor(np.ascontiguousarray(window), cv2.COLOR_BGR2HSV)
    return (hsv[:, :, 2] >= min(level, HIGHLIGHT_MAX_LEVEL)) & (hsv[:, :, 1] < sat_floor)


def _fill(b: Blob) -> float:
    w, h = b.rect[2] - b.rect[0], b.rect[3] - b.rect[1]
    return b.area / (math.pi / 4.0 * w * h)


def recentre(image: np.ndarray, b: Blob, classifier: ColourClassifier, name: str, radius_px: float) -> None:
    """Moves b's centroid to that of its class and highlight pixels near it."""
    height, width = image.shape[:2]
    sat_floor = classifier.thresholds[classifier.names.index(name)].sat_min
    bit = classifier.bit[name]
    reach = RECENTRE_REACH * radius_px
    u, v = b.u, b.v
    for _ in range(RECENTRE_ROUNDS):
        u0, v0 = max(0, int(math.floor(u - reach))), max(0, int(math.floor(v - reach)))
        u1, v1 = min(width, int(math.ceil(u + reach)) + 1), min(height, int(math.ceil(v + reach)) + 1)
        window = np.ascontiguousarray(image[v0:v1, u0:u1])
        highlight = _highlights(window, sat_floor, classifier.floor_bgr)
        member = ((classifier.classify(window) & bit) > 0) | highlight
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
    for name in PATCH_CLASSES:
        for b in found.of(name):
            if _fill(b) >= FULL_FILL:
                continue
            radius = (patch_radius_mm / mapping.mm_per_px_at(b.u, b.v) if mapping is not None
                      else max(b.rect[2] - b.rect[0], b.rect[3] - b.rect[1]) / 2.0)
            recentre(image, b, classifier, name, radius)


def _bridged(image: np.ndarray, a: Blob, b: Blob, sat_floor: int, floor_bgr) -> bool:
    """Whether a highlight bridges a and b: their outlines' nearest vertices lie within
    SPLIT_GAP_PX, and at least SPLIT_MIN_HIGHLIGHT_PX of the pixels on the segment
    between them are highlights."""
    if a.contour is None or b.contour is None:
        return False
    d = np.linalg.norm(a.contour[:, None, :].astype(float) - b.contour[None, :, :].astype(float), axis=2)
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    if d[i, j] > SPLIT_GAP_PX:
        return False
    steps = max(2, int(math.ceil(d[i, j])) + 1)
    line = np.linspace(a.contour[i], b.contour[j], steps).round().astype(int)
    height, width = image.shape[:2]
    line = line[(line[:, 0] >= 0) & (line[:, 0] < width) & (line[:, 1] >= 0) & (line[:, 1] < height)]
    pixels = image[line[:, 1], line[:, 0]].reshape(1, -1, 3)
    return int(_highlights(pixels, sat_floor, floor_bgr).sum()) >= SPLIT_MIN_HIGHLIGHT_PX


def join_split_obstacles(image: np.ndarray, found: Found, classifier: ColourClassifier, name: str = "obstacle") -> None:
    """Joins, in place, obstacle blobs that a highlight split (see the module's text)."""
    blobs = found.of(name)
    if len(blobs) < 2:
        return
    sat_floor = classifier.thresholds[classifier.names.index(name)].sat_min
    joined = True
    while joined:
        joined = False
        for i, a in enumerate(blobs):
            for b in blobs[i + 1:]:
                near = max(a.rect[0] - b.rect[2], b.rect[0] - a.rect[2], a.rect[1] - b.rect[3], b.rect[1] - a.rect[3])
                if near > SPLIT_GAP_PX or not _bridged(image, a, b, sat_floor, classifier.floor_bgr):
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
            if joined:
                break
