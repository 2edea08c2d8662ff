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

    @property
    def shape(self) -> tuple[int, int]:
        return self.clearance_mm.shape

    def cell_of(self, x_mm: float, y_mm: float) -> tuple[int, int]:
        """(row, col) of a field point, clipped into the grid; row 0 is the field's bottom edge (y = -h/2)."""
        rows, cols = self.shape
        col = int((x_mm + self.field_size_mm[0] / 2) // self.cell_mm)
        row = int((y_mm + self.field_size_mm[1] / 2) // self.cell_mm)
        return min(max(row, 0), rows - 1), min(max(col, 0), cols - 1)

    def centre_of(self, row: int, col: int) -> tuple[float, float]:
        return ((col + 0.5) * self.cell_mm - self.field_size_mm[0] / 2,
                (row + 0.5) * self.cell_mm - self.field_size_mm[1] / 2)

    def free(self, robot_radius_mm: float) -> np.ndarray:
        return self.clearance_mm >= robot_radius_mm


def rasterise(field_size_mm: tuple[float, float], cell_mm: float, polygons=(), circles=(),
              supersample: int = 4) -> Grid:
    """The grid of a field with these obstacles: polygons as (N, 2) vertex arrays in mm,
    circles as (x_mm, y_mm, radius_mm).  The edges of the field are obstacles too.
    Drawn at ``supersample`` times the resolution, so that thin walls and narrow gaps keep
    their size (the clearance is exact to cell_mm / supersample)."""
    width, height = field_size_mm
    cols, rows = int(math.ceil(width / cell_mm)), int(math.ceil(height / cell_mm))
    sub = supersample
    scale = sub / cell_mm
    occupied = np.zeros((rows * sub, cols * sub), np.uint8)
    for vertices in polygons:
        v = np.asarray(vertices, float)
        if len(v) < 3:
            continue
        pts = np.round(((v + (width / 2, height / 2)) * scale) * 16).astype(np.int32)
        cv2.fillPoly(occupied, [pts.reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=4)
    for x, y, r in circles:
        centre = (int(round((x + width / 2) * scale * 16)), int(round((y + height / 2) * scale * 16)))
        cv2.circle(occupied, centre, int(round(r * scale * 16)), 1, thickness=-1, lineType=cv2.LINE_8, shift=4)
    # The field's edges: a one-pixel frame round the sub-grid.
    framed = np.pad(occupied, 1, constant_values=1)
    distance_px = cv2.distanceTransform((framed == 0).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    distance_px = distance_px[1:-1, 1:-1]
    # The clearance at each cell's centre pixel.
    centres = distance_px[sub // 2::sub, sub // 2::sub][:rows, :cols]
    return Grid(cell_mm, (float(width), float(height)), centres.astype(float) / scale)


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
    """Whether every cell on the straight segment between two cells is free (sampled at half a cell)."""
    n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1])) * 2) + 1
    t = np.arange(n + 1) / n
    rows = np.rint(a[0] + t * (b[0] - a[0])).astype(int)
    cols = np.rint(a[1] + t * (b[1] - a[1])).astype(int)
    return bool(free[rows, cols].all())


def shortcut(free: np.ndarray, path: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The path with the vertices dropped that a straight free segment skips (greedy string pulling)."""
    if len(path) < 3:
        return list(path)
    out = [path[0]]
    i, j = 0, 2
    while j < len(path):
        if not line_is_free(free, path[i], path[j]):
            i = j - 1
            out.append(path[i])
        j += 1
    out.append(path[-1])
    return out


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
