"""Image pixels ↔ field millimetres.

Two cameras (DESIGN.md §2):

- ``Orthographic``: the uncalibrated default, a camera looking straight down at the
  field centre: x = (u - W/2)·s, y = (H/2 - v)·s, (u, v) pixel centres as in OpenCV
  moments; s in mm per pixel, known or measured from the robot's patch spacing
  (thesis 3.3.1).
- ``Projective``: a calibrated camera. Lens distortion (OpenCV's Brown–Conrady
  model, from ``cv2.calibrateCamera``) is removed from the pixel first, then a plane
  homography maps the undistorted pixel to the floor (Hartley & Zisserman,
  "Multiple View Geometry", §4.1: x ~ H·u in homogeneous coordinates).

The pipeline's last stage (after ``stages/``) is here too: robots (patch pairs),
goal and obstacles (blobs) from pixels into field millimetres (``pair_poses``,
``goal_in_field``, ``obstacles_in_field``). The uncalibrated camera's scale, measured
from the robots' patch spacing, is ``scale.RobustScale``.
"""
from __future__ import annotations

import collections
import math

import cv2
import numpy as np

from fieldnav.core.geometry import image_centre_px
from fieldnav.core.messages import Goal, Obstacle
from fieldnav.services.vision.config import Geometry


class Orthographic:
    def __init__(self, width: int, height: int, mm_per_px: float):
        self.width, self.height = width, height
        self.mm_per_px = float(mm_per_px)
        # The scale at every pixel, where it is the same everywhere (Projective: None):
        # stages that need one per patch or robot take it once instead of asking each.
        self.uniform_mm_per_px = self.mm_per_px
        self.centre_px = self._centre_u, self._centre_v = image_centre_px(width, height)
        self._centre = np.array(self.centre_px)
        self._flip = np.array([mm_per_px, -mm_per_px])

    def to_field(self, uv: np.ndarray) -> np.ndarray:
        """N×2 pixels → N×2 field mm."""
        return (np.asarray(uv, dtype=float).reshape(-1, 2) - self._centre) * self._flip

    def to_image(self, xy: np.ndarray) -> np.ndarray:
        return np.asarray(xy, dtype=float).reshape(-1, 2) / self._flip + self._centre

    def point_to_field(self, u: float, v: float) -> tuple[float, float]:
        """One pixel → field mm: to_field's arithmetic on plain floats (no array to build)."""
        s = self.mm_per_px
        return (u - self._centre_u) * s, (v - self._centre_v) * -s

    def mm_per_px_at(self, u: float, v: float) -> float:
        return self.mm_per_px


