"""The thesis's chapter-4 outcomes, pinned for each experiment's faithful variant.

Every run is the lockstep runner under the `thesis-lab` preset (10 fps, 100 ms delay,
13 cm/s, 9600 baud), with perfect perception (truth) and through vision on the
rendered frames.  Known failures of the method (the gaps of a discrete arc, the graze
near a sharp edge, the goal too near an obstacle, the U trap) are tests of that failure.
"""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from fieldnav.sim.experiments import faithful_variant, run_experiment
from fieldnav.core.messages import Obstacle
from fieldnav.core.outcomes import TrapDetector
from fieldnav.sim.lockstep import RunResult
from fieldnav.apps.report import EXPECTATIONS, matches_thesis, verdict, write_report
from fieldnav.apps.scenario import main as scenario_main
from fieldnav.sim.experiments import reported_scenario_names, resolve_scene, scenario_names
from fieldnav.services.planner.perception import Perception
from fieldnav.sim.variants import VARIANTS

PERCEPTION = [pytest.param(True, id="truth"), pytest.param(False, id="vision")]
THESIS_SCENARIOS = [n for n in scenario_names() if n.startswith(("exp", "dynamic", "forces"))]

_runs: dict = {}


def run(name: str, variant: str | None = None, truth: bool = True):
    """One run per (scenario, variant, perception) for the whole file: runs are deterministic."""
    key = (name, variant, truth)
    if key not in _runs:
        _runs[key] = run_experiment(resolve_scene(name), variant, truth=truth)
    return _runs[key]


def crossings(xy: np.ndarray, axis: int, value: float) -> np.ndarray:
    """The other coordinate wherever the path crosses ``coordinate[axis] == value``."""
    a, b = xy[:-1], xy[1:]
    crossing = np.flatnonzero((a[:, axis] - value) * (b[:, axis] - value) <= 0)
    other = 1 - axis
    out = []
    for i in crossing:
        span = b[i, axis] - a[i, axis]
        f = 0.0 if span == 0 else (value - a[i, axis]) / span
        out.append(a[i, other] + f * (b[i, other] - a[i, other]))
    return np.array(out)


# --- The scene files ------------------------------------------------------------------

@pytest.mark.parametrize("name", THESIS_SCENARIOS)
def test_scene_states_the_thesis_result_and_its_faithful_variant(name):
    scene = resolve_scene(name)
    assert scene.thesis_outcome, "thesis_outcome says what the thesis reports"
    assert scene.extra.get("expect") in EXPECTATIONS
    assert faithful_variant(scene) in VARIANTS
    half_w, half_h = (s / 2 for s in scene.field_size_mm)
    start = scene.robots[0]
    assert abs(start.x_mm) + 90 <= half_w and abs(start.y_mm) + 90 <= half_h, "the robot starts in view"


def test_every_experiment_of_chapter_4_has_a_scene():
    for prefix in [f"exp{n:02d}" for n in range(1, 13)] + ["exp03b", "exp03c", "dynamic1", "dynamic2", "forces"]:
        assert any(n.startswith(prefix + "-") for n in THESIS_SCENARIOS), prefix


# --- Outcomes of the faithful variants ---------------------------------------------------

@pytest.mark.parametrize("truth", PERCEPTION)
@pytest.mark.parametrize("name", THESIS_SCENARIOS)
def test_faithful_variant_gives_the_thesis_outcome(name, truth):
    scene = resolve_scene(name)
    result = run(name, truth=truth).result
    assert matches_thesis(result.outcome, scene.extra["expect"]), result.as_dict()


@pytest.mark.parametrize("truth", PERCEPTION)
def test_arc_is_passed_on_the_left_when_the_robot_starts_turned_left(truth):
    experiment = run("exp01-arc-left", truth=truth)
    assert experiment.result.outcome == "reached"
    y = experiment.xy_mm[:, 1]
    assert y.max() > 400 and y.min() > -50        # over the top of the arc (tips at y = ±286)


