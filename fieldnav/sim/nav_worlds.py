"""Generated navigation worlds for ``fieldnav bench nav``: scenes, their optimal paths and the BARN score.

Four kinds, each drawn from a seeded generator so that a benchmark is repeatable:

    u_trap     a U of several sizes and turns, the robot inside, the goal behind its bottom
               (thesis 4.3.4, experiment 12: what a reactive controller cannot solve)
    passage    a wall across the whole field with one gap 1.4-3x the robot's diameter
    goal_near  the goal 30-120 mm from an obstacle's edge (thesis 4.3.3, experiments 9-10)
    clutter    random circles and rectangles, overlapping, between start and goal

The field is 3000 x 2001 mm, seen by a 1000 x 667 px camera at 3 mm/px.  The optimal
path is A* on the field's occupancy grid inflated by the robot's radius, with the
field's edges as walls (services/planner/global_plan.py); a world without one is
marked unreachable and left out of success rates.

The BARN score (Perille, Truong, Xiao & Stone 2020, "Benchmarking Metric Ground
Navigation", as scored by the BARN challenge):

    s = 1[success] * OT / clip(AT, 2 OT, 8 OT),   OT = optimal length / top speed

with AT the time the robot took: 0.5 for a robot as fast as twice the optimal time, 0 for failure.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fieldnav.core.body import ROBOT_RADIUS_MM
from fieldnav.core.outcomes import REACH_TOLERANCE_MM
from fieldnav.core.scene import Scene, parse_scene
from fieldnav.services.planner.global_plan import Grid, optimal_length_mm, rasterise

# 3 mm/px as in the thesis's scenes; at 4 mm/px vision's obstacle outlines came out coarse
# enough for the closest-point controller to touch them.
CAMERA = {"width_px": 1000, "height_px": 667, "mm_per_px": 3.0}
FIELD_MM = (CAMERA["width_px"] * CAMERA["mm_per_px"], CAMERA["height_px"] * CAMERA["mm_per_px"])  # 3000 x 2001
ROBOT_DIAMETER_MM = 2.0 * ROBOT_RADIUS_MM
GRID_CELL_MM = 10.0            # the benchmark's grid for the optimal path: fine enough for a 1.4x passage
GOAL_RADIUS_MM = 30.0
WALL_MM = 80.0                 # thickness of U arms and passage walls
TIME_LIMIT_BASE_S = 40.0       # a world's time limit: this plus ...
TIME_LIMIT_PER_OT = 4.0        # ... this many optimal times
KINDS = ("u_trap", "passage", "goal_near", "clutter")


@dataclass(frozen=True)
class NavWorld:
    kind: str
    index: int
    scene: Scene
    optimal_mm: float          # inf: unreachable
    detail: str                # what was drawn (size, gap, ...)

    @property
    def reachable(self) -> bool:
        return math.isfinite(self.optimal_mm)


def barn_score(success: bool, optimal_time_s: float, actual_time_s: float) -> float:
    """The BARN score of one run (module docstring)."""
    if not success or not math.isfinite(optimal_time_s) or optimal_time_s <= 0.0:
        return 0.0
    clipped = min(max(actual_time_s, 2.0 * optimal_time_s), 8.0 * optimal_time_s)
    return optimal_time_s / clipped


def _rotate(points: np.ndarray, angle_rad: float, offset: tuple[float, float]) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return points @ np.array([[c, s], [-s, c]]) + offset


def _rect(cx: float, cy: float, w: float, h: float, angle_rad: float) -> np.ndarray:
    corners = np.array([(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)])
    return _rotate(corners, angle_rad, (cx, cy))


def _inside_field(x: float, y: float, margin_mm: float) -> bool:
    return abs(x) <= FIELD_MM[0] / 2 - margin_mm and abs(y) <= FIELD_MM[1] / 2 - margin_mm


def u_trap(rng: np.random.Generator, u: float) -> tuple[list, list, tuple, float, tuple, str]:
    width = 450.0 + 450.0 * u          # inside, between the arms
    depth = rng.uniform(400.0, 800.0)          # inside, from the opening to the bottom
    turn = rng.choice([0.0, 90.0, 180.0, 270.0]) + rng.uniform(-20.0, 20.0)
    t, half = WALL_MM, width / 2
    local = np.array([(-depth, half), (0, half), (0, -half), (-depth, -half), (-depth, -half - t),
                      (t, -half - t), (t, half + t), (-depth, half + t)])
    angle = math.radians(turn)
    centre = (rng.uniform(-250.0, 250.0), rng.uniform(-150.0, 150.0))
    u = _rotate(local, angle, centre)
    inside = np.array([[-rng.uniform(0.35, 0.7) * depth, rng.uniform(-1, 1) * max(0.0, half - 160.0)]])
    behind = np.array([[t + rng.uniform(250.0, 550.0), rng.uniform(-200.0, 200.0)]])
    start = tuple(_rotate(inside, angle, centre)[0])
    goal = tuple(_rotate(behind, angle, centre)[0])
    heading = turn + 180.0 + rng.uniform(-60.0, 60.0)     # roughly toward the opening
    return [u], [], start, heading, goal, f"U {width:.0f}x{depth:.0f} mm turned {turn:.0f} deg"


def passage(rng: np.random.Generator, u: float, gap_ratio: float | None = None) -> tuple:
    ratio = 1.4 + 1.6 * u if gap_ratio is None else gap_ratio
    gap = ratio * ROBOT_DIAMETER_MM
    tilt = math.radians(rng.uniform(-25.0, 25.0))
    x0, y_gap = rng.uniform(-300.0, 300.0), rng.uniform(-550.0, 550.0)
    # Two wall pieces along the (tilted) y axis, reaching past the field's edges.
    length = 3000.0
    below = _rect(0.0, y_gap - gap / 2 - length / 2, WALL_MM, length, 0.0)
    above = _rect(0.0, y_gap + gap / 2 + length / 2, WALL_MM, length, 0.0)
    walls = [_rotate(below, tilt, (x0, 0.0)), _rotate(above, tilt, (x0, 0.0))]
    start = (rng.uniform(-1300.0, -800.0), rng.uniform(-800.0, 800.0))
    goal = (rng.uniform(800.0, 1300.0), rng.uniform(-800.0, 800.0))
    heading = rng.uniform(-90.0, 90.0)
    return walls, [], start, heading, goal, f"gap {ratio:.2f}x diameter ({gap:.0f} mm)"


def goal_near(rng: np.random.Generator, u: float) -> tuple:
    gap = 30.0 + 90.0 * u            # goal centre to the obstacle's edge
    polygons, circles = [], []
    if rng.random() < 0.5:
        w, h, angle = rng.uniform(300.0, 700.0), rng.uniform(200.0, 500.0), rng.uniform(0.0, math.pi)
        cx, cy = rng.uniform(-300.0, 300.0), rng.uniform(-250.0, 250.0)
        polygons.append(_rect(cx, cy, w, h, angle))
        side = rng.integers(4)
        along = rng.uniform(-0.4, 0.4)
        normal = [(1, 0), (0, 1), (-1, 0), (0, -1)][side]
        half = (w / 2, h / 2)
        local = np.array([[normal[0] * (half[0] + gap) + (normal[1] != 0) * along * w,
                           normal[1] * (half[1] + gap) + (normal[0] != 0) * along * h]])
        goal = tuple(_rotate(local, angle, (cx, cy))[0])
        shape = f"rect {w:.0f}x{h:.0f}"
    else:
        r = rng.uniform(150.0, 350.0)
        cx, cy = rng.uniform(-300.0, 300.0), rng.uniform(-250.0, 250.0)
        circles.append((cx, cy, r))
        a = rng.uniform(0.0, 2 * math.pi)
        goal = (cx + (r + gap) * math.cos(a), cy + (r + gap) * math.sin(a))
        shape = f"circle r {r:.0f}"
    # A second, smaller obstacle beside the goal half of the time: a goal in a corner.
    if rng.random() < 0.5:
        a = rng.uniform(0.0, 2 * math.pi)
        d = gap + rng.uniform(150.0, 300.0)
        circles.append((goal[0] + d * math.cos(a), goal[1] + d * math.sin(a), rng.uniform(60.0, 120.0)))
    # The start: on the far side of the field from the goal.
    sx = -math.copysign(rng.uniform(900.0, 1300.0), goal[0] if goal[0] else 1.0)
    start = (sx, rng.uniform(-800.0, 800.0))
    heading = rng.uniform(-180.0, 180.0)
    return polygons, circles, start, heading, goal, f"{shape}, goal {gap:.0f} mm from its edge"


def clutter(rng: np.random.Generator, u: float) -> tuple:
    polygons, circles = [], []
    n = 8 + int(7 * u)
    for _ in range(n):
        cx, cy = rng.uniform(-900.0, 900.0), rng.uniform(-900.0, 900.0)
        if rng.random() < 0.5:
            circles.append((cx, cy, rng.uniform(60.0, 200.0)))
        else:
            polygons.append(_rect(cx, cy, rng.uniform(100.0, 400.0), rng.uniform(60.0, 300.0),
                                  rng.uniform(0.0, math.pi)))
    start = (rng.uniform(-1350.0, -1150.0), rng.uniform(-800.0, 800.0))
    goal = (rng.uniform(1150.0, 1350.0), rng.uniform(-800.0, 800.0))
    heading = rng.uniform(-90.0, 90.0)
    return polygons, circles, start, heading, goal, f"{n} obstacles"


# Each generator takes the generator and u in [0, 1): its main size (U width, gap, goal
# distance, obstacle count), stratified over a kind's worlds so that few worlds span the range.
GENERATORS = {"u_trap": u_trap, "passage": passage, "goal_near": goal_near, "clutter": clutter}


def ground_truth_grid(scene: Scene, cell_mm: float = GRID_CELL_MM) -> Grid:
    polygons = [np.asarray(o.vertices_mm) for o in scene.obstacles if o.kind == "polygon"]
    circles = [(*o.center_mm, o.radius_mm) for o in scene.obstacles if o.kind == "circle"]
    return rasterise(scene.field_size_mm, cell_mm, polygons, circles)


def build_world(kind: str, index: int, parts: tuple, top_speed_mm_s: float) -> NavWorld:
    """A world from a generator's parts: its scene, its optimal length and its time limit."""
    polygons, circles, start, heading, goal, detail = parts
    data = {
        "name": f"{kind}-{index}", "description": detail, "camera": dict(CAMERA),
        "robot": {"id": 1, "x_mm": float(start[0]), "y_mm": float(start[1]), "theta_deg": float(heading)},
        "goal": {"x_mm": float(goal[0]), "y_mm": float(goal[1]), "radius_mm": GOAL_RADIUS_MM},
        "obstacles": ([{"shape": "polygon", "points_mm": [[float(x), float(y)] for x, y in p]} for p in polygons]
                      + [{"shape": "circle", "center_mm": [float(x), float(y)], "radius_mm": float(r)}
                         for x, y, r in circles]),
        "extra": {"kind": kind, "report": False},
    }
    scene = parse_scene(data, f"bench-nav:{kind}-{index}")
    grid = ground_truth_grid(scene)
    optimal = optimal_length_mm(grid, ROBOT_RADIUS_MM, start, goal, GOAL_RADIUS_MM + ROBOT_RADIUS_MM + REACH_TOLERANCE_MM)
    limit = TIME_LIMIT_BASE_S + TIME_LIMIT_PER_OT * (optimal / top_speed_mm_s if math.isfinite(optimal) else 30.0)
    data["time_limit_s"] = round(limit, 1)
    scene = parse_scene(data, f"bench-nav:{kind}-{index}")
    return NavWorld(kind, index, scene, optimal, detail)


