"""Generated camera frames with ground truth, for the benchmark and the accuracy table.

Everything is a pure function of a seed: the same call gives the same frames.

- ``bench_frames``: a fixed thesis-like field (goal, a circle, a rotated rectangle and
  an L shape) with 1 or more robots driving smooth loops, at a given resolution.
  The field is 1920 × 1440 mm whatever the resolution (3 mm/px at 640×480).
- ``accuracy_cases``: random fields under random camera conditions: floor colour,
  lighting gradient and vignetting, brightness ±30 %, sensor noise, blur; random
  robot poses; obstacles that are circles, rotated rectangles and L shapes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fieldnav.core.scene import ObstacleShape, Scene, parse_scene
from fieldnav.services.field_emu.render import Renderer
from fieldnav.services.vision.config import MarkerConfig

FIELD_MM = (1920.0, 1440.0)   # width × height seen by the camera
RESOLUTIONS = ((640, 480), (1280, 960))
FRAME_PERIOD_S = 0.1          # thesis: 10 fps processing
# Low-saturation floors, so that no floor is mistaken for a marker colour (BGR).
FLOORS_BGR = ((200, 200, 200), (170, 195, 215), (215, 205, 190), (150, 150, 150), (185, 200, 185))
CLEARANCE_MM = 40.0           # between any two placed things (robots, goal, obstacles)
EDGE_MARGIN_MM = 30.0         # placed things stay this far inside the view


def l_shape(cx: float, cy: float, arm_mm: float, thickness_mm: float, angle_rad: float) -> list[list[float]]:
    """An L of two arms of length arm_mm and width thickness_mm, corner near (cx, cy)."""
    a, t = arm_mm, thickness_mm
    local = [(0, 0), (a, 0), (a, t), (t, t), (t, a), (0, a)]
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    # Centre the L's bounding square on (cx, cy) before rotating.
    return [[cx + c * (x - a / 2) - s * (y - a / 2), cy + s * (x - a / 2) + c * (y - a / 2)] for x, y in local]


def _camera(width: int, height: int, **effects) -> dict:
    return {"width_px": width, "height_px": height, "mm_per_px": FIELD_MM[0] / width, **effects}


# --- the benchmark field ---------------------------------------------------------------

BENCH_GOAL = (700.0, 480.0)
BENCH_OBSTACLES = [
    {"shape": "circle", "center_mm": [-150.0, 0.0], "radius_mm": 120.0},
    {"shape": "rect", "center_mm": [450.0, -350.0], "size_mm": [260.0, 70.0], "angle_deg": 25.0},
    {"shape": "polygon", "points_mm": l_shape(-620.0, 420.0, 220.0, 60.0, 0.4)},
]


def bench_loop_centres(n_robots: int) -> list[tuple[float, float]]:
    """Centres of the robots' driving loops: a grid clear of the goal and obstacles."""
    spots = [(-700.0, -450.0), (-300.0, -450.0), (100.0, -480.0), (750.0, -100.0), (250.0, 150.0),
             (-450.0, 50.0), (-100.0, 420.0), (300.0, 470.0), (-820.0, -50.0), (750.0, 200.0),
             (100.0, -230.0)]
    if n_robots > len(spots):
        raise ValueError(f"the bench field has room for {len(spots)} robots, asked for {n_robots}")
    return spots[:n_robots]


def bench_poses(n_robots: int, t_s: float) -> list[tuple[float, float, float, int]]:
    """(x, y, theta, id) of each robot at t_s: loops of 60 mm radius at ~0.4 rad/s."""
    out = []
    for k, (cx, cy) in enumerate(bench_loop_centres(n_robots)):
        phase = 0.4 * t_s + k
        out.append((cx + 60.0 * math.cos(phase), cy + 60.0 * math.sin(phase), phase + math.pi / 2, k + 1))
    return out


def bench_scene(width: int, height: int) -> Scene:
    return parse_scene({"camera": _camera(width, height, noise_sigma=3.0),
                        "robot": {"id": 1, "x_mm": 0.0, "y_mm": 0.0},
                        "goal": {"x_mm": BENCH_GOAL[0], "y_mm": BENCH_GOAL[1]},
                        "obstacles": BENCH_OBSTACLES}, "bench")