@pytest.mark.parametrize("truth", PERCEPTION)
def test_arc_is_passed_on_the_right_when_the_robot_starts_turned_right(truth):
    experiment = run("exp02-arc-right", truth=truth)
    assert experiment.result.outcome == "reached"
    y = experiment.xy_mm[:, 1]
    assert y.min() < -400 and y.max() < 50


@pytest.mark.parametrize("truth", PERCEPTION)
def test_robot_passes_between_two_closely_spaced_obstacles(truth):
    experiment = run("exp03-passage", truth=truth)
    assert experiment.result.outcome == "reached"
    # The obstacles' inner edges are at y = ±120 where x = 0.
    at_gap = crossings(experiment.xy_mm, axis=0, value=0.0)
    assert len(at_gap) == 1 and abs(at_gap[0]) < 120 - 90


def test_side_passage_is_refused_and_the_robot_goes_round_the_far_wall():
    experiment = run("exp03b-wall-side-passage")
    assert experiment.result.outcome == "reached"
    # The passage is 40 < x < 260 on y = 0; the far wall B ends at x = 640.
    through_wall_line = crossings(experiment.xy_mm, axis=1, value=0.0)
    assert len(through_wall_line) == 1 and through_wall_line[0] > 640


@pytest.mark.parametrize("truth", PERCEPTION)
def test_discrete_arc_from_inside_the_robot_goes_for_the_gaps(truth):
    experiment = run("exp03c-inside-arc", truth=truth)
    assert experiment.result.outcome in ("collided", "trapped")
    xy = experiment.xy_mm
    # Never round a tip: the circles' centres lie 330 mm from (300, 0), so a robot
    # centre beyond 330 - 40 - 90 mm from it would be outside the arc.
    assert np.hypot(xy[:, 0] - 300, xy[:, 1]).max() < 330 - 40 - 90
    # Again and again at the gap on the line to the goal (between the circles at
    # (-25, +-57)): at least twice within 180 mm of its middle (body edge 90 mm from it).
    near_gap = np.hypot(xy[:, 0] + 25, xy[:, 1]) < 180
    assert int(near_gap[0]) + int(np.sum(near_gap[1:] & ~near_gap[:-1])) >= 2


def distance_to_segment(p, a, b) -> float:
    p, a, b = (np.asarray(v, dtype=float) for v in (p, a, b))
    f = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + f * (b - a))))


@pytest.mark.parametrize("truth", PERCEPTION)
def test_closest_point_grazes_sharp_edge(truth):
    experiment = run("exp08-sharp-edge", truth=truth)
    assert experiment.result.outcome == "collided"
    assert experiment.result.min_clearance_mm > -5     # a graze, not a crash through the obstacle
    x, y = experiment.result.path[-1, 1:3]             # true pose at the touch
    # Beside the spike (its near edge runs from (150, 0) to the tip (120, 190)), on the face.
    assert distance_to_segment((x, y), (150, 0), (120, 190)) < 90 + 15
    assert x < 150 and y < 90 + 15


@pytest.mark.parametrize("truth", PERCEPTION)
def test_pies_avoid_the_sharp_edge_that_the_closest_point_grazes(truth):
    experiment = run("exp08-sharp-edge", "thesis", truth=truth)
    assert experiment.result.outcome == "reached" and experiment.result.min_clearance_mm > 50


@pytest.mark.parametrize("truth", PERCEPTION)
def test_goal_near_obstacle_fails_without_goal_distance_rule(truth):
    experiment = run("exp09-goal-near-obstacle", "closest_point_no_rule", truth=truth)
    assert experiment.result.outcome != "reached"
    # Repelled: it never got as near the goal (320, 0) as the reach test asks (centre 160 mm).
    xy = experiment.result.path[:, 1:3]
    assert np.hypot(xy[:, 0] - 320, xy[:, 1]).min() > 160


@pytest.mark.parametrize("truth", PERCEPTION)
def test_goal_near_obstacle_is_reached_with_goal_distance_rule(truth):
    experiment = run("exp10-goal-near-obstacle-rule", "closest_point", truth=truth)
    assert experiment.result.outcome == "reached"
    assert np.all(np.abs(experiment.xy_mm[:, 1]) < 100)   # straight at it, not repelled sideways