def generate_worlds(n_per_kind: int, seed: int = 0, kinds=KINDS, top_speed_mm_s: float = 130.0) -> list[NavWorld]:
    """n_per_kind worlds of each kind; the same seed gives the same worlds."""
    worlds = []
    for k, kind in enumerate(kinds):
        if kind not in GENERATORS:
            raise ValueError(f"unknown world kind {kind!r} (kinds: {', '.join(GENERATORS)})")
        for i in range(n_per_kind):
            rng = np.random.default_rng([seed, k, i])
            for _ in range(20):   # redraw a start or goal that lies in an obstacle or off the field
                parts = GENERATORS[kind](rng, (i + rng.random()) / n_per_kind)
                if _endpoints_ok(parts):
                    break
            worlds.append(build_world(kind, i, parts, top_speed_mm_s))
    return worlds


def _endpoints_ok(parts: tuple) -> bool:
    polygons, circles, start, _, goal, _ = parts
    if not (_inside_field(*start, ROBOT_RADIUS_MM + 20.0) and _inside_field(*goal, GOAL_RADIUS_MM + 20.0)):
        return False
    grid = rasterise(FIELD_MM, GRID_CELL_MM, polygons, circles)
    return (grid.clearance_mm[grid.cell_of(*start)] >= ROBOT_RADIUS_MM + 20.0
            and grid.clearance_mm[grid.cell_of(*goal)] >= 20.0)
