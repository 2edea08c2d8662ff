"""Where a field point lands in the overhead image, for drawing on frames.

With the uncalibrated orthographic camera (DESIGN.md §2) the field centre is the
image's geometric centre: x_mm = (u - (W-1)/2) * mm_per_px, y_mm = ((H-1)/2 - v) * mm_per_px,
with (u, v) pixel centres on integers as in OpenCV moments (``image_centre_px``). Field y points up, image v points down,
so angles flip sign on the way into the image.

OpenCV draws with integer coordinates; passing them multiplied by 2**DRAW_SHIFT
together with ``shift=DRAW_SHIFT`` keeps sub-pixel positions, which is what makes
anti-aliased lines and circles look smooth instead of stair-stepped.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fieldnav.core.geometry import image_centre_px

DRAW_SHIFT = 4  # fractional bits of OpenCV drawing coordinates (1/16 pixel)
_DRAW_SCALE = 1 << DRAW_SHIFT


def fixed_point(u: float, v: float) -> tuple[int, int]:
    """A pixel position in OpenCV's fixed-point drawing coordinates (use shift=DRAW_SHIFT)."""
    return int(round(u * _DRAW_SCALE)), int(round(v * _DRAW_SCALE))


def fixed_length(length_px: float) -> int:
    return int(round(length_px * _DRAW_SCALE))


@dataclass(frozen=True)
class FieldToImage:
    width_px: int
    height_px: int
    mm_per_px: float

    def __post_init__(self) -> None:
        if not (self.mm_per_px > 0 and math.isfinite(self.mm_per_px)):
            raise ValueError(f"mm_per_px must be a positive number, got {self.mm_per_px!r}")

    def pixel(self, x_mm: float, y_mm: float) -> tuple[float, float]:
        cu, cv = image_centre_px(self.width_px, self.height_px)
        return x_mm / self.mm_per_px + cu, cv - y_mm / self.mm_per_px

    def pixels(self, xy_mm: np.ndarray) -> np.ndarray:
        """N×2 field points (mm) to N×2 image points (u, v), float."""
        xy = np.asarray(xy_mm, dtype=float).reshape(-1, 2)
        cu, cv = image_centre_px(self.width_px, self.height_px)
        return np.column_stack((xy[:, 0] / self.mm_per_px + cu, cv - xy[:, 1] / self.mm_per_px))

    def length_px(self, length_mm: float) -> float:
        return length_mm / self.mm_per_px

    @staticmethod
    def direction(angle_rad: float) -> tuple[float, float]:
        """Unit image vector (du, dv) of a field direction (CCW from +x, y up)."""
        return math.cos(angle_rad), -math.sin(angle_rad)

    @staticmethod
    def image_angle_deg(angle_rad: float) -> float:
        """A field angle as OpenCV's ellipse angle (degrees, clockwise in the image)."""
        return -math.degrees(angle_rad)
