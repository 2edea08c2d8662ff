"""Obstacles several cameras saw, merged: the union of their outlines.

An obstacle that lies across a camera's image edge is reported by that camera as the
part it sees (its outline runs along the edge); the next camera sees another part,
or all of it. Outlines from different cameras whose bounding boxes meet are painted
into one mask at ``RASTER_MM`` per cell (OpenCV ``fillPoly``) and read back as the
mask's connected outlines (``findContours``): one obstacle per region, its centroid
from the outline's moments, its area the region's cells, its radius area-equivalent
(as vision reports them, thesis 3.3.3). A hole inside a united region is not
subtracted (obstacles are solid). Obstacles only one camera saw pass through unchanged.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from fieldnav.core.messages import Obstacle

RASTER_MM = 1.0          # mask cell size; vision's outlines are good to about one pixel (3 mm)
OUTLINE_TOLERANCE_MM = 1.0   # the merged outline is simplified this much (Douglas-Peucker)
DISC_VERTICES = 48       # an obstacle reported without an outline is painted as this polygon
# fillPoly fills every cell whose centre lies on the outline, so a filled region is half a
# cell larger all round (as services/field_emu/render.py notes); its radius is given back.
FILL_GROWTH_CELLS = 0.5


def outline_of(o: Obstacle) -> np.ndarray:
    if len(o.contour_mm) >= 3:
        return np.asarray(o.contour_mm, dtype=float)
    a = np.linspace(0.0, 2.0 * math.pi, DISC_VERTICES, endpoint=False)
    return np.column_stack((o.x_mm + o.radius_mm * np.cos(a), o.y_mm + o.radius_mm * np.sin(a)))


def _boxes_meet(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all(a.min(axis=0) <= b.max(axis=0) + RASTER_MM) and np.all(b.min(axis=0) <= a.max(axis=0) + RASTER_MM))


def _union(outlines: list[np.ndarray]) -> list[Obstacle]:
    points = np.vstack(outlines)
    origin = points.min(axis=0) - 2 * RASTER_MM
    size = np.ceil((points.max(axis=0) - origin) / RASTER_MM).astype(int) + 3
    mask = np.zeros((size[1], size[0]), np.uint8)
    shift = 4   # fixed-point fraction bits for fillPoly: outlines keep sub-cell positions
    for o in outlines:   # one at a time: fillPoly given several fills their overlap as a hole (even-odd)
        cv2.fillPoly(mask, [np.round((o - origin) / RASTER_MM * (1 << shift)).astype(np.int32)], 255, cv2.LINE_8, shift)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    merged = []
    for c in contours:
        m = cv2.moments(c)
        if m["m00"] <= 0:
            continue
        # The region's cells by Pick's theorem (cells = area inside the chain of boundary
        # cell centres + half the boundary cells + 1), exact for a region without holes.
        area_mm2 = (m["m00"] + len(c) / 2.0 + 1.0) * RASTER_MM ** 2
        # Cell k's centre is at field origin + k·RASTER_MM (fillPoly's pixel centres are integers).
        cx, cy = np.array([m["m10"], m["m01"]]) / m["m00"] * RASTER_MM + origin
        outline = cv2.approxPolyDP(c, OUTLINE_TOLERANCE_MM / RASTER_MM, True).reshape(-1, 2) * RASTER_MM + origin
        merged.append(Obstacle(x_mm=float(cx), y_mm=float(cy),
                               radius_mm=math.sqrt(area_mm2 / math.pi) - FILL_GROWTH_CELLS * RASTER_MM,
                               contour_mm=outline.tolist()))
    return merged


def merge_obstacles(per_camera: list[list[Obstacle]]) -> list[Obstacle]:
    """One list of obstacles from each camera's list: overlapping ones united."""
    items = [(cam, o, outline_of(o)) for cam, obstacles in enumerate(per_camera) for o in obstacles]
    group = list(range(len(items)))     # union-find over obstacles of different cameras whose boxes meet

    def root(i: int) -> int:
        while group[i] != i:
            group[i] = group[group[i]]
            i = group[i]
        return i

    for i in range(len(items)):
        for j in range(i + 1, len(items)):
            if items[i][0] != items[j][0] and _boxes_meet(items[i][2], items[j][2]):
                group[root(i)] = root(j)
    members: dict[int, list[int]] = {}
    for i in range(len(items)):
        members.setdefault(root(i), []).append(i)
    merged: list[Obstacle] = []
    for indices in members.values():
        if len(indices) == 1:
            merged.append(items[indices[0]][1])
        else:
            merged.extend(_union([items[i][2] for i in indices]))
    return merged
