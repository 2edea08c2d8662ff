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



def _cheapest_cost(free, start, goal, penalty):
    """Dijkstra over the same step costs as global_plan.astar: an independent reference."""
    import heapq
    rows, cols = free.shape
    best = {start: 0.0}
    heap = [(0.0, start)]
    while heap:
        g, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            return g
        if g > best[(r, c)]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr or dc) and 0 <= nr < rows and 0 <= nc < cols and free[nr, nc] \
                        and not (dr and dc and not (free[r, nc] and free[nr, c])):
                    cost = g + math.hypot(dr, dc) * (1.0 + penalty[nr, nc])
                    if cost < best.get((nr, nc), math.inf):
                        best[(nr, nc)] = cost
                        heapq.heappush(heap, (cost, (nr, nc)))
    return math.inf


def test_astar_finds_a_cheapest_path_of_free_steps_that_cut_no_corner():
    rng = np.random.default_rng(5)
    for _ in range(40):
        rows, cols = int(rng.integers(4, 40)), int(rng.integers(4, 60))
        free = rng.random((rows, cols)) > 0.3
        penalty = rng.uniform(0.0, 1.5, (rows, cols))     # the octile heuristic is admissible for these
        cells = np.argwhere(free)
        start, goal = (tuple(int(v) for v in cells[rng.integers(len(cells))]) for _ in range(2))
        path = astar(free, start, goal, penalty)
        best = _cheapest_cost(free, start, goal, penalty)
        if path is None:
            assert best == math.inf
            continue
        assert path[0] == start and path[-1] == goal
        cost = 0.0
        for (r, c), (nr, nc) in zip(path, path[1:]):
            assert free[nr, nc] and max(abs(nr - r), abs(nc - c)) == 1
            assert not (nr != r and nc != c and not (free[r, nc] and free[nr, c]))
            cost += math.hypot(nr - r, nc - c) * (1.0 + penalty[nr, nc])
        assert cost == pytest.approx(best, rel=1e-9)

def test_barn_score_arithmetic():
    assert barn_score(False, 10.0, 25.0) == 0.0
    assert barn_score(True, 10.0, 10.0) == pytest.approx(0.5)     # faster than 2 OT counts as 2 OT
    assert barn_score(True, 10.0, 40.0) == pytest.approx(0.25)
    assert barn_score(True, 10.0, 200.0) == pytest.approx(0.125)  # slower than 8 OT counts as 8 OT
    assert barn_score(True, math.inf, 10.0) == 0.0


# --- the navigators on the benchmark's worlds ----------------------------------------------

def _bench(variant: str, truth: bool, per_kind: int, seed: int = 0) -> list[dict]:
    from fieldnav.apps.bench_nav import run_world
    return [run_world(world, variant, truth, seed) for world in generate_worlds(per_kind, seed)]


@pytest.mark.parametrize("truth, per_kind", [(True, 2), (False, 1)], ids=["truth", "vision"])
def test_hybrid_reaches_every_reachable_bench_world_inside_the_field_without_touching(truth, per_kind):
    runs = _bench("hybrid", truth, per_kind)
    assert {r["kind"] for r in runs} == set(nav_worlds.KINDS)
    failed = [(r["world"], r["outcome"], r["detail"]) for r in runs if r["reachable"] and r["outcome"] != "reached"]
    assert failed == []          # the judge counts leaving the field, or touching anything, as a collision
    assert all(r["min_clearance_mm"] > 0 for r in runs)
    assert float(np.median([r["path_ratio"] for r in runs])) <= 1.2


def test_dwa_neither_stands_still_nor_touches_on_a_goal_near_world():
    # It stopped dead in front of every obstacle: an arc that would touch within its
    # 2 s horizon was inadmissible even where the robot could brake in time.
    run = next(r for r in _bench("dwa", True, 1) if r["kind"] == "goal_near")
    assert run["outcome"] == "reached" and run["min_clearance_mm"] > 0


def _wall_ahead(gap_mm: float, theta_rad: float = 0.0, goal_mm: tuple[float, float] | None = None):
    """A robot at the origin, a long wall across its way gap_mm from its edge, the goal behind it."""
    from fieldnav.core.messages import Obstacle
    from fieldnav.services.planner.perception import Perception
    x = ROBOT_RADIUS_MM + gap_mm
    wall = [(x, -600.0), (x + 80.0, -600.0), (x + 80.0, 600.0), (x, 600.0)]
    return Perception(robot_xy_mm=(0.0, 0.0), robot_theta_rad=theta_rad, goal_xy_mm=goal_mm or (x + 600.0, 0.0),
                      goal_radius_mm=30.0,
                      obstacles=[Obstacle(x_mm=x + 40.0, y_mm=0.0, radius_mm=600.0, contour_mm=wall)])


