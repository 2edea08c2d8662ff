"""The lockstep judge's prepared obstacles give clearance_mm's values to the bit."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fieldnav.core.scene import Motion, ObstacleShape, load_scene
from fieldnav.core.world import ObstacleTimeline, StillMemo, clearance_mm

SCENES = Path(__file__).resolve().parents[1] / "scenes"



def _obstacles():
    square = ((300.0, 400.0), (460.0, 400.0), (460.0, 560.0), (300.0, 560.0))
    return (
        ObstacleShape("circle", (-250.0, 300.0), radius_mm=90.0),
        ObstacleShape("polygon", (380.0, 480.0), vertices_mm=square, motion=Motion((0.0, -130.0), 0.0, 8.0)),
        ObstacleShape("circle", (600.0, 100.0), radius_mm=90.0, motion=Motion((-100.0, 0.0), 1.0, 6.0)),
        ObstacleShape("polygon", (0.0, -200.0), vertices_mm=((-100.0, -250.0), (120.0, -230.0), (0.0, -100.0))),
    )


def test_moving_and_still_obstacles_give_clearance_mm_to_the_bit():
    obstacles = _obstacles()
    timeline = ObstacleTimeline(obstacles)
    rng = np.random.default_rng(3)
    for t_s in np.arange(0.0, 10.0, 0.01):        # through the motions, their stops and after
        placed = timeline.at(float(t_s))
        moved = tuple(o.at(float(t_s)) for o in obstacles)
        for x, y in rng.uniform(-800, 800, (3, 2)):
            assert placed.clearance_mm(x, y) == clearance_mm(moved, x, y)


def test_scene_obstacles_and_none():
    scene = load_scene(SCENES / "exp12-u-trap.toml")
    placed = ObstacleTimeline(scene.obstacles).at(1.0)
    for x, y in np.random.default_rng(4).uniform(-900, 900, (200, 2)):
        assert placed.clearance_mm(x, y) == clearance_mm(scene.obstacles, x, y)
    assert ObstacleTimeline(()).at(0.0).clearance_mm(1.0, 2.0) == math.inf


def test_above_the_exact_limit_a_lower_bound_that_stays_above_it():
    """exact_up_to_mm: at or below it the exact clearance; above it a value above it too and
    never above the exact one (what the lockstep judge relies on to skip pointPolygonTest)."""
    obstacles = _obstacles()
    timeline = ObstacleTimeline(obstacles)
    rng = np.random.default_rng(5)
    bounded = 0
    for t_s in np.arange(0.0, 10.0, 0.05):
        placed = timeline.at(float(t_s))
        moved = tuple(o.at(float(t_s)) for o in obstacles)
        for x, y in rng.uniform(-800, 800, (4, 2)):
            exact = clearance_mm(moved, x, y)
            for limit in (0.0, 15.0, 120.0, exact, np.nextafter(exact, -math.inf)):
                got = placed.clearance_mm(x, y, limit)
                if exact <= limit:
                    assert got == exact
                else:
                    assert limit < got <= exact
                    bounded += got != exact
    assert bounded > 100      # the bound is used, not only the exact figure


def test_a_robot_walking_with_its_memo_is_told_what_its_judge_needs():
    """A robot's walk of 1.3 mm ticks past still and moving obstacles, its limit the least
    clearance so far (as the lockstep judge asks): the least and the touching come out as
    from the exact clearances, and the memo spares most looks at the still obstacles."""
    scene = load_scene(SCENES / "exp01-arc-left.toml")
    obstacles = scene.obstacles + _obstacles()
    timeline = ObstacleTimeline(obstacles)
    memo, least, least_exact, remembered = StillMemo(), math.inf, math.inf, 0
    rng = np.random.default_rng(6)
    x, y, heading = -700.0, 0.0, 0.0
    for tick in range(3000):
        t_s = tick * 0.01
        heading += rng.normal(0.0, 0.05)
        x, y = x + 1.3 * math.cos(heading), y + 1.3 * math.sin(heading)
        exact = clearance_mm(tuple(o.at(t_s) for o in obstacles), x, y)
        before = memo.x_mm, memo.y_mm
        got = timeline.at(t_s).clearance_mm(x, y, max(0.0, least), memo)
        remembered += (memo.x_mm, memo.y_mm) == before
        assert (got < 0) == (exact < 0)
        least, least_exact = min(least, got), min(least_exact, exact)
        assert least == least_exact
    assert remembered > 1500 and least < 0.0, (remembered, least)   # it did touch one
