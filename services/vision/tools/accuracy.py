"""Vision accuracy on the generated test set (``testset.accuracy_cases``).

Every frame is processed by a fresh pipeline (no tracking help: each frame is found
from scratch) with the camera's scale given, as after calibration. Measured against
the ground truth the renderer drew:

- robots: position error (mm) and heading error (degrees) of each true robot, matched
  to the nearest detection within MATCH_ROBOT_MM; unmatched truths are missed robots,
  unmatched detections phantom robots;
- goal: position error, or missed;
- obstacles: a detection matches a true obstacle when their area centroids are within
  max(MATCH_OBSTACLE_MIN_MM, MATCH_OBSTACLE_FRACTION × the true equivalent radius);
  recall = matched truths / truths, precision = matched detections / detections.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from fieldnav.core.scene import ObstacleShape
from fieldnav.services.vision.config import VisionConfig
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.services.vision.tools.testset import Case

MATCH_ROBOT_MM = 60.0            # a detection this close to a true robot is that robot
MATCH_OBSTACLE_MIN_MM = 15.0
MATCH_OBSTACLE_FRACTION = 0.25


@dataclass(kw_only=True)
class RobotScores:
    """What every accuracy table reports of the robots and the goal."""
    scale_given: bool
    frames: int
    robots: int
    robots_missed: int
    phantom_robots: int
    p95_position_mm: float
    max_position_mm: float
    p95_heading_deg: float
    max_heading_deg: float
    goals_missed: int
    p95_goal_mm: float

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(kw_only=True)
class AccuracyRow(RobotScores):
    """The emulated camera's test set at one resolution and scale."""
    width: int
    height: int
    mm_per_px: float
    obstacles: int
    obstacle_recall: float
    obstacle_precision: float
    p95_obstacle_centroid_mm: float


def area_centroid_and_radius(o: ObstacleShape) -> tuple[float, float, float]:
    """Area centroid (mm) and area-equivalent radius of a true obstacle (shoelace)."""
    if o.kind == "circle":
        return o.center_mm[0], o.center_mm[1], o.radius_mm
    p = np.asarray(o.vertices_mm, dtype=float)
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2.0
    cx = ((x + xn) * cross).sum() / (6.0 * area)
    cy = ((y + yn) * cross).sum() / (6.0 * area)
    return float(cx), float(cy), math.sqrt(abs(area) / math.pi)


def angle_error_deg(a: float, b: float) -> float:
    return abs(math.degrees(math.atan2(math.sin(a - b), math.cos(a - b))))


def _greedy_match(costs: list[tuple[float, int, int]]) -> list[tuple[float, int, int]]:
    used_a, used_b, out = set(), set(), []
    for c, a, b in sorted(costs):
        if a not in used_a and b not in used_b:
            used_a.add(a)
            used_b.add(b)
            out.append((c, a, b))
    return out


def _p95(values: list[float]) -> float:
    return float(np.percentile(values, 95)) if values else 0.0


def evaluate(cases: list[Case], config: VisionConfig, scale_given: bool = True) -> AccuracyRow:
    """Errors over the cases; without scale_given each frame measures its own scale
    from the robots' patch spacing (thesis 3.3.1), as an uncalibrated camera must."""
    pos, head, goal_err, obs_err = [], [], [], []
    robots = missed = phantoms = goals_missed = n_true_obs = n_found_obs = n_matched_obs = 0
    for case in cases:
        ids = [r[3] for r in case.robots]
        scale = case.scene.camera.mm_per_px if scale_given else 0.0
        seen = VisionPipeline(config, robot_ids=ids).process(case.image, 0, 0, scale)
        found = [r for r in seen.robots if not r.missing]
        pairs = _greedy_match([(math.hypot(f.x_mm - t[0], f.y_mm - t[1]), ti, fi)
                               for ti, t in enumerate(case.robots) for fi, f in enumerate(found)
                               if math.hypot(f.x_mm - t[0], f.y_mm - t[1]) <= MATCH_ROBOT_MM])
        robots += len(case.robots)
        missed += len(case.robots) - len(pairs)
        phantoms += len(found) - len(pairs)
        for dist, ti, fi in pairs:
            pos.append(dist)
            head.append(angle_error_deg(found[fi].theta_rad, case.robots[ti][2]))
        if seen.goal is None:
            goals_missed += 1
        else:
            goal_err.append(math.hypot(seen.goal.x_mm - case.scene.goal[0], seen.goal.y_mm - case.scene.goal[1]))
        truths = [area_centroid_and_radius(o) for o in case.obstacles]
        costs = []
        for ti, (tx, ty, tr) in enumerate(truths):
            gate = max(MATCH_OBSTACLE_MIN_MM, MATCH_OBSTACLE_FRACTION * tr)
            for fi, o in enumerate(seen.obstacles):
                d = math.hypot(o.x_mm - tx, o.y_mm - ty)
                if d <= gate:
                    costs.append((d, ti, fi))
        matched = _greedy_match(costs)
        obs_err += [d for d, _, _ in matched]
        n_true_obs += len(truths)
        n_found_obs += len(seen.obstacles)
        n_matched_obs += len(matched)
    cam = cases[0].scene.camera
    return AccuracyRow(
        width=cam.width_px, height=cam.height_px, mm_per_px=cam.mm_per_px, scale_given=scale_given,
        frames=len(cases), robots=robots,
        robots_missed=missed, phantom_robots=phantoms,
        p95_position_mm=_p95(pos), max_position_mm=max(pos, default=0.0),
        p95_heading_deg=_p95(head), max_heading_deg=max(head, default=0.0),
        goals_missed=goals_missed, p95_goal_mm=_p95(goal_err),
        obstacles=n_true_obs,
        obstacle_recall=n_matched_obs / n_true_obs if n_true_obs else 1.0,
        obstacle_precision=n_matched_obs / n_found_obs if n_found_obs else 1.0,
        p95_obstacle_centroid_mm=_p95(obs_err),
    )


def format_table(rows: list[AccuracyRow]) -> str:
    head = ("| camera | frames | robots (missed / phantom) | p95 position mm (max) | p95 heading ° (max) "
            "| goal missed, p95 mm | obstacles | recall | precision | p95 obstacle centroid mm |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        scale = f"{r.mm_per_px:g} mm/px" if r.scale_given else f"~{r.mm_per_px:g} mm/px, scale from patches"
        lines.append(f"| {r.width}×{r.height} at {scale} | {r.frames} | {r.robots} "
                     f"({r.robots_missed} / {r.phantom_robots}) | {r.p95_position_mm:.2f} ({r.max_position_mm:.2f}) "
                     f"| {r.p95_heading_deg:.2f} ({r.max_heading_deg:.2f}) | {r.goals_missed}, {r.p95_goal_mm:.2f} "
                     f"| {r.obstacles} | {r.obstacle_recall:.3f} | {r.obstacle_precision:.3f} "
                     f"| {r.p95_obstacle_centroid_mm:.2f} |")
    return "\n".join(lines)
