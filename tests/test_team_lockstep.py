"""A team in the lockstep runner: every robot driven and judged, each the others' obstacle."""
from __future__ import annotations

from pathlib import Path

import pytest

from fieldnav.core.scene import SceneError, load_scene, parse_scene
from fieldnav.sim.lockstep import run_scenario
from fieldnav.sim.presets import get_preset
from fieldnav.sim.variants import variant_setup

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def team_scene(robots: list[dict], goal: dict | None = None, **extra) -> dict:
    data = {"name": "team", "camera": {"width_px": 640, "height_px": 480, "mm_per_px": 3.0},
            "robots": robots, "time_limit_s": 30, **extra}
    if goal is not None:
        data["goal"] = goal
    return data


def run(scene, truth=True):
    navigator, params = variant_setup("thesis")
    return run_scenario(scene, navigator=navigator, params=params, preset=get_preset("thesis-lab"), truth=truth)


def test_every_robot_of_the_three_robot_scene_reaches_its_own_goal_through_vision():
    result = run(load_scene(SCENES / "three-robots.toml"), truth=False)
    assert result.outcome == "reached"
    assert [r.id for r in result.robots] == [1, 2, 3]
    assert all(r.outcome == "reached" for r in result.robots)
    assert result.path_mm == pytest.approx(sum(r.path_mm for r in result.robots))
    assert result.as_dict()["robots"][1]["outcome"] == "reached"


def test_robots_touching_each_other_is_a_collision():
    scene = parse_scene(team_scene([{"id": 1, "x_mm": 0, "y_mm": 0, "goal_mm": [600, 0]},
                                    {"id": 2, "x_mm": 170, "y_mm": 0, "theta_deg": 180, "goal_mm": [-600, 0]}]),
                        "touching.toml")
    result = run(scene)
    assert result.outcome == "collided" and result.time_s < 0.05
    assert [r.outcome for r in result.robots] == ["collided", "collided"]
    assert result.min_clearance_mm == pytest.approx(-10.0, abs=1.0)


def test_a_scene_without_a_goal_needs_every_robot_to_have_its_own():
    parse_scene(team_scene([{"id": 1, "x_mm": 0, "y_mm": 0, "goal_mm": [600, 0]}]), "ok.toml")
    with pytest.raises(SceneError, match=r"goal: missing: a \[goal\] table is needed unless every robot"):
        parse_scene(team_scene([{"id": 1, "x_mm": 0, "y_mm": 0}]), "bad.toml")
    with pytest.raises(SceneError, match=r"robots\[0\].goal_mm: .* outside the camera's view"):
        parse_scene(team_scene([{"id": 1, "x_mm": 0, "y_mm": 0, "goal_mm": [5000, 0]}]), "far.toml")


def test_the_run_is_reached_when_the_last_robot_of_the_team_arrives():
    scene = parse_scene(team_scene([{"id": 1, "x_mm": -300, "y_mm": 0, "goal_mm": [600, 0]},
                                    {"id": 2, "x_mm": -300, "y_mm": 400, "goal_mm": [-300, 400]}]),
                        "pair.toml")
    result = run(scene)
    # Robot 2 starts on its goal: reached at once; robot 1 drives on to its own.
    assert result.outcome == "reached"
    assert result.robots[1].time_s < result.robots[0].time_s


def test_eleven_robots_swap_across_the_circle_with_hybrid_through_vision():
    """Pinned (issue #12): hybrid, the default navigator, once left robot 8 trapped in the jam
    in the middle: theta_ref saturated at 90 degrees made v_pref point sideways while its
    sub-goal lay behind, and a robot wedged within the margin of three neighbours found
    every velocity equally bad and drove on into one of them."""
    navigator, params = variant_setup("hybrid")
    result = run_scenario(load_scene(SCENES / "team11-circle.toml"), navigator=navigator, params=params,
                          preset=get_preset("thesis-lab"), truth=False)
    assert [r.outcome for r in result.robots] == ["reached"] * 11, result.as_dict()["robots"]
    assert result.outcome == "reached"
    assert result.min_clearance_mm > 5.0      # never touching: not even a graze


def run_hybrid(name: str, *, truth: bool, seed: int = 0):
    navigator, params = variant_setup("hybrid")
    return run_scenario(load_scene(SCENES / f"{name}.toml"), navigator=navigator, params=params,
                        preset=get_preset("thesis-lab"), truth=truth, seed=seed)


def assert_every_robot_reached_untouched(result, robots: int):
    assert [r.outcome for r in result.robots] == ["reached"] * robots, result.as_dict()["robots"]
    assert result.outcome == "reached"
    assert result.min_clearance_mm > 5.0      # never touching: not even a graze


@pytest.mark.parametrize("truth", [False, True], ids=["vision", "truth"])
@pytest.mark.parametrize("name", ["team2-swap", "team2-corridor"])
def test_two_robots_head_on_pass_each_other_with_hybrid(name, truth):
    """The symmetric cases: a swap in the open and a head-on meeting between walls 580 mm
    apart. HRVO's rule of the road (both pass on the right) decides the side."""
    assert_every_robot_reached_untouched(run_hybrid(name, truth=truth), 2)


def test_eight_robots_swap_across_the_circle_with_hybrid_through_vision_seed_0():
    """Pinned (issue #12): robots 1 and 4 once held each other 10 mm apart in the middle until
    the time ran out: both velocity obstacles forbade every velocity, and which of them a
    20 mm brake distance stopped decided the run. HRVO's agreed side and the deadlock rule
    (the higher id backs off) let them through."""
    assert_every_robot_reached_untouched(run_hybrid("team8-circle", truth=False, seed=0), 8)


def test_the_live_team_scene_with_hybrid_and_perfect_perception():
    """Pinned (issue #12): robot 9 was herded back from the middle and judged trapped, with
    every seed (--truth has no noise)."""
    assert_every_robot_reached_untouched(run_hybrid("team", truth=True), 11)
