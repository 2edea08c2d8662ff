"""A global plan on an occupancy grid: rasterise obstacles, inflate by the robot, A*.

Used twice: by the hybrid navigator (sub-goals on the grid of what it sees) and by
``fieldnav bench nav`` (the optimal path length of a generated world, from the
scene's ground truth).  It lives here, not in fieldnav.sim, because services may
not import the simulator (docs/architecture.md: floors).

The grid covers the field (origin at its centre, x right, y up, as everywhere); the
field's edges are walls.  A cell is free when the robot's centre there keeps at least
``robot_radius_mm`` from every obstacle and from the edges: the configuration space
of a disc robot (Latombe 1991, ch. 1), from cv2's exact Euclidean distance transform.

A* (Hart, Nilsson & Raphael 1968) on the 8-connected grid with the octile distance
as the admissible heuristic; an optional extra cost per cell (``penalty``) keeps plans
away from walls without changing which cells are free.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from fieldnav._planner_kernels import ffi as _astar_ffi, lib as _astar_lib



@dataclass(frozen=True)
class Grid:
    """Occupancy of the field on square cells; ``clearance_mm`` is the free distance at each cell centre."""

    cell_mm: float
    field_size_mm: tuple[float, float]
    clearance_mm: np.ndarray        # (rows, cols): distance from the cell centre to the nearest obstacle or edge
    # The clearances are the least of the exact one and this (rasterise_near); inf: exact everywhere.
    clearance_cap_mm: float = math.inf

    @property
    def shape(self) -> tuple[int, int]:
        return self.clearance_mm.shape

    def cell_of(self, x_mm: float, y_mm: float) -> tuple[int, int]:
        """(row, col) of a field point, clipped into the grid; row 0 is the field's bottom edge (y = -h/2)."""
        rows, cols = self.shape
        col = int((x_mm + self.field_size_mm[0] / 2) // self.cell_mm)
        row = int((y_mm + self.field_size_mm[1] / 2) // self.cell_mm)
        return min(max(row, 0), rows - 1), min(max(col, 0), cols - 1)

    def cells_of(self, points_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of (K, 2) field points: cell_of's, point by point (numpy's floor division is Python's)."""
        rows, cols = self.shape
        row = ((points_mm[:, 1] + self.field_size_mm[1] / 2) // self.cell_mm).astype(int).clip(0, rows - 1)
        col = ((points_mm[:, 0] + self.field_size_mm[0] / 2) // self.cell_mm).astype(int).clip(0, cols - 1)
        return row, col

    def centre_of(self, row: int, col: int) -> tuple[float, float]:
        return ((col + 0.5) * self.cell_mm - self.field_size_mm[0] / 2,
                (row + 0.5) * self.cell_mm - self.field_size_mm[1] / 2)

    def free(self, robot_radius_mm: float) -> np.ndarray:
        if robot_radius_mm > self.clearance_cap_mm:
            raise ValueError(f"free: a radius of {robot_radius_mm} mm is beyond the grid's clearances, "
                             f"capped at {self.clearance_cap_mm} mm")
        return self.clearance_mm >= robot_radius_mm


@dataclass(frozen=True)
class _Raster:
    """How a field's grid is drawn: rows x cols cells of ``sub`` x ``sub`` pixels, ``scale`` pixels per mm."""

    width_mm: float
    height_mm: float
    rows: int
    cols: int
    sub: int
    scale: float

    @classmethod
    def of(cls, field_size_mm: tuple[float, float], cell_mm: float, supersample: int) -> "_Raster":
        width, height = field_size_mm
        return cls(float(width), float(height), rows=int(math.ceil(height / cell_mm)),
                   cols=int(math.ceil(width / cell_mm)), sub=supersample, scale=supersample / cell_mm)

    def polygon_px16(self, vertices) -> np.ndarray:
        """A polygon's vertices in pixels with 4 fraction bits, as cv2.fillPoly takes them (shift=4)."""
        v = np.asarray(vertices, float)
        return np.round(((v + (self.width_mm / 2, self.height_mm / 2)) * self.scale) * 16).astype(np.int32)

    def circle_px16(self, x_mm: float, y_mm: float, radius_mm: float) -> tuple[int, int, int]:
        """A circle's centre and radius in pixels with 4 fraction bits, as cv2.circle takes them (shift=4)."""
        return (int(round((x_mm + self.width_mm / 2) * self.scale * 16)),
                int(round((y_mm + self.height_mm / 2) * self.scale * 16)), int(round(radius_mm * self.scale * 16)))


def _draw_polygon(image: np.ndarray, pts16: np.ndarray) -> None:
    cv2.fillPoly(image, [pts16.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=4)


def _draw_circle(image: np.ndarray, x16: int, y16: int, r16: int) -> None:
    cv2.circle(image, (x16, y16), r16, 1, thickness=-1, lineType=cv2.LINE_8, shift=4)


def _distance_px(occupied: np.ndarray) -> np.ndarray:
    """Each pixel's exact Euclidean distance (pixels) to the nearest occupied one (cv2's exact transform)."""
    return cv2.distanceTransform((occupied == 0).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def rasterise(field_size_mm: tuple[float, float], cell_mm: float, polygons=(), circles=(),
              supersample: int = 4) -> Grid:
    """The grid of a field with these obstacles: polygons as (N, 2) vertex arrays in mm,
    circles as (x_mm, y_mm, radius_mm).  The edges of the field are obstacles too.
    Drawn at ``supersample`` times the resolution, so that thin walls and narrow gaps keep
    their size (the clearance is exact to cell_mm / supersample)."""
    raster = _Raster.of(field_size_mm, cell_mm, supersample)
    sub = raster.sub
    occupied = np.zeros((raster.rows * sub, raster.cols * sub), np.uint8)
    for vertices in polygons:
        if len(vertices) >= 3:
            _draw_polygon(occupied, raster.polygon_px16(vertices))
    for x, y, r in circles:
        _draw_circle(occupied, *raster.circle_px16(x, y, r))
    # The field's edges: a one-pixel frame round the sub-grid.
    distance_px = _distance_px(np.pad(occupied, 1, constant_values=1))[1:-1, 1:-1]
    # The clearance at each cell's centre pixel.
    centres = distance_px[sub // 2::sub, sub // 2::sub][:raster.rows, :raster.cols]
    return Grid(cell_mm, (raster.width_mm, raster.height_mm), centres.astype(float) / raster.scale)


# --- the same grid, exact up to a cap, from one small window per obstacle -------------------

_NEAR_FIELDS: dict[tuple, tuple[int, int, np.ndarray]] = {}
NEAR_FIELDS_KEPT = 512      # obstacle windows remembered (a few kB each); the oldest forgotten first
_EDGE_FIELDS: dict[tuple, np.ndarray] = {}


def rasterise_near(field_size_mm: tuple[float, float], cell_mm: float, polygons=(), circles=(),
                   supersample: int = 4, *, cap_mm: float) -> Grid:
    """``rasterise``'s grid with each clearance capped: the least of the exact one and ``cap_mm``.

    A cell's clearance is its distance to the union of the obstacles and the field's edges,
    which is the least of its distances to each of them. Within the cap, an obstacle's
    distance field only reaches cap_mm beyond its outline, so it is worked out on a window
    of the grid round the obstacle (drawn at the same pixels as on the whole grid, so the
    pixels and distances are the same) and remembered by the obstacle's outline: an obstacle
    that stays costs nothing the next time, one that moves a window, where the whole grid's
    distance transform cost more than the rest of a frame's planning. The edges' distance
    at a pixel is its distance to the frame round the grid, remembered per grid size.

    The distances are exact, rounded to the nearest float32 as cv2's own transform rounds
    them (rasterise's, on more than one thread and 2^14 pixels or more; IPP's, which cv2 takes
    otherwise, is off by a unit in the last place at about a quarter of the pixels). So whoever
    asks only which cells are free for radii up to cap_mm (hybrid.py) gets rasterise's answers
    (tests/test_global_plan_near.py checks the grid on random worlds).
    """
    raster = _Raster.of(field_size_mm, cell_mm, supersample)
    # Pixels this far beyond an obstacle's drawn outline are farther from it than the cap.
    reach_px = int(math.ceil(cap_mm * raster.scale)) + 1
    context = (raster, reach_px)
    clearance_px = _edge_distance_px(raster).copy()
    for vertices in polygons:
        if len(vertices) >= 3:
            v = np.asarray(vertices, float)
            _take_nearer(clearance_px, _near_field(context, ("polygon", v.shape, v.tobytes()), v, _polygon_field))
    for x, y, r in circles:
        _take_nearer(clearance_px, _near_field(context, ("circle", x, y, r), (x, y, r), _circle_field))
    # Below the cap, each cell's nearest obstacle is one whose window covers it, so the value is
    # the exact one; at or above it, every value taken is at least the exact one.
    clearance_mm = clearance_px.astype(float)
    clearance_mm /= raster.scale
    np.minimum(clearance_mm, cap_mm, out=clearance_mm)
    return Grid(cell_mm, (raster.width_mm, raster.height_mm), clearance_mm, clearance_cap_mm=float(cap_mm))


def _take_nearer(clearance_px: np.ndarray, near: tuple[int, int, np.ndarray] | None) -> None:
    if near is not None:
        row, col, distances = near
        window = clearance_px[row:row + distances.shape[0], col:col + distances.shape[1]]
        np.minimum(window, distances, out=window)


def _near_field(context: tuple, key: tuple, shape, make) -> tuple[int, int, np.ndarray] | None:
    """One obstacle's window, remembered by the grid it is drawn on and the shape's own numbers."""
    key = (context[0].rows, context[0].cols, context[0].sub, context[0].width_mm, context[0].height_mm,
           context[0].scale, context[1]) + key
    near = _NEAR_FIELDS.get(key)
    if near is None and key not in _NEAR_FIELDS:
        near = make(*context, shape)
        if len(_NEAR_FIELDS) >= NEAR_FIELDS_KEPT:
            _NEAR_FIELDS.pop(next(iter(_NEAR_FIELDS)))
        _NEAR_FIELDS[key] = near
    return near


def _polygon_field(raster: _Raster, reach_px: int, vertices: np.ndarray):
    pts16 = raster.polygon_px16(vertices)
    x, y, w, h = cv2.boundingRect(pts16)
    return _window(raster, reach_px, (x, y), (x + w - 1, y + h - 1),
                   lambda image, dx16, dy16: _draw_polygon(image, pts16 - (dx16, dy16)))


def _circle_field(raster: _Raster, reach_px: int, circle: tuple[float, float, float]):
    x16, y16, r16 = raster.circle_px16(*circle)
    return _window(raster, reach_px, (x16 - r16, y16 - r16), (x16 + r16, y16 + r16),
                   lambda image, dx16, dy16: _draw_circle(image, x16 - dx16, y16 - dy16, r16))


def _window(raster: _Raster, reach_px: int, low16: tuple[int, int], high16: tuple[int, int],
            draw) -> tuple[int, int, np.ndarray] | None:
    """(first row, first col, distances in pixels at the cell centres of a window) of one obstacle,
    whose drawing lies inside the box low16..high16 (pixels with 4 fraction bits); None: it lies off the grid.

    The window is whole cells, so that its cell centres are the grid's; it reaches ``reach_px``
    beyond the box, one pixel more for the rounding of the drawing, and stops at the grid's
    borders, where cv2 clips what it draws the same way on the window as on the whole grid.
    """
    sub = raster.sub
    x_low, y_low = (low16[0] >> 4) - reach_px - 1, (low16[1] >> 4) - reach_px - 1
    x_high, y_high = (high16[0] >> 4) + reach_px + 2, (high16[1] >> 4) + reach_px + 2
    col0, col1 = max(0, x_low // sub), min(raster.cols, -(-x_high // sub))
    row0, row1 = max(0, y_low // sub), min(raster.rows, -(-y_high // sub))
    if col0 >= col1 or row0 >= row1:
        return None
    image = np.zeros(((row1 - row0) * sub, (col1 - col0) * sub), np.uint8)
    draw(image, col0 * sub * 16, row0 * sub * 16)
    distances = np.empty((row1 - row0, col1 - col0), np.float32)
    if _astar_lib.sampled_distances(_astar_ffi.from_buffer("uint8_t[]", image), image.shape[0], image.shape[1],
                                    sub // 2, sub, _astar_ffi.from_buffer("float[]", distances)):
        raise MemoryError("rasterise_near: out of memory")
    return row0, col0, distances


def _edge_distance_px(raster: _Raster) -> np.ndarray:
    """Each cell centre pixel's distance (pixels) to the one-pixel frame round the grid
    (rasterise's field edges): straight across to the nearest side."""
    key = (raster.rows, raster.cols, raster.sub)
    distances = _EDGE_FIELDS.get(key)
    if distances is None:
        sub, height, width = raster.sub, raster.rows * raster.sub, raster.cols * raster.sub
        y = np.arange(raster.rows) * sub + sub // 2
        x = np.arange(raster.cols) * sub + sub // 2
        distances = np.minimum(np.minimum(y + 1, height - y)[:, None], np.minimum(x + 1, width - x)[None, :])
        distances = _EDGE_FIELDS[key] = distances.astype(np.float32)
        distances.flags.writeable = False
    return distances


def nearest_free(free: np.ndarray, cell: tuple[int, int], max_cells: int = 10) -> tuple[int, int] | None:
    """The free cell nearest ``cell`` within ``max_cells`` (a start or goal just inside the inflation)."""
    if free[cell]:
        return cell
    rows, cols = free.shape
    r0, c0 = cell
    window = free[max(0, r0 - max_cells):r0 + max_cells + 1, max(0, c0 - max_cells):c0 + max_cells + 1]
    found = np.argwhere(window)
    if not len(found):
        return None
    found = found + (max(0, r0 - max_cells), max(0, c0 - max_cells))
    best = found[np.argmin(np.hypot(found[:, 0] - r0, found[:, 1] - c0))]
    return int(best[0]), int(best[1])


def astar(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
          penalty: np.ndarray | None = None) -> list[tuple[int, int]] | None:
    """The cheapest 8-connected path of free cells from start to goal (both included), or None.

    A step costs its length in cells (1 or sqrt 2) times (1 + penalty of the cell entered).
    Diagonal steps may not cut a blocked corner. The search is C (grid_astar.c): the
    hybrid navigator replans on every robot's clock, and in Python one plan cost several
    frames' worth of the lockstep runner's other work.
    """
    if not (free[start] and free[goal]):
        return None
    rows, cols = free.shape
    cells = np.ascontiguousarray(free, dtype=np.uint8)
    cost = None if penalty is None else np.ascontiguousarray(penalty, dtype=np.float64)
    path = np.empty(rows * cols, np.int32)
    n = _astar_lib.grid_astar(_astar_ffi.from_buffer("uint8_t[]", cells),
                              _astar_ffi.NULL if cost is None else _astar_ffi.from_buffer("double[]", cost),
                              rows, cols, start[0] * cols + start[1], goal[0] * cols + goal[1],
                              _astar_ffi.from_buffer("int32_t[]", path), len(path))
    if n < 0:
        raise MemoryError("astar: out of memory")
    if n == 0:
        return None
    return [divmod(int(i), cols) for i in path[:n]]


def path_length_mm(grid: Grid, path: list[tuple[int, int]]) -> float:
    cells = np.asarray(path, float)
    if len(cells) < 2:
        return 0.0
    return float(np.hypot(*np.diff(cells, axis=0).T).sum() * grid.cell_mm)


def line_is_free(free: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> bool:
    """Whether every cell on the straight segment between two cells is free (sampled at half a cell).

    In C (grid_astar.c): the hybrid navigator asks this several times a frame, and numpy's
    overhead on a segment of a few dozen samples cost more than the samples."""
    return bool(_astar_lib.grid_line_is_free(_cells(free), free.shape[1], int(a[0]), int(a[1]), int(b[0]), int(b[1])))


def shortcut(free: np.ndarray, path: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The path with the vertices dropped that a straight free segment skips (greedy string pulling)."""
    if len(path) < 3:
        return list(path)
    cols = free.shape[1]
    indices = np.array([r * cols + c for r, c in path], np.int32)
    kept = np.empty(len(path), np.int32)
    n = _astar_lib.grid_shortcut(_cells(free), cols, _astar_ffi.from_buffer("int32_t[]", indices), len(path),
                                 _astar_ffi.from_buffer("int32_t[]", kept))
    return [divmod(int(i), cols) for i in kept[:n]]


_LAST_CELLS: list = [None]   # (the free array, its cells as C sees them): asked of the same array many times a frame


def _cells(free: np.ndarray):
    """The free cells as a C array of bytes (a bool array's own memory, when it is contiguous)."""
    last = _LAST_CELLS[0]
    if last is not None and last[0] is free:
        return last[1]
    if free.dtype != np.bool_ or not free.flags.c_contiguous:   # a copy: not remembered, free may change
        return _astar_ffi.from_buffer("uint8_t[]", np.ascontiguousarray(free, dtype=np.uint8))
    buffer = _astar_ffi.from_buffer("uint8_t[]", free.view(np.uint8))   # free's own memory, changes and all
    _LAST_CELLS[0] = (free, buffer)   # the array kept alive with its buffer
    return buffer


def optimal_length_mm(grid: Grid, robot_radius_mm: float, start_mm: tuple[float, float],
                      goal_mm: tuple[float, float], goal_reach_mm: float = 0.0) -> float:
    """The shortest collision-free length from start to goal (inf: unreachable), any-angle smoothed.

    ``goal_reach_mm``: the run counts as arrived this far from the goal point (the goal disc's
    radius plus the judge's tolerance), so the optimal path stops there too.
    """
    free = grid.free(robot_radius_mm)
    start = nearest_free(free, grid.cell_of(*start_mm), 2)
    goal = nearest_free(free, grid.cell_of(*goal_mm), max(2, int(goal_reach_mm // grid.cell_mm)))
    if start is None or goal is None:
        return math.inf
    path = astar(free, start, goal)
    if path is None:
        return math.inf
    smooth = shortcut(free, path)
    length = path_length_mm(grid, smooth)
    # The last stretch inside the arrival disc is not driven (approximately: along the last segment).
    gx, gy = grid.centre_of(*goal)
    return max(0.0, length - max(0.0, goal_reach_mm - math.hypot(gx - goal_mm[0], gy - goal_mm[1])))
