"""Plane geometry shared by every floor: angles, polygon areas, circle outlines, the
image centre an overhead camera puts the field origin at."""
from __future__ import annotations

import math

import numpy as np

MIN_CIRCLE_OUTLINE_POINTS = 12   # even a tiny circle keeps a recognisable outline


def image_centre_px(width_px: int, height_px: int) -> tuple[float, float]:
    """The geometric centre of a width × height image with pixel centres on integers
    (as OpenCV's moments count them): pixel (u, v) covers u - ½ … u + ½, so the image
    spans -½ … W - ½ and its centre is ((W - 1)/2, (H - 1)/2). The uncalibrated
    overhead camera looks down at the field origin there (DESIGN.md §2)."""
    return (width_px - 1) / 2.0, (height_px - 1) / 2.0


def wrap_angle(angle_rad: float) -> float:
    """An angle folded into (-π, π]."""
    return math.pi - (math.pi - angle_rad) % (2.0 * math.pi)


def wrap_angles(angles_rad: np.ndarray) -> np.ndarray:
    """Angles folded into (-π, π], element-wise."""
    return math.pi - np.mod(math.pi - angles_rad, 2.0 * math.pi)


def polygon_area(vertices) -> float:
    """Signed area by the shoelace formula: positive when the vertices run counter-clockwise."""
    pts = np.asarray(vertices, dtype=float)
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def circle_outline(x_mm: float, y_mm: float, radius_mm: float, spacing_mm: float) -> np.ndarray:
    """Points (N×2, mm) round a circle, at most spacing_mm apart."""
    n = max(MIN_CIRCLE_OUTLINE_POINTS, int(math.ceil(2.0 * math.pi * radius_mm / spacing_mm)))
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.column_stack((x_mm + radius_mm * np.cos(a), y_mm + radius_mm * np.sin(a)))
