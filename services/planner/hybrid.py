"""``hybrid``: a global plan for where to go, the thesis's reactive layers for how to get there.

The thesis's controller is purely reactive and cannot leave a U (4.3.4, 5.2: "sub-goals
... once the situation is detected"). This navigator always plans: A* on the
occupancy grid of what the robot sees (every obstacle outline vision reports and the
field's edges; other robots are left to team avoidance, registry.py), inflated by the
robot's radius (global_plan.py),
and drives toward a sub-goal on that path (a carrot LOOKAHEAD_MM ahead, as pure
pursuit: Coulter 1992) with the thesis's DTG layer (2.4.2, 2.15). The OA layer
(2.4.1, 2.8) on the closest point still guards the body, but only within a short
proximity band, since the plan already keeps the robot off the walls: a wide band
refuses passages of 1.4x the robot's width. The goal-distance rule (2.5.1) switches
the OA layer off when the goal is nearer than the obstacle, so a goal beside a wall
is reached. Speed: r cos(theta_ref) (2.23) on the distance left along the path,
capped near obstacles (2.5.2).

A* runs when the goal moved, the body no longer fits on the rest of the path (what was
seen changed), the robot strayed from the path, or every REPLAN_PERIOD_S while what it
sees changes, not on every frame: vision's outlines and goal jitter by a few mm. The previous path's cells are made
cheaper (PATH_HYSTERESIS) so that two near-equal ways round an obstacle do not alternate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fieldnav._planner_kernels import ffi as _kernels_ffi, lib as _kernels_lib
from fieldnav.core.geometry import wrap_angle

from . import arbitration, layers
from .controller import Decision, NavigatorState, decide_variant, empty_trace, stop, Variant
from .global_plan import Grid, astar, line_is_free, nearest_free, rasterise_near, shortcut
from .motion_control import wheel_speeds
from .obstacle_models import OBSTACLE_MODELS
from .params import ControllerParams
from .perception import Perception, side_of
from .speed_laws import SPEED_LAWS, proximity_speed_cap

CELL_MM = 20.0                # the planning grid: 150 x 100 cells on a 3 x 2 m field ...
GRID_SUPERSAMPLE = 2          # ... drawn at 10 mm pixels
PLAN_MARGIN_MM = 12.0         # cells nearer an obstacle than the robot's radius plus this are blocked
PREFER_CLEAR_MM = 120.0       # cells within this of the blocked zone cost more ...
CLEAR_PENALTY = 2.0           # ... up to this many times more, so that the plan keeps to the middle
PATH_HYSTERESIS = 0.3         # the previous path's cells cost this much less (fraction of a step)
LOOKAHEAD_MM = 260.0          # the sub-goal this far along the path
REPLAN_PERIOD_S = 2.0         # replan this often while what it sees changes (a shorter way round what moved) ...
STRAY_MM = 120.0              # ... and when the robot is this far from its path, or the body no longer fits on it
SAME_OBSTACLES_MM = 2.0       # obstacles that moved less than this keep the grid: a tenth of a cell, well inside PLAN_MARGIN_MM
GOAL_SHIFT_MM = 20.0          # ... and when the goal moved this much (vision's goal jitters by a few mm)
NO_PATH_RETRY_S = 0.5         # no way seen: look again this often
OA_FULL_MM = 8.0              # the OA layer's weight is 1 at this edge-to-point distance ...
OA_NONE_MM = 35.0             # ... and 0 from this one
NO_FIELD_MM = (4000.0, 4000.0)  # the grid's extent when the field is not known
FALLBACK = Variant("hybrid-reactive", "closest_point", "modified", True, "distance_cos")


@dataclass
class HybridMemory:
    grid: Grid | None = None                   # where the body fits, on what is seen (_grid) ...
    shapes: tuple | None = None                # ... what it was drawn from ...
    plan_grid: tuple | None = None             # ... and, when a plan was due, the plan's grid: (grids, Grid)
    seen: np.ndarray | None = None             # the fingerprint of the obstacles the grid was made from
    grids: int = 0                             # grids made so far ...
    planned_on: int = -1                       # ... and the one the path was planned on
    goal: tuple[float, float] | None = None
    path_mm: np.ndarray | None = None          # (K, 2) field points, start to goal
    body_free: np.ndarray | None = None        # cells where the robot's body fits (line of sight to the carrot)
    planned_s: float = -math.inf
    plans: int = 0
    # Asked several times a frame, of the same path: the robot's nearest path point, for the
    # position it was worked out at ...
    nearest: tuple | None = None               # (path, robot xy, index, distance)
    # ... the path points' cells (flat indices into the grid) and which of them the body does
    # not fit in, for the grid that was worked out on ...
    path_cells: tuple | None = None            # (path, (K,) cell indices)
    unfit: tuple | None = None                 # (path, grids, indices of those points)
    # ... and the path as C reads it.
    path_buffer: tuple | None = None           # (path, cffi buffer)
    # From frame to frame, while the path and the robot's nearest point on it stay: the
    # carrot's index and the length of the rest of the path from that point ...
    along: tuple | None = None                 # (path, index, carrot index, length)
    # ... and the line-of-sight answers between cells, for the body_free they were read from.
    sight: tuple | None = None                 # (body_free, {(cell, cell): free})

SIGHT_ANSWERS_KEPT = 4096     # line-of-sight answers remembered per grid, forgotten all at once beyond


def _fingerprint(perception: Perception) -> np.ndarray:
    """What the grid is made of, in brief: each obstacle's centre and size, and the field (not the
    outline's point count, which vision's polygon fit changes from frame to frame)."""
    field = perception.field_size_mm or NO_FIELD_MM
    rows = [(o.x_mm, o.y_mm, o.radius_mm) for o in perception.obstacles]
    return np.array([(field[0], field[1], 0.0)] + rows, float)


def _shapes(perception: Perception) -> tuple:
    """What the grid is drawn from: (field size, polygons, circles)."""
    polygons, circles = [], []
    for o in perception.obstacles:
        if len(o.contour_mm) >= 3:
            polygons.append(np.asarray(o.contour_mm, float))
        else:
            circles.append((o.x_mm, o.y_mm, o.radius_mm))
    return perception.field_size_mm or NO_FIELD_MM, polygons, circles


def _grid(shapes: tuple, robot_radius_mm: float) -> Grid:
    """The grid where the body fits, made on every change of what is seen: its clearances are
    only asked up to the robot's radius, so they are capped a cell beyond, and each obstacle
    costs a small window, one that stays nothing (rasterise_near)."""
    field, polygons, circles = shapes
    return rasterise_near(field, CELL_MM, polygons, circles, supersample=GRID_SUPERSAMPLE,
                          cap_mm=robot_radius_mm + CELL_MM)


def _plan_grid(memory: HybridMemory, robot_radius_mm: float) -> Grid:
    """The grid of the shapes memory.grid was made from, for A*'s free cells and penalty,
    made only when a plan is due.

    Its clearances are exact up to a cell beyond where the penalty ends (PREFER_CLEAR_MM past
    the blocked zone), so A* sees what it would on the whole grid's exact transform; beyond
    that every cell costs nothing extra either way. Exact, from one window per obstacle
    (rasterise_near), not from cv2's whole-grid transform, which on one thread (IPP) rounds
    the last bit of about one distance in eight differently, and A*'s choice between two
    near-equal ways turns on that bit: the plans depended on OpenCV's thread count."""
    if memory.plan_grid is None or memory.plan_grid[0] != memory.grids:
        field, polygons, circles = memory.shapes
        cap_mm = robot_radius_mm + PLAN_MARGIN_MM + PREFER_CLEAR_MM + CELL_MM
        memory.plan_grid = (memory.grids, rasterise_near(field, CELL_MM, polygons, circles,
                                                         supersample=GRID_SUPERSAMPLE, cap_mm=cap_mm))
    return memory.plan_grid[1]


