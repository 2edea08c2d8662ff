"""The field's edges as walls: no navigator drives out of the camera's view.

Vision loses a robot that leaves the picture (thesis 3.2: the overhead camera is the
only sensor), so the field's boundary is an obstacle like any other.  The planner
knows the field as the scene's ``field_size_mm`` (camera pixels x mm per pixel,
centred on the origin): the lockstep runner passes the scene's in both --truth and
vision modes, the live planner takes ``--field-mm W,H`` (the launcher passes the
topology's scene's).  Perception then carries outline points along the four edges,
owned by four pseudo-obstacles after the real ones, so the closest-point, pie and
classical models see them; the circles model (thesis 2.5.3, centres and radii only)
does not.
"""
from __future__ import annotations

import math

import numpy as np

WALL_POINT_SPACING_MM = 10.0   # as the fallback outlines of perception.py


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


def inside_field(field_size_mm: tuple[float, float] | None, x_mm: float, y_mm: float) -> bool:
    """Whether a point lies on the field (always, when the field is not known)."""
    if field_size_mm is None:
        return True
    return abs(x_mm) <= field_size_mm[0] / 2 and abs(y_mm) <= field_size_mm[1] / 2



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
