"""Blob checks: a blob is kept as a patch, the goal or an obstacle only if its size
and shape can be that thing (issue #15: a floor that leaked into a class once made
one blob of the whole image, reported as the goal or as a 676 mm obstacle).

- Patches (rear, front): with the scale known, an area within PATCH_AREA_RANGE of
  the painted disc's (a highlight may bite out half; 9 px of motion blur over a
  small patch at 4.5 mm/px makes it 2.5 times as large).
- Goal: at most GOAL_MAX_IMAGE_FRACTION of the image, and disc-like: it fills at
  least GOAL_MIN_FILL of its bounding box (a disc fills π/4) with an aspect ratio
  of at most GOAL_MAX_ASPECT.
- Obstacles: at most OBSTACLE_MAX_IMAGE_FRACTION of the image, and not spanning
  nearly all of it both ways (OBSTACLE_MAX_SPAN_FRACTION): the field itself is
  never an obstacle; with the scale known, at least OBSTACLE_MIN_RADIUS_MM in
  area-equivalent radius (smaller red specks — a blurred, compressed orange edge
  — are no obstacle a robot must avoid).
"""
from __future__ import annotations

import math

from fieldnav.services.vision.config import MarkerConfig
from fieldnav.services.vision.stages.blobs import Blob, Found

PATCH_AREA_RANGE = (0.3, 4.0)        # × the painted patch's area in pixels
GOAL_MAX_IMAGE_FRACTION = 0.05       # of the image's pixels
GOAL_MIN_FILL = 0.5                  # blob area / bounding-box area (a disc: 0.785)
GOAL_MAX_ASPECT = 2.0                # long side / short side of the bounding box
OBSTACLE_MAX_IMAGE_FRACTION = 0.25
OBSTACLE_MAX_SPAN_FRACTION = 0.9     # of the image's width and of its height at once
OBSTACLE_MIN_RADIUS_MM = 15.0        # area-equivalent; below a golf ball's 21.5 mm
PATCH_CLASSES = ("rear_patch", "front_patch")


def _box(b: Blob) -> tuple[int, int]:
    return b.rect[2] - b.rect[0], b.rect[3] - b.rect[1]


def plausible_goal(b: Blob, image_px: int) -> bool:
    w, h = _box(b)
    return (b.area <= GOAL_MAX_IMAGE_FRACTION * image_px and b.area >= GOAL_MIN_FILL * w * h
            and max(w, h) <= GOAL_MAX_ASPECT * min(w, h))


def plausible_obstacle(b: Blob, width: int, height: int, mapping) -> bool:
    w, h = _box(b)
    spans_all = w >= OBSTACLE_MAX_SPAN_FRACTION * width and h >= OBSTACLE_MAX_SPAN_FRACTION * height
    if mapping is not None and math.sqrt(b.area / math.pi) * mapping.mm_per_px_at(b.u, b.v) < OBSTACLE_MIN_RADIUS_MM:
        return False
    return b.area <= OBSTACLE_MAX_IMAGE_FRACTION * width * height and not spans_all


def patch_areas(marker: MarkerConfig, mm_per_px: float) -> tuple[float, float]:
    """The least and largest area (px) of a patch blob where the scale is mm_per_px."""
    expected = math.pi * (marker.patch_radius_mm / mm_per_px) ** 2
    return PATCH_AREA_RANGE[0] * expected, PATCH_AREA_RANGE[1] * expected


def plausible_patch(b: Blob, mapping, marker: MarkerConfig) -> bool:
    if mapping is None:
        return True
    low, high = patch_areas(marker, mapping.mm_per_px_at(b.u, b.v))
    return low <= b.area <= high


def checked(found: Found, mapping, marker: MarkerConfig, width: int, height: int) -> Found:
    """The finds without blobs that cannot be what their class says (other classes as they are)."""
    out = Found()
    for name, blobs in found.blobs.items():
        if name == "goal":
            blobs = [b for b in blobs if plausible_goal(b, width * height)]
        elif name == "obstacle":
            blobs = [b for b in blobs if plausible_obstacle(b, width, height, mapping)]
        elif name in PATCH_CLASSES:
            uniform = None if mapping is None else mapping.uniform_mm_per_px
            if uniform is not None:   # plausible_patch with the scale taken once
                low, high = patch_areas(marker, uniform)
                blobs = [b for b in blobs if low <= b.area <= high]
            else:
                blobs = [b for b in blobs if plausible_patch(b, mapping, marker)]
        out.add(name, blobs)
    return out
