"""Where a camera's sight ends on the field: its image border through its calibration.

Fusion (services/fusion) weighs each camera's sighting of a robot by how far inside
this outline it lies, so a robot leaving one camera's view fades out of that camera's
share smoothly instead of jumping when the camera loses it. The border is sampled at
several points per side, since a lens's distortion bends straight image edges.

The planner, given no field size, takes the field from the outline that comes with the
poses (services/planner/field_walls.py): one camera's, or from fusion the outline of all
its cameras' views together (``views_union_mm``).
"""
from __future__ import annotations

import cv2
import numpy as np

from fieldnav.services.vision.config import Geometry
from fieldnav.services.vision.field_mapping import mapping_for

POINTS_PER_SIDE = 8   # samples of each image edge (a distorted edge is a curve on the field)
UNION_CELL_MM = 5.0   # the raster views are joined on: the joined outline is within a cell of theirs
UNION_MAX_POINTS = 256   # as FieldPoses.view_mm holds


def image_border_px(width: int, height: int, per_side: int = POINTS_PER_SIDE) -> np.ndarray:
    """The image's outer edge (pixel centres at integers: the edge is half a pixel out),
    clockwise in the image from the top-left corner, N×2."""
    u0, v0, u1, v1 = -0.5, -0.5, width - 0.5, height - 0.5
    t = np.linspace(0.0, 1.0, per_side, endpoint=False)
    top = np.column_stack((u0 + t * (u1 - u0), np.full_like(t, v0)))
    right = np.column_stack((np.full_like(t, u1), v0 + t * (v1 - v0)))
    bottom = np.column_stack((u1 - t * (u1 - u0), np.full_like(t, v1)))
    left = np.column_stack((np.full_like(t, u0), v1 - t * (v1 - v0)))
    return np.vstack((top, right, bottom, left))


def view_outline_mm(geometry: Geometry, width: int, height: int, mm_per_px: float) -> list[list[float]]:
    """The image border in field mm; [] when the scale is not known (no millimetres yet)."""
    mapping = mapping_for(geometry, width, height, mm_per_px if mm_per_px > 0 else None)
    if mapping is None:
        return []
    return mapping.to_field(image_border_px(width, height)).tolist()


def views_union_mm(outlines: list[list[list[float]]], cell_mm: float = UNION_CELL_MM) -> list[list[float]]:
    """The outline (field mm) of the largest connected area several views cover together,
    or [] when none has three points. Drawn on a raster of ``cell_mm`` cells and traced
    back (cv2.findContours), simplified to at most UNION_MAX_POINTS points."""
    polygons = [np.asarray(o, dtype=np.float64).reshape(-1, 2) for o in outlines if len(o) >= 3]
    polygons = [p for p in polygons if np.isfinite(p).all()]
    if not polygons:
        return []
    if len(polygons) == 1:
        return polygons[0].tolist()
    low = np.min([p.min(axis=0) for p in polygons], axis=0) - 2 * cell_mm
    high = np.max([p.max(axis=0) for p in polygons], axis=0) + 2 * cell_mm
    cols, rows = (int(n) for n in np.ceil((high - low) / cell_mm))
    covered = np.zeros((rows, cols), np.uint8)
    shift = 8
    cv2.fillPoly(covered, [np.round((p - low) / cell_mm * (1 << shift)).astype(np.int32) for p in polygons], 1,
                 lineType=cv2.LINE_8, shift=shift)
    contours, _ = cv2.findContours(covered, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    outline = max(contours, key=cv2.contourArea)
    tolerance_px = 1.0
    while len(outline) > UNION_MAX_POINTS:
        outline = cv2.approxPolyDP(outline, tolerance_px, closed=True)
        tolerance_px *= 2
    return (outline.reshape(-1, 2) * cell_mm + low).tolist()