def _path_c(memory: HybridMemory):
    """The path's points as C reads them (path_geometry.c)."""
    if memory.path_buffer is None or memory.path_buffer[0] is not memory.path_mm:
        memory.path_buffer = (memory.path_mm, _kernels_ffi.from_buffer("double[]", memory.path_mm))
    return memory.path_buffer[1]


def _nearest_on_path(memory: HybridMemory, xy: tuple[float, float]) -> tuple[int, float]:
    """(index, distance) of the path point nearest the robot, the first of the nearest (kept for the
    next question at the same place). In C: numpy's overhead on a path of a hundred points cost
    more than the distances."""
    cached = memory.nearest
    if cached is None or cached[0] is not memory.path_mm or cached[1] != xy:
        distance = _kernels_ffi.new("double *")
        index = _kernels_lib.path_nearest(_path_c(memory), len(memory.path_mm), xy[0], xy[1], distance)
        cached = memory.nearest = (memory.path_mm, xy, index, distance[0])
    return cached[2], cached[3]


def _unfit_points(memory: HybridMemory) -> np.ndarray:
    """Indices of the path points whose cell the body does not fit in, on the current grid."""
    cached = memory.unfit
    if cached is None or cached[0] is not memory.path_mm or cached[1] != memory.grids:
        grid, path = memory.grid, memory.path_mm
        if memory.path_cells is None or memory.path_cells[0] is not path:
            rows, cols = grid.cells_of(path)
            memory.path_cells = (path, rows * grid.shape[1] + cols)
        cached = memory.unfit = (path, memory.grids, np.flatnonzero(~memory.body_free.ravel()[memory.path_cells[1]]))
    return cached[2]


