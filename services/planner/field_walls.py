"""The field's edges as walls: no navigator drives out of the camera's view.

Vision loses a robot that leaves the picture (thesis 3.2: the overhead camera is the
only sensor), so the field's boundary is an obstacle like any other.  The planner
knows the field as the scene's ``field_size_mm`` (camera pixels x mm per pixel,
centred on the origin): the lockstep runner passes the scene's in both --truth and
vision modes, the live planner takes ``--field-mm W,H`` (the launcher passes the
topology's scene's).  With no size given, the live planner takes the calibrated view's:
the largest field centred on the origin (DESIGN.md: the origin is the field's centre)
inside the camera's sight, which vision sends with its poses (``FieldPoses.view_mm``, the
image border through the calibration; fusion sends the union of its cameras').
Perception then carries outline points along the four edges,
owned by four pseudo-obstacles after the real ones, so the closest-point, pie and
classical models see them; the circles model (thesis 2.5.3, centres and radii only)
does not.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

WALL_POINT_SPACING_MM = 10.0   # as the fallback outlines of perception.py
VIEW_CELL_MM = 5.0             # the raster the field inside a view is found on: its edges up to 2 cells inside
VIEW_REACH_MM = 20_000.0       # a view reaching further from the origin is looked at this far only


def field_wall_points(field_size_mm: tuple[float, float],
                      spacing_mm: float = WALL_POINT_SPACING_MM) -> list[np.ndarray]:
    """Points along the bottom, right, top and left edges of a field centred on the origin."""
    return list(_edges(float(field_size_mm[0]), float(field_size_mm[1]), float(spacing_mm)))


_CACHE: dict[tuple, list[np.ndarray]] = {}


def _edges(width: float, height: float, spacing: float) -> list[np.ndarray]:
    key = (width, height, spacing)
    if key not in _CACHE:
        hw, hh = width / 2, height / 2
        corners = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
        edges = []
        for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1]):
            n = max(1, int(math.ceil(math.hypot(bx - ax, by - ay) / spacing)))
            t = np.arange(n)[:, None] / n
            edge = np.array([ax, ay]) + t * np.array([bx - ax, by - ay])
            edge.flags.writeable = False   # shared by every caller: nobody may change it
            edges.append(edge)
        _CACHE[key] = edges
    return _CACHE[key]


def field_in_view(view_mm, cell_mm: float = VIEW_CELL_MM) -> tuple[float, float] | None:
    """The largest field (width, height mm) centred on the origin inside a view outline
    (field mm, in order round it), or None: fewer than three finite points, or the origin
    not in sight.

    The outline is rasterised (cv2.fillPoly, which takes in the cells its edges touch)
    and eroded by a cell, so that every cell kept has its centre inside; the field is the
    rectangle between kept cells' centres, symmetric about the origin, of most area: per
    column the run of kept cells through y = 0 (the shorter of its halves), then per
    half-width the smallest of those runs."""
    points = np.asarray(view_mm, dtype=np.float64).reshape(-1, 2) if len(view_mm) else np.zeros((0, 2))
    if len(points) < 3 or not np.isfinite(points).all():
        return None
    reach = np.minimum(np.abs(points).max(axis=0), VIEW_REACH_MM)
    half_cols, half_rows = (int(math.ceil(r / cell_mm)) for r in reach)
    if half_cols == 0 or half_rows == 0:
        return None
    inside = np.zeros((2 * half_rows, 2 * half_cols), np.uint8)
    # Cell (row, col) spans x from (col - half_cols) * cell_mm, y likewise: its centre is pixel (col, row).
    shift = 8
    pixels = (points / cell_mm + (half_cols - 0.5, half_rows - 0.5)) * (1 << shift)
    cv2.fillPoly(inside, [np.round(pixels).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=shift)
    inside = cv2.erode(inside, np.ones((3, 3), np.uint8), borderValue=0)
    blocked_up = inside[half_rows:] == 0
    blocked_down = inside[half_rows - 1::-1] == 0
    up = np.where(blocked_up.any(axis=0), blocked_up.argmax(axis=0), half_rows)
    down = np.where(blocked_down.any(axis=0), blocked_down.argmax(axis=0), half_rows)
    run = np.minimum(up, down)                       # cells each side of y = 0, per column
    pair = np.minimum(run[half_cols - 1::-1], run[half_cols:])   # columns -k-1 and k, k = 0, 1, ...
    half_height = np.minimum.accumulate(pair)
    area = np.arange(1, half_cols + 1) * half_height
    k = int(area.argmax())
    if area[k] == 0:
        return None
    # To the outermost kept cells' centres: a kept cell's centre is inside, not all of it.
    return (2.0 * (k + 0.5) * cell_mm, 2.0 * (float(half_height[k]) - 0.5) * cell_mm)


class FieldFromView:
    """The field of the newest view outline (``field_in_view``), found again only when the
    outline has moved by a cell or more from the one it was found in (a scale measured
    from the robots' patches moves it a little every frame); None until a view is known."""

    def __init__(self) -> None:
        self._outline: list | None = None
        self.field_size_mm: tuple[float, float] | None = None

    def update(self, view_mm: list) -> bool:
        """Take a message's outline (empty: no news); whether the field changed."""
        if not view_mm or view_mm == self._outline:
            return False
        if self._outline is not None and len(view_mm) == len(self._outline) and all(
                abs(x - x0) < VIEW_CELL_MM and abs(y - y0) < VIEW_CELL_MM
                for (x, y), (x0, y0) in zip(view_mm, self._outline)):
            return False
        self._outline = view_mm
        field, self.field_size_mm = self.field_size_mm, field_in_view(view_mm)
        return field != self.field_size_mm


def thesis_blind(navigator):
    """The navigator, seeing no field walls: the thesis's robot sensed red obstacles only
    (3.3.3), and its chapter 4 outcomes rest on that (experiment 9's robot is repelled
    round the open field). The judge still counts leaving the field as a collision."""
    import dataclasses
    import functools

    @functools.wraps(navigator)
    def navigate(perception, params, state, now_s):
        if perception.field_size_mm is not None:
            perception = dataclasses.replace(perception, field_size_mm=None)
        return navigator(perception, params, state, now_s)
    return navigate
