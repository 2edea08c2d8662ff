"""Navigation beyond the thesis: generated worlds, A*, the BARN score, field walls, the new navigators."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fieldnav.core.body import ROBOT_RADIUS_MM
from fieldnav.services.planner.global_plan import astar, optimal_length_mm, rasterise
from fieldnav.sim import nav_worlds
from fieldnav.sim.nav_worlds import barn_score, build_world, generate_worlds


def test_generator_is_seeded_and_deterministic():
    a = generate_worlds(1, seed=3)
    b = generate_worlds(1, seed=3)
    c = generate_worlds(1, seed=4)
    assert [w.kind for w in a] == list(nav_worlds.KINDS)
    assert [w.scene.obstacles for w in a] == [w.scene.obstacles for w in b]
    assert [w.optimal_mm for w in a] == [w.optimal_mm for w in b]
    assert [w.scene.obstacles for w in a] != [w.scene.obstacles for w in c]


def test_generated_worlds_are_reachable_with_a_finite_optimal_length_no_shorter_than_the_straight_line():
    for world in generate_worlds(1, seed=0):
        assert world.reachable, world.scene.name
        start, goal = world.scene.robots[0], world.scene.goal
        straight = math.hypot(goal[0] - start.x_mm, goal[1] - start.y_mm)
        reach = nav_worlds.GOAL_RADIUS_MM + ROBOT_RADIUS_MM + 40.0
        assert straight - reach - 30.0 <= world.optimal_mm < 5 * straight
        assert world.scene.field_size_mm == pytest.approx((3000.0, 2000.0), abs=3.0)


def test_a_passage_narrower_than_the_robot_is_unreachable_and_a_wide_one_is_not():
    rng = np.random.default_rng(0)
    blocked = build_world("passage", 0, nav_worlds.passage(rng, 0.0, gap_ratio=0.9), 130.0)
    assert not blocked.reachable
    rng = np.random.default_rng(0)
    open_world = build_world("passage", 0, nav_worlds.passage(rng, 0.0, gap_ratio=1.4), 130.0)
    assert open_world.reachable


def test_astar_goes_round_a_wall_and_the_field_edges_are_walls():
    # A wall across the whole field but for a gap at its top: the path must climb to it.
    wall = np.array([(-40, -1000), (40, -1000), (40, 600), (-40, 600)], float)
    grid = rasterise((3000.0, 2000.0), 20.0, [wall])
    length = optimal_length_mm(grid, 90.0, (-1000.0, 0.0), (1000.0, 0.0))
    assert length > 2 * math.hypot(1000, 700) - 50
    # Closing the gap (the wall reaches the top edge) leaves no way round: the edge is a wall.
    closed = rasterise((3000.0, 2000.0), 20.0, [np.array([(-40, -1000), (40, -1000), (40, 1000), (-40, 1000)], float)])
    assert math.isinf(optimal_length_mm(closed, 90.0, (-1000.0, 0.0), (1000.0, 0.0)))
    free = closed.free(90.0)
    assert astar(free, closed.cell_of(-1000, 0), closed.cell_of(1000, 0)) is None


def test_barn_score_arithmetic():
    assert barn_score(False, 10.0, 25.0) == 0.0
    assert barn_score(True, 10.0, 10.0) == pytest.approx(0.5)     # faster than 2 OT counts as 2 OT
    assert barn_score(True, 10.0, 40.0) == pytest.approx(0.25)
    assert barn_score(True, 10.0, 200.0) == pytest.approx(0.125)  # slower than 8 OT counts as 8 OT
    assert barn_score(True, math.inf, 10.0) == 0.0