def test_dwa_admits_an_arc_that_would_touch_later_while_it_can_still_brake():
    from fieldnav.services.planner.dwa import dwa
    from fieldnav.services.planner.params import load_params
    from fieldnav.services.planner.registry import new_state
    # At full speed toward a wall 150 mm away: every arc of the window reaches it within the
    # 2 s horizon, yet braking takes 21 mm (eq. 14). It used to stop dead here.
    state = new_state()
    state.memory["dwa"] = {"v": 130.0, "w": 0.0}
    decision = dwa(_wall_ahead(150.0, goal_mm=(300.0, 900.0)), load_params(), state, 0.0)
    assert decision.ctrl == "drive" and decision.vl_mm_s + decision.vr_mm_s > 2 * 80.0
    # Inside the safety margin it may still turn away along the wall, toward the goal on its left.
    close = dwa(_wall_ahead(5.0, goal_mm=(-100.0, 800.0)), load_params(), new_state(), 0.0)
    assert close.ctrl == "drive" and close.vr_mm_s > close.vl_mm_s


def test_escape_follows_a_wall_slowly_when_it_is_near():
    from fieldnav.services.planner import escape as esc
    from fieldnav.services.planner.params import load_params
    from fieldnav.services.planner.registry import new_state
    params = load_params()
    for gap_mm, limit in ((15.0, 0.3), (esc.FOLLOW_GAP_MM, 1.0)):
        state = new_state()
        state.memory["escape"] = esc.EscapeMemory(following=True, gap_at_start_mm=0.0)   # never leaves
        decision = esc.escape(_wall_ahead(gap_mm, theta_rad=math.pi / 2), params, state, 0.0)
        v = decision.trace["v_mm_s"]
        assert "following" in decision.trace["variant"] and v <= limit * params.max_speed_mm_s + 1e-6, (gap_mm, v)


def test_the_live_planner_knows_the_field_from_the_topology_and_refuses_goals_off_it():
    from pathlib import Path

    from fieldnav.core.messages import GoalRequest
    from fieldnav.core.processes import command_line
    from fieldnav.core.topology import load_topology
    from fieldnav.services.planner.control import goal_problem

    repo = Path(__file__).resolve().parents[1]
    topology = load_topology(repo / "deploy" / "demo.toml")
    planner = next(p for p in topology.processes if p.service == "planner")
    argv = command_line(topology, planner, Path("/tmp/run"))
    assert argv[argv.index("--field-mm") + 1] == "1920,1440" and argv[argv.index("--navigator") + 1] == "hybrid"
    inside = GoalRequest(seq=1, stamp_ns=1, robot_id=1, x_mm=900.0, y_mm=-700.0)
    outside = GoalRequest(seq=1, stamp_ns=1, robot_id=1, x_mm=1000.0, y_mm=0.0)
    assert goal_problem(inside, 1, (1,), (1920.0, 1440.0)) is None
    assert "off the field" in goal_problem(outside, 1, (1,), (1920.0, 1440.0))
    assert goal_problem(outside, 1, (1,)) is None      # no field known: anything within the limits


def test_hybrid_replans_after_the_command_and_gives_the_same_commands_either_way():
    """hybrid's grid and A* work for the next frame is left in state.deferred (the planner
    service runs it once the command is out); run then or at the next decision, the
    commands are the same."""
    from fieldnav.services.planner.hybrid import hybrid
    from fieldnav.services.planner.params import load_params
    from fieldnav.services.planner.registry import new_state
    params = load_params()
    # The wall creeps 10 mm nearer every frame (as vision's outlines move): a new grid each time.
    frames = [_wall_ahead(400.0 - 10.0 * k, goal_mm=(700.0, 300.0)) for k in range(12)]
    after_sending, state = [], new_state()
    for k, perception in enumerate(frames):
        decision = hybrid(perception, params, state, k * 0.1)
        after_sending.append((decision.vl_mm_s, decision.vr_mm_s))
        assert (len(state.deferred) == 1) == (k > 0)   # the first plan is made before the first decision
        state.run_deferred()
    at_next_decision, state = [], new_state()
    for k, perception in enumerate(frames):
        decision = hybrid(perception, params, state, k * 0.1)
        at_next_decision.append((decision.vl_mm_s, decision.vr_mm_s))
    assert after_sending == at_next_decision
    assert state.memory["hybrid"].grids > 5