def bench_frames(width: int, height: int, n_robots: int, n_frames: int, marker: MarkerConfig,
                 seed: int = 0) -> tuple[Scene, list[np.ndarray]]:
    scene = bench_scene(width, height)
    renderer = Renderer(scene, marker, seed=seed)
    frames = [renderer.render(bench_poses(n_robots, i * FRAME_PERIOD_S), i * FRAME_PERIOD_S)
              for i in range(n_frames)]
    return scene, frames


# --- the accuracy test set ---------------------------------------------------------------

@dataclass
class Case:
    """One frame and what is really in it."""

    name: str
    scene: Scene
    image: np.ndarray
    robots: list[tuple[float, float, float, int]]   # x, y, theta, id
    obstacles: tuple[ObstacleShape, ...]


def _far_from(placed: list[tuple[float, float, float]], x: float, y: float, r: float) -> bool:
    return all(math.hypot(x - px, y - py) > r + pr + CLEARANCE_MM for px, py, pr in placed)


def _random_obstacle(rng: np.random.Generator, x: float, y: float) -> tuple[dict, float]:
    """A scene obstacle table and the radius of a circle that holds it."""
    kind = rng.choice(["circle", "rect", "l_shape"])
    if kind == "circle":
        r = float(rng.uniform(50, 120))
        return {"shape": "circle", "center_mm": [x, y], "radius_mm": r}, r
    if kind == "rect":
        w, h = float(rng.uniform(100, 260)), float(rng.uniform(40, 100))
        return ({"shape": "rect", "center_mm": [x, y], "size_mm": [w, h],
                 "angle_deg": float(rng.uniform(0, 180))}, math.hypot(w, h) / 2)
    arm, thick = float(rng.uniform(150, 240)), float(rng.uniform(45, 70))
    return ({"shape": "polygon", "points_mm": l_shape(x, y, arm, thick, float(rng.uniform(0, 2 * math.pi)))},
            arm / math.sqrt(2))


def random_case(rng: np.random.Generator, width: int, height: int, marker: MarkerConfig, name: str,
                n_robots: int = 2, n_obstacles: int = 3) -> Case:
    camera = _camera(width, height,
                     floor_bgr=[int(c) for c in FLOORS_BGR[int(rng.integers(len(FLOORS_BGR)))]],
                     brightness=float(rng.uniform(0.7, 1.3)), gradient=float(rng.uniform(-0.3, 0.3)),
                     vignette=float(rng.uniform(0.0, 0.3)), noise_sigma=float(rng.uniform(1.0, 5.0)),
                     blur_px=float(rng.choice([0.0, rng.uniform(0.5, 1.5)])))
    half_w, half_h = FIELD_MM[0] / 2 - EDGE_MARGIN_MM, FIELD_MM[1] / 2 - EDGE_MARGIN_MM
    placed: list[tuple[float, float, float]] = []

    def spot(r: float) -> tuple[float, float]:
        for _ in range(1000):
            x, y = float(rng.uniform(-half_w + r, half_w - r)), float(rng.uniform(-half_h + r, half_h - r))
            if _far_from(placed, x, y, r):
                placed.append((x, y, r))
                return x, y
        raise RuntimeError("could not place an object on the test field")

    goal = spot(30.0)
    obstacles = []
    for _ in range(n_obstacles):
        x, y = spot(0.0)
        table, r = _random_obstacle(rng, x, y)
        placed[-1] = (x, y, r)
        if not _far_from(placed[:-1], x, y, r) or abs(x) + r > half_w or abs(y) + r > half_h:
            placed.pop()
            continue
        obstacles.append(table)
    robots = []
    for k in range(n_robots):
        x, y = spot(marker.body_radius_mm)
        robots.append((x, y, float(rng.uniform(-math.pi, math.pi)), k + 1))
    scene = parse_scene({"camera": camera, "robot": {"id": 1, "x_mm": robots[0][0], "y_mm": robots[0][1]},
                         "goal": {"x_mm": goal[0], "y_mm": goal[1]}, "obstacles": obstacles}, name)
    # One noise layer: a case is one frame, so a bank of layers would never be used.
    image = Renderer(scene, marker, seed=int(rng.integers(1 << 30)), noise_bank_size=1).render(robots, 0.0)
    return Case(name, scene, image, robots, scene.obstacles)


def accuracy_cases(width: int, height: int, n_cases: int, marker: MarkerConfig, seed: int = 0) -> list[Case]:
    rng = np.random.default_rng([seed, width, height])
    return [random_case(rng, width, height, marker, f"{width}x{height}#{i}") for i in range(n_cases)]