class Projective:
    def __init__(self, width: int, height: int, geometry: Geometry):
        if geometry.homography is None:
            raise ValueError("a projective mapping needs a homography")
        self.width, self.height = width, height
        self._h = np.array(geometry.homography, dtype=float)
        self._h_inv = np.linalg.inv(self._h)
        self._k = None if geometry.camera_matrix is None else np.array(geometry.camera_matrix, dtype=float)
        self._dist = np.array(geometry.distortion, dtype=float) if geometry.distortion else None
        # Nominal scale at the image centre: sizes windows and the coarse grid.
        self.mm_per_px = self.mm_per_px_at(width / 2.0, height / 2.0)
        self.uniform_mm_per_px = None   # it changes across the view: ask mm_per_px_at

    def _undistort(self, uv: np.ndarray) -> np.ndarray:
        if self._dist is None:
            return uv
        pts = uv.reshape(-1, 1, 2).astype(np.float64)
        return cv2.undistortPoints(pts, self._k, self._dist, P=self._k).reshape(-1, 2)

    def _distort(self, uv: np.ndarray) -> np.ndarray:
        if self._dist is None:
            return uv
        normalised = (np.linalg.inv(self._k) @ np.column_stack((uv, np.ones(len(uv)))).T).T
        projected, _ = cv2.projectPoints(normalised.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self._k, self._dist)
        return projected.reshape(-1, 2)

    def to_field(self, uv: np.ndarray) -> np.ndarray:
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        return cv2.perspectiveTransform(self._undistort(uv).reshape(-1, 1, 2), self._h).reshape(-1, 2)

    def to_image(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return self._distort(cv2.perspectiveTransform(xy.reshape(-1, 1, 2), self._h_inv).reshape(-1, 2))

    def point_to_field(self, u: float, v: float) -> tuple[float, float]:
        (x, y), = self.to_field(np.array([[u, v]])).tolist()
        return x, y

    def mm_per_px_at(self, u: float, v: float) -> float:
        """√|det J| of the pixel → field map at (u, v): the local linear scale."""
        d = 0.5
        p = self.to_field(np.array([[u - d, v], [u + d, v], [u, v - d], [u, v + d]]))
        ju, jv = (p[1] - p[0]) / (2 * d), (p[3] - p[2]) / (2 * d)
        return math.sqrt(abs(ju[0] * jv[1] - ju[1] * jv[0]))


def mapping_for(geometry: Geometry, width: int, height: int, mm_per_px: float | None):
    """The calibrated mapping if there is one, else orthographic at the given scale
    (None when the scale is not known yet)."""
    if geometry.homography is not None:
        return Projective(width, height, geometry)
    return Orthographic(width, height, mm_per_px) if mm_per_px else None


def pair_poses(pairs, mapping) -> list[tuple[float, float, float]]:
    """Robots in the field, (x_mm, y_mm, theta_rad) per pair (rear and front patch
    blobs with u, v): centre = midpoint of the mapped patches, heading = rear → front."""
    # A flat list: numpy reads it faster than one of pairs.
    uv = np.array([c for p in pairs for c in (p.rear.u, p.rear.v, p.front.u, p.front.v)])
    ends = mapping.to_field(uv).reshape(-1, 4)
    return [((rx + fx) / 2.0, (ry + fy) / 2.0, math.atan2(fy - ry, fx - rx)) for rx, ry, fx, fy in ends.tolist()]


def goal_in_field(blobs, mapping) -> Goal | None:
    """The largest blob (area px, centroid u, v) as the goal, radius area-equivalent."""
    if not blobs:
        return None
    g = max(blobs, key=lambda b: b.area)
    gx, gy = mapping.point_to_field(g.u, g.v)
    return Goal(x_mm=gx, y_mm=gy, radius_mm=math.sqrt(g.area / math.pi) * mapping.mm_per_px_at(g.u, g.v))


OUTLINES_KEPT = 256   # obstacle outlines kept in field mm (a clutter world's 14 under a few masks each)


class FieldOutlines:
    """Obstacle outlines in field mm, by their pixels, for an orthographic mapping: a
    static obstacle's outline comes again frame after frame (the outline memo's), and
    numpy's mapping of a few dozen points costs several times a look-up. A read-only
    outline (the pipeline's, which blobs and memories share: ``components._outline``)
    is also found by the array itself, without reading its bytes. Each answer is new
    lists (messages are changed in place downstream) of the same numbers."""

    def __init__(self) -> None:
        self._kept: collections.OrderedDict[tuple, tuple[tuple[float, float], ...]] = collections.OrderedDict()
        # id of a read-only outline → (the outline, its mapping's scale and size, its points); oldest first.
        self._by_array: collections.OrderedDict[int, tuple] = collections.OrderedDict()

    def outline_mm(self, contour: np.ndarray, mapping) -> list[list[float]]:
        if mapping.uniform_mm_per_px is None:   # a calibrated view: no memory, as each point maps its own way
            return mapping.to_field(contour).tolist()
        view = (mapping.mm_per_px, mapping.width, mapping.height)
        shared = not contour.flags.writeable
        if shared:
            seen = self._by_array.get(id(contour))
            if seen is not None and seen[0] is contour and seen[1] == view:
                return [[x, y] for x, y in seen[2]]
        key = view + (contour.dtype.str, contour.shape, contour.tobytes())
        kept = self._kept.get(key)
        if kept is None:
            kept = self._kept[key] = tuple(map(tuple, mapping.to_field(contour).tolist()))
            if len(self._kept) > OUTLINES_KEPT:
                self._kept.popitem(last=False)
        else:
            self._kept.move_to_end(key)
        if shared:   # kept with the array, so that its id is not another's while it is here
            self._by_array[id(contour)] = (contour, view, kept)
            if len(self._by_array) > OUTLINES_KEPT:
                self._by_array.popitem(last=False)
        return [[x, y] for x, y in kept]


def obstacles_in_field(blobs, mapping, outlines: FieldOutlines | None = None) -> list[Obstacle]:
    """Each blob (area px, centroid u, v, outline contour px) as an obstacle: centroid,
    area-equivalent radius and outline in field mm (outlines: those mapped before)."""
    obstacles = []
    for b in blobs:
        ox, oy = mapping.point_to_field(b.u, b.v)
        obstacles.append(Obstacle(x_mm=ox, y_mm=oy,
                                  radius_mm=math.sqrt(b.area / math.pi) * mapping.mm_per_px_at(b.u, b.v),
                                  contour_mm=(mapping.to_field(b.contour).tolist() if outlines is None
                                              else outlines.outline_mm(b.contour, mapping))))
    return obstacles
