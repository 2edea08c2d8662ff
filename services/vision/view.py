"""Where a camera's sight ends on the field: its image border through its calibration.

Fusion (services/fusion) weighs each camera's sighting of a robot by how far inside
this outline it lies, so a robot leaving one camera's view fades out of that camera's
share smoothly instead of jumping when the camera loses it. The border is sampled at
several points per side, since a lens's distortion bends straight image edges.
"""
from __future__ import annotations

import numpy as np

from fieldnav.services.vision.config import Geometry
from fieldnav.services.vision.field_mapping import mapping_for

POINTS_PER_SIDE = 8   # samples of each image edge (a distorted edge is a curve on the field)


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
