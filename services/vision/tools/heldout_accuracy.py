"""Vision accuracy on the held-out frames (``heldout.py``): one row per condition and
scale source.

- Scale given: every frame by a fresh pipeline with the camera's mm per pixel, as
  after calibration.
- Scale from patches: one pipeline per seed goes through that seed's clip of
  CLIP_FRAMES frames (one camera, things moved between frames), measuring the scale
  from the robots' patch spacing as an uncalibrated camera must; every frame counts.

Robots are matched to truth within MATCH_ROBOT_MM. A true robot that must be seen
and is not is missed; a detection matching no true robot, or one whose patch the
image edge cuts (such a robot must be flagged and given no pose), is a phantom. The
goal is missed when none is reported, a phantom when the one reported is more than
MATCH_ROBOT_MM from the truth; obstacles match as in ``accuracy.py``.

A frame without a scale (from the patches, before they agree on one: ``scale.py``)
gives no millimetres and says so (``FieldPoses.valid`` false). It is scored as that,
not as its robots, goal and obstacles missed: the row counts such frames and the
robots that must be seen in them (``frames_without_scale``, ``robots_without_scale``);
every other figure is over the frames with a scale, where a robot not found is
missed as before.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fieldnav.services.vision.config import VisionConfig
from fieldnav.services.vision.pipeline import VisionPipeline
from fieldnav.services.vision.tools.accuracy import (MATCH_OBSTACLE_FRACTION, MATCH_OBSTACLE_MIN_MM, MATCH_ROBOT_MM,
                                                     RobotScores, _greedy_match, _p95, angle_error_deg)
from fieldnav.services.vision.tools.heldout import CONDITIONS, CUT, VISIBLE, HeldoutFrame, heldout_frame

CLIP_FRAMES = 8     # frames per seed when the scale is measured from the patches


@dataclass(kw_only=True)
class HeldoutRow(RobotScores):
    """One held-out condition."""
    condition: str
    phantom_goals: int
    obstacles_missed: int
    phantom_obstacles: int
    frames_without_scale: int
    robots_without_scale: int   # robots that must be seen, in the frames without a scale


class _Tally:
    def __init__(self):
        self.pos, self.head, self.goal = [], [], []
        self.frames = self.robots = self.missed = self.phantoms = 0
        self.goals_missed = self.phantom_goals = self.obs_missed = self.phantom_obs = 0
        self.no_scale = self.robots_no_scale = 0

    def score(self, frame: HeldoutFrame, seen) -> list[str]:
        """Scores one frame; gives what it got wrong (missed and phantom things), if anything."""
        self.frames += 1
        if not seen.valid:
            self.no_scale += 1
            self.robots_no_scale += sum(1 for t in frame.robots if t.expect == VISIBLE)
            return []
        faults = []
        found = [r for r in seen.robots if not r.missing]
        matches = _greedy_match([(math.hypot(f.x_mm - t.x_mm, f.y_mm - t.y_mm), ti, fi)
                                 for ti, t in enumerate(frame.robots) for fi, f in enumerate(found)
                                 if math.hypot(f.x_mm - t.x_mm, f.y_mm - t.y_mm) <= MATCH_ROBOT_MM])
        matched_truths = {ti for _, ti, _ in matches}
        self.robots += sum(1 for t in frame.robots if t.expect == VISIBLE)
        for ti, t in enumerate(frame.robots):
            if t.expect == VISIBLE and ti not in matched_truths:
                self.missed += 1
                faults.append(f"robot missed at ({t.x_mm:.0f}, {t.y_mm:.0f}) mm")
        matched_found = {fi for _, _, fi in matches}
        for fi, f in enumerate(found):
            if fi not in matched_found:
                self.phantoms += 1
                faults.append(f"phantom robot at ({f.x_mm:.0f}, {f.y_mm:.0f}) mm")
        for dist, ti, fi in matches:
            truth = frame.robots[ti]
            if truth.expect == CUT:
                self.phantoms += 1
                faults.append(f"robot cut by the edge given a pose at ({truth.x_mm:.0f}, {truth.y_mm:.0f}) mm")
            elif truth.expect == VISIBLE:
                self.pos.append(dist)
                self.head.append(angle_error_deg(found[fi].theta_rad, truth.theta_rad))
        gx, gy, _ = frame.goal
        if seen.goal is None:
            self.goals_missed += 1
            faults.append("goal missed")
        else:
            d = math.hypot(seen.goal.x_mm - gx, seen.goal.y_mm - gy)
            if d > MATCH_ROBOT_MM:
                self.phantom_goals += 1
                self.goals_missed += 1
                faults.append(f"goal {d:.0f} mm off")
            else:
                self.goal.append(d)
        costs = []
        for ti, (tx, ty, tr) in enumerate(frame.obstacles):
            gate = max(MATCH_OBSTACLE_MIN_MM, MATCH_OBSTACLE_FRACTION * tr)
            costs += [(math.hypot(o.x_mm - tx, o.y_mm - ty), ti, fi) for fi, o in enumerate(seen.obstacles)
                      if math.hypot(o.x_mm - tx, o.y_mm - ty) <= gate]
        matched = _greedy_match(costs)
        self.obs_missed += len(frame.obstacles) - len(matched)
        self.phantom_obs += len(seen.obstacles) - len(matched)
        if len(matched) < max(len(frame.obstacles), len(seen.obstacles)):
            faults.append(f"obstacles {len(frame.obstacles) - len(matched)} missed, "
                          f"{len(seen.obstacles) - len(matched)} phantom")
        return faults

    def row(self, condition: str, scale_given: bool) -> HeldoutRow:
        return HeldoutRow(condition=condition, scale_given=scale_given, frames=self.frames, robots=self.robots,
                          robots_missed=self.missed, phantom_robots=self.phantoms,
                          p95_position_mm=_p95(self.pos), max_position_mm=max(self.pos, default=0.0),
                          p95_heading_deg=_p95(self.head), max_heading_deg=max(self.head, default=0.0),
                          goals_missed=self.goals_missed, phantom_goals=self.phantom_goals, p95_goal_mm=_p95(self.goal),
                          obstacles_missed=self.obs_missed, phantom_obstacles=self.phantom_obs,
                          frames_without_scale=self.no_scale, robots_without_scale=self.robots_no_scale)


def _robot_ids(frame: HeldoutFrame) -> list[int]:
    return list(range(1, max(11, len(frame.robots)) + 1))


def evaluate_condition(condition: str, config: VisionConfig, seeds: int, scale_given: bool,
                       first_seed: int = 0) -> HeldoutRow:
    tally = _Tally()
    for seed in range(first_seed, first_seed + seeds):
        if scale_given:
            frame = heldout_frame(condition, seed, config.marker)
            seen = VisionPipeline(config, robot_ids=_robot_ids(frame)).process(frame.image, 0, 0, frame.mm_per_px)
            tally.score(frame, seen)
            continue
        pipeline = VisionPipeline(config, robot_ids=list(range(1, 12)))
        for k in range(CLIP_FRAMES):
            frame = heldout_frame(condition, seed, config.marker, frame=k)
            # Things jump between the clip's frames: a new pipeline's tracks, the same learned scale.
            pipeline.tracker = VisionPipeline(config, robot_ids=list(range(1, 12))).tracker
            tally.score(frame, pipeline.process(frame.image, k * 100_000_000, k, 0.0))
    return tally.row(condition, scale_given)


def evaluate_frames_given(condition: str, config: VisionConfig, seeds: int, frames: int,
                          first_seed: int = 0, progress=None) -> tuple[HeldoutRow, list[tuple[int, int, str]]]:
    """Frames 0 … frames-1 of each seed, each by a fresh pipeline with the scale given
    (``heldout_sweep``): the row, and (seed, frame, what) for everything got wrong.
    progress(seeds done, seeds), if given, after each seed."""
    tally, faults = _Tally(), []
    for done, seed in enumerate(range(first_seed, first_seed + seeds), start=1):
        for k in range(frames):
            frame = heldout_frame(condition, seed, config.marker, frame=k)
            seen = VisionPipeline(config, robot_ids=_robot_ids(frame)).process(frame.image, 0, 0, frame.mm_per_px)
            faults += [(seed, k, what) for what in tally.score(frame, seen)]
        if progress is not None:
            progress(done, seeds)
    return tally.row(condition, True), faults


def evaluate_heldout(config: VisionConfig, seeds: int, conditions=None, first_seed: int = 0) -> list[HeldoutRow]:
    rows = []
    for condition in conditions or CONDITIONS:
        for scale_given in (True, False):
            rows.append(evaluate_condition(condition, config, seeds, scale_given, first_seed))
    return rows


def format_heldout_table(rows: list[HeldoutRow]) -> str:
    head = ("| held-out condition | scale | frames | robots (missed / phantom) | p95 position mm (max) "
            "| p95 heading ° (max) | goal missed / phantom, p95 mm | obstacles missed / phantom "
            "| frames without scale (robots in them) |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        scale = "given" if r.scale_given else "from patches"
        lines.append(f"| {r.condition} | {scale} | {r.frames} | {r.robots} ({r.robots_missed} / {r.phantom_robots}) "
                     f"| {r.p95_position_mm:.2f} ({r.max_position_mm:.2f}) | {r.p95_heading_deg:.2f} "
                     f"({r.max_heading_deg:.2f}) | {r.goals_missed} / {r.phantom_goals}, {r.p95_goal_mm:.2f} "
                     f"| {r.obstacles_missed} / {r.phantom_obstacles} "
                     f"| {r.frames_without_scale} ({r.robots_without_scale}) |")
    return "\n".join(lines)