def test_classical_potential_field_is_detected_as_trapped_not_timed_out():
    # The classical baseline settles into a local minimum inside the arc: the trap
    # detector must end the run long before the 60 s limit.
    result = run("exp03c-inside-arc", "classical").result
    assert result.outcome == "trapped" and result.time_s < 40


@pytest.mark.parametrize("truth", PERCEPTION)
def test_u_trap_is_detected_as_trapped(truth):
    result = run("exp12-u-trap", truth=truth).result
    assert result.outcome == "trapped" and result.time_s < 0.9 * 90   # the detector, not the time limit


@pytest.mark.parametrize("truth", PERCEPTION)
def test_pies_get_out_of_a_sharp_edged_obstacle(truth):
    experiment = run("exp11-pies-sharp-edge", "thesis", truth=truth)
    assert experiment.result.outcome == "reached"
    # Out of the V's mouth and round an arm's end (the arms end at x = -45, y = +-289).
    assert experiment.xy_mm[:, 1].min() < -289 or experiment.xy_mm[:, 1].max() > 289


@pytest.mark.parametrize("truth", PERCEPTION)
def test_closest_point_runs_into_the_sharp_edged_obstacle(truth):
    experiment = run("exp11-pies-sharp-edge", "closest_point", truth=truth)
    assert experiment.result.outcome == "collided"
    x, y = experiment.result.path[-1, 1:3]
    assert -45 < x < 191 and abs(y) < 100      # wedged between the arms, toward the apex


# --- The trap detector (outcomes.py) ------------------------------------------------------

def test_trap_detector_flags_a_robot_circling_without_progress():
    trap = TrapDetector()
    path, trapped_at = 0.0, None
    for i in range(400):
        t = i * 0.1
        path += 13.0                                          # 130 mm/s
        gap = 500 + 200 * math.sin(t)                         # round and round, never nearer than 300
        if trap.update(t, gap, path):
            trapped_at = t
            break
    assert trapped_at is not None and trapped_at < 30


def test_trap_detector_flags_a_slow_loop_whose_laps_outlast_its_window():
    """Laps of ~16 s (trap-escape's U): a 20 s window never holds a whole earlier lap,
    so the going-round test looks at TRAP_TRACK_S of track."""
    def first_flag(trap):
        path = 0.0
        for i in range(900):
            t = i * 0.1
            path += 12.0                                     # 120 mm/s round a circle of 300 mm
            a = t * 120.0 / 300.0
            x, y = 300.0 * math.cos(a), 300.0 * math.sin(a)
            if trap.update(t, math.hypot(900.0 - x, y) - 30.0, path, x, y):
                return t
        return None
    flagged = first_flag(TrapDetector())
    assert flagged is not None and flagged < 45
    assert first_flag(TrapDetector(track_s=20.0)) is None      # what a 20 s track misses


def test_trap_detector_leaves_a_robot_that_keeps_getting_nearer_alone():
    trap = TrapDetector()
    for i in range(600):
        t = i * 0.1
        assert not trap.update(t, 5000 - 5.0 * i, 13.0 * i)  # 50 mm/s nearer, 130 mm/s travelled


# --- Perception of vision's polygon outlines ------------------------------------------------

def test_a_wall_reported_by_its_corners_is_seen_in_its_middle():
    # Vision sends a rectangle's outline as its 4 vertices; the wall's middle is what is near.
    wall = Obstacle(x_mm=300.0, y_mm=0.0, radius_mm=150.0,
                    contour_mm=[[260.0, -400.0], [340.0, -400.0], [340.0, 400.0], [260.0, 400.0]])
    p = Perception(robot_xy_mm=(0.0, 0.0), robot_theta_rad=0.0, goal_xy_mm=(800.0, 0.0),
                   goal_radius_mm=30.0, obstacles=[wall])
    seen = p.sense_points(350.0, math.pi / 2)
    assert seen.centre_distance_mm.size > 0 and seen.centre_distance_mm.min() == pytest.approx(260.0, abs=1.0)


# --- The report -------------------------------------------------------------------------------