def _path_is_blocked(memory: HybridMemory, perception: Perception) -> bool:
    """Whether the body no longer fits somewhere on the rest of the path (the robot's own
    cell excepted: it may stand inside the margin)."""
    unfit = _unfit_points(memory)
    if not len(unfit):
        return False
    i, _ = _nearest_on_path(memory, perception.robot_xy_mm)
    ahead = memory.path_mm[unfit[unfit > i]]
    # The last stretch, from the last free cell into the goal disc, may pass where the body does not fit.
    reach_mm = perception.goal_radius_mm + perception.robot_radius_mm + 2.0 * CELL_MM
    return bool((np.hypot(*(ahead - perception.goal_xy_mm).T) > reach_mm).any())


def _needs_replan(memory: HybridMemory, perception: Perception, now_s: float) -> bool:
    """Replan for a new goal, a blocked path, a robot off its path, or every REPLAN_PERIOD_S.

    Not on every change of what vision sees: its outlines jitter by a few mm from frame
    to frame, and A* on every frame cost more than everything else the runner does.
    """
    goal_moved = memory.goal is None or math.dist(memory.goal, perception.goal_xy_mm) > GOAL_SHIFT_MM
    if memory.path_mm is None:
        return goal_moved or now_s - memory.planned_s >= NO_PATH_RETRY_S
    if goal_moved or (now_s - memory.planned_s >= REPLAN_PERIOD_S and memory.planned_on != memory.grids):
        return True
    if _nearest_on_path(memory, perception.robot_xy_mm)[1] > STRAY_MM:
        return True
    return _path_is_blocked(memory, perception)


