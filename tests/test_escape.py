"""Traps: the judge that calls a loop a loop, and the navigator that gets out of one."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fieldnav.sim.lockstep import run_scenario
from fieldnav.core.outcomes import TrapDetector
from fieldnav.sim.presets import get_preset
from fieldnav.core.scene import load_scene
from fieldnav.services.planner.params import load_params

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def feed(detector: TrapDetector, track, goal=(2000.0, 0.0), dt=0.1) -> float | None:
    """Time at which the detector first calls the track trapped, or None."""
    path = 0.0
    for i, (x, y) in enumerate(track):
        if i:
            path += math.hypot(x - track[i - 1][0], y - track[i - 1][1])
        gap = math.hypot(goal[0] - x, goal[1] - y)
        if detector.update(i * dt, gap, path, x, y):
            return i * dt
    return None


def circle(n, radius=250.0, period_s=8.0, dt=0.1):
    a = 2 * math.pi * np.arange(n) * dt / period_s
    return list(zip(radius * np.cos(a), radius * np.sin(a)))


def test_going_round_in_circles_is_trapped():
    assert feed(TrapDetector(), circle(600)) is not None


def test_a_detour_away_from_the_goal_is_not_trapped():
    """Loop for 12 s, then go round an obstacle's outside: 25 s farther from the goal, on new ground."""
    loop = circle(120)
    x0, y0 = loop[-1]
    detour = [(x0 - 13.0 * i, y0 + 5.0 * i) for i in range(1, 250)]
    assert feed(TrapDetector(), loop + detour) is None


def run(scene_name, navigator, truth=True, **params):
    scene = load_scene(SCENES / f"{scene_name}.toml")
    return run_scenario(scene, navigator=navigator, params=load_params().replace(**params),
                        preset=get_preset("thesis-lab"), truth=truth)


def test_thesis_controller_loops_in_the_u_for_ever():
    result = run("trap-escape", "layered", obstacle_model="closest_point")
    assert result.outcome == "trapped"


def test_escape_navigator_follows_the_boundary_out_and_reaches_the_goal():
    for truth in (True, False):
        result = run("trap-escape", "escape", truth=truth, obstacle_model="closest_point")
        assert result.outcome == "reached", (truth, result.as_dict())
        assert result.min_clearance_mm > 0
        # It left the U through its mouth: some of its path lies left of the U's open end.
        assert result.path[:, 1].min() < -450


def test_escape_navigator_drives_like_the_layered_one_when_not_trapped():
    plain = run("demo", "layered")
    escaping = run("demo", "escape")
    assert plain.outcome == escaping.outcome == "reached"
    assert abs(plain.time_s - escaping.time_s) < 0.05


def jitter(n, amplitude_mm=1.0):
    """A robot that stays put but for ±amplitude_mm of jitter: 2 mm of path a step, 400 mm per 20 s window."""
    return [(amplitude_mm * (-1) ** i, 0.0) for i in range(n)]


def test_a_robot_that_barely_moves_is_not_trapped():
    """Standing still or jittering in place makes no progress and stays on its own track, yet it
    is not going round in circles: the minimum travel per window (TRAP_MIN_PATH_MM) says so."""
    assert feed(TrapDetector(), [(0.0, 0.0)] * 600) is None
    assert feed(TrapDetector(), jitter(600)) is None
    # The same jitter, large enough to cover the minimum travel in a window, is a loop in place.
    assert feed(TrapDetector(), jitter(600, amplitude_mm=4.0)) is not None