def test_report_has_a_row_per_scenario_and_links_its_images(tmp_path):
    report = write_report(tmp_path, truth=True, scenarios=["exp09-goal-near-obstacle", "exp12-u-trap"])
    text = report.read_text()
    assert "| `exp09-goal-near-obstacle` | fails: repelled from the goal" in text
    row = next(line for line in text.splitlines() if line.startswith("| `exp12-u-trap`"))
    assert "**trapped**" in row and row.endswith("| as the thesis |")
    for name in ("exp09-goal-near-obstacle", "exp12-u-trap"):
        assert f"](images/{name}.jpg)" in text
        assert (tmp_path / "images" / f"{name}.jpg").stat().st_size > 10_000


def test_report_says_where_the_faithful_variant_differs_and_why():
    scene = resolve_scene("exp12-u-trap")
    collided = RunResult("exp12-u-trap", "closest_point", "thesis-lab", 0, "collided", 12.0, 900.0, -1.0, 0.0, 120, 0.1)
    assert verdict(scene, collided).startswith("**differs**: `closest_point` collided, the thesis trapped.")
    assert verdict(scene, replace(collided, outcome="trapped")) == "as the thesis"


def test_report_takes_plug_in_variants(tmp_path):
    plugin = tmp_path / "my_nav.py"
    plugin.write_text("from fieldnav.services.planner.registry import get_navigator\n"
                      "decide = get_navigator('closest_point')\n")
    report = write_report(tmp_path / "out", truth=True, scenarios=["exp10-goal-near-obstacle-rule"],
                          variants=[f"{plugin}:decide"])
    lines = report.read_text().splitlines()
    assert f"| `{plugin}:decide` |" in next(line for line in lines if line.startswith("| scenario |"))
    row = next(line for line in lines if line.startswith("| `exp10-"))
    assert row.count("**reached**") == 1 and row.endswith("| as the thesis |")


# --- The command line ---------------------------------------------------------------------

def test_scenes_marked_report_false_are_left_out_of_run_all_and_the_report():
    names = reported_scenario_names()
    assert "three-robots" not in names and "demo" not in names
    assert set(THESIS_SCENARIOS) <= set(names)
    assert resolve_scene("three-robots").extra["report"] is False   # still runs by name


def test_scenario_run_takes_a_plug_in_variant(tmp_path, capsys):
    plugin = tmp_path / "my_nav.py"
    plugin.write_text("from fieldnav.services.planner.registry import get_navigator\n"
                      "decide = get_navigator('closest_point')\n")
    assert scenario_main(["run", "exp10", "--truth", "--json", "--variant", f"{plugin}:decide"]) == 0
    line = json.loads(capsys.readouterr().out.strip())
    assert line["variant"] == f"{plugin}:decide" and line["outcome"] == "reached"


@pytest.mark.parametrize("command", [["run", "exp10"], ["report", "--out", "unused"]])
def test_scenario_cli_refuses_an_unknown_variant_in_one_line(command, capsys):
    assert scenario_main(command + ["--variant", "no_such_variant"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no_such_variant" in err and "closest_point_no_rule" in err


@pytest.mark.parametrize("name", ["exp09-goal-near-obstacle", "exp12-u-trap", "trap-escape"])
def test_hybrid_solves_what_the_thesis_s_controller_could_not_through_vision(name):
    result = run(name, "hybrid", truth=False).result
    assert result.outcome == "reached" and result.min_clearance_mm > 0


def test_report_s_bench_nav_section_has_the_table_and_a_picture_of_every_failure(tmp_path):
    from fieldnav.apps.report import nav_section
    (tmp_path / "images").mkdir()
    lines = nav_section(tmp_path, tmp_path / "images", "thesis-lab", True, per_kind=1, variants=["closest_point"])
    text = "\n".join(lines)
    assert "closest_point  all        truth    2/4   50%" in text     # the U-trap and the passage fail
    pictures = [line for line in lines if line.startswith("![closest_point ")]
    assert [p.split("]")[0] for p in pictures] == ["![closest_point u_trap-0", "![closest_point passage-0"]
    assert all((tmp_path / line.split("(")[1].rstrip(")")).stat().st_size > 10_000 for line in pictures)