def _plan(memory: HybridMemory, perception: Perception, now_s: float) -> None:
    radius = perception.robot_radius_mm
    grid = _plan_grid(memory, radius)
    free, penalty = plan_costs(grid, radius)
    if memory.path_mm is not None and math.dist(memory.goal, perception.goal_xy_mm) <= GOAL_SHIFT_MM:
        # Once for each path point in the cell (ufunc.at subtracts in turn, as a loop would).
        np.subtract.at(penalty, grid.cells_of(memory.path_mm), PATH_HYSTERESIS)
    reach_cells = int((perception.goal_radius_mm + radius) // CELL_MM)
    start = nearest_free(free, grid.cell_of(*perception.robot_xy_mm), 8)
    goal = nearest_free(free, grid.cell_of(*perception.goal_xy_mm), max(3, reach_cells))
    path = None if start is None or goal is None else astar(free, start, goal, np.maximum(penalty, -0.5))
    memory.goal, memory.planned_s, memory.planned_on = perception.goal_xy_mm, now_s, memory.grids
    memory.plans += 1
    if path is None:
        memory.path_mm = None
        return
    cells = shortcut(free, path)
    points = np.array([grid.centre_of(r, c) for r, c in cells])
    points[-1] = perception.goal_xy_mm
    memory.path_mm = _densify(np.vstack([perception.robot_xy_mm, points]), CELL_MM)


def plan_costs(grid: Grid, robot_radius_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """A*'s free cells and extra cost per cell: away from walls costs less, nothing from
    PREFER_CLEAR_MM beyond the blocked zone."""
    free = grid.free(robot_radius_mm + PLAN_MARGIN_MM)
    penalty = CLEAR_PENALTY * np.clip(1.0 - (grid.clearance_mm - robot_radius_mm - PLAN_MARGIN_MM) / PREFER_CLEAR_MM,
                                      0.0, 1.0)
    return free, penalty


def _densify(points: np.ndarray, spacing_mm: float) -> np.ndarray:
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        n = max(1, int(math.ceil(math.hypot(*(b - a)) / spacing_mm)))
        out.append(a + (np.arange(1, n + 1)[:, None] / n) * (b - a))
    return np.vstack(out)


def _carrot(memory: HybridMemory, perception: Perception) -> tuple[tuple[float, float], float]:
    """(sub-goal, distance left along the path from the robot)."""
    path, xy = memory.path_mm, perception.robot_xy_mm
    i, to_path_mm = _nearest_on_path(memory, xy)
    if memory.along is None or memory.along[0] is not path or memory.along[1] != i:
        length = _kernels_ffi.new("double *")
        j = _kernels_lib.path_ahead(_path_c(memory), len(path), i, LOOKAHEAD_MM, length)
        memory.along = (path, i, j, length[0])
    _, _, j, length_mm = memory.along
    remaining = length_mm + to_path_mm
    j = min(j, len(path) - 1)
    grid, free = memory.grid, memory.body_free
    if memory.sight is None or memory.sight[0] is not free or len(memory.sight[1]) >= SIGHT_ANSWERS_KEPT:
        memory.sight = (free, {})
    answers = memory.sight[1]
    here = grid.cell_of(*xy)
    # The farthest point up to the lookahead the robot can drive to straight.
    while j > i:
        there = grid.cell_of(*path[j])
        seen = answers.get((here, there))
        if seen is None:
            seen = answers[(here, there)] = line_is_free(free, here, there)
        if seen:
            break
        j -= 1
    return (float(path[j][0]), float(path[j][1])), remaining


def _refresh(memory: HybridMemory, perception: Perception, now_s: float) -> None:
    """The grid made again when the seen obstacles changed, and a new plan where one is due."""
    seen = _fingerprint(perception)
    if memory.grid is None or memory.seen is None or memory.seen.shape != seen.shape \
            or float(np.max(np.abs(memory.seen - seen))) > SAME_OBSTACLES_MM:
        memory.shapes = _shapes(perception)
        grid = _grid(memory.shapes, perception.robot_radius_mm)
        memory.grid, memory.seen, memory.body_free = grid, seen, grid.free(perception.robot_radius_mm)
        memory.grids += 1
    if _needs_replan(memory, perception, now_s):
        _plan(memory, perception, now_s)


def hybrid(perception: Perception, params: ControllerParams, state: NavigatorState, now_s: float) -> Decision:
    """Plan on the seen grid, follow the plan with the thesis's layers (module docstring)."""
    state.run_deferred()   # the last frame's refresh, if its caller did not run it after sending
    memory: HybridMemory = state.memory.setdefault("hybrid", HybridMemory())
    state.decisions += 1
    state.last_decision_s = now_s
    trace = empty_trace("hybrid(A* sub-goals + layers)")
    if perception.goal_xy_mm is None:
        return stop(trace)
    centre_distance, goal_bearing = perception.goal_polar()
    r_goal = centre_distance - perception.goal_radius_mm
    trace["goal_dist_mm"] = r_goal
    if r_goal < params.goal_tolerance_mm:
        return stop(trace)

    goal_moved = memory.goal is None or math.dist(memory.goal, perception.goal_xy_mm) > GOAL_SHIFT_MM
    if memory.grid is None or memory.path_mm is None or goal_moved:
        _refresh(memory, perception, now_s)    # nothing to follow yet: plan before deciding
    else:
        # A few ms: grid and plan follow what this frame saw from the next decision on.
        state.deferred.append(lambda: _refresh(memory, perception, now_s))
    if memory.path_mm is None:   # no way on the grid as seen: the thesis's controller, until one appears
        return decide_variant(perception, params, state, now_s, FALLBACK)
    (cx, cy), remaining = _carrot(memory, perception)

    # DTG layer toward the sub-goal (2.4.2).
    dx, dy = cx - perception.robot_xy_mm[0], cy - perception.robot_xy_mm[1]
    carrot_bearing = wrap_angle(math.atan2(dy, dx) - perception.robot_theta_rad)
    carrot_distance = max(math.hypot(dx, dy), 1.0)
    goal_side = side_of(carrot_bearing, 1.0)
    g_fr, g_ft = layers.goal_force(carrot_distance, carrot_bearing, params.attraction_b_per_mm2)
    theta_dtg = layers.dtg_heading_change(g_fr, g_ft, params.dtg_gain, goal_side)

    # OA layer on the closest point (2.4.1), in a short proximity band only; the goal-distance rule (2.5.1).
    weight_oa, theta_oa = 0.0, 0.0
    view = OBSTACLE_MODELS["closest_point"](perception, params, goal_side)
    if view is not None:
        o_fr, o_ft = layers.obstacle_force(view.distance_mm, view.bearing_rad, params.repulsion_a_mm2)
        theta_oa = layers.oa_heading_change(o_fr, o_ft, params.oa_gain, view.dead_ahead_side)
        weight_oa = arbitration.proximity_floor(view.nearest_distance_mm, OA_FULL_MM, OA_NONE_MM)
        if arbitration.goal_is_nearer(r_goal - perception.robot_radius_mm, view.nearest_distance_mm):
            weight_oa = 0.0
        trace.update(obs_fr=o_fr, obs_ftheta=o_ft, obs_dist_mm=view.distance_mm, theta_oa_rad=theta_oa,
                     obs_point_mm=list(view.point_xy_mm))
    theta_ref = arbitration.combine(theta_oa, theta_dtg, weight_oa, params.weight_exponent)
    # Where the robot wants to go, not how hard it turns: theta_dtg saturates at 90 degrees
    # (2.15) for a sub-goal behind, and team avoidance's v_pref must point at the sub-goal.
    wish_bearing = theta_ref if abs(carrot_bearing) <= math.pi / 2 else carrot_bearing

    # Speed (2.23) on the distance left along the path, capped near obstacles (2.5.2).
    v = SPEED_LAWS["distance_cos"](max(min(remaining, r_goal + 200.0), r_goal), theta_ref, params)
    if view is not None:
        v = min(v, proximity_speed_cap(view.nearest_distance_mm, params))
    vl, vr = wheel_speeds(v, theta_ref, params)
    trace.update(goal_fr=g_fr, goal_ftheta=g_ft, theta_dtg_rad=theta_dtg, weight_oa=weight_oa,
                 weight_gtr=1.0 - weight_oa, theta_ref_rad=theta_ref, v_mm_s=v, vl_mm_s=vl, vr_mm_s=vr)
    return Decision(vl, vr, "drive", trace, wish_bearing_rad=wish_bearing)
