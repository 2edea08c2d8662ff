"""The layered potential-field controller (thesis 2.3.3-2.5.3) on known geometry.

Angles are CCW positive, relative to the robot's heading.  The robot sits at the
origin facing +x unless a test says otherwise, so a point (x, y) has bearing atan2(y, x).
"""
from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from fieldnav.core.messages import ControllerTrace, FieldPoses, Goal, Obstacle, RobotPose, encode
from fieldnav.core.scene import parse_scene
from fieldnav.services.planner import arbitration, layers
from fieldnav.services.planner.controller import TRACE_FIELDS, NavigatorState, decide
from fieldnav.services.planner.motion_control import wheel_speeds
from fieldnav.services.planner.obstacle_models import closest_point, pies
from fieldnav.services.planner.params import ParamsError, load_params
from fieldnav.core.geometry import circle_outline
from fieldnav.services.planner.perception import Perception
from fieldnav.services.planner.registry import NavigatorError, get_navigator, list_navigators, new_state
from fieldnav.services.planner.speed_laws import distance_cos_speed, proximity_speed_cap

DEG = math.pi / 180
ROBOT_R = 90.0


@pytest.fixture(scope="module")
def params():
    return load_params()


def point_obstacle(x, y):
    """An obstacle that is a single outline point: isolates one bearing and distance."""
    return Obstacle(x_mm=x, y_mm=y, radius_mm=1.0, contour_mm=[[x, y]])


def at_bearing(bearing_deg, centre_distance_mm):
    b = bearing_deg * DEG
    return point_obstacle(centre_distance_mm * math.cos(b), centre_distance_mm * math.sin(b))


def view(goal_xy, obstacles, theta=0.0, goal_radius=30.0):
    return Perception(robot_xy_mm=(0.0, 0.0), robot_theta_rad=theta, goal_xy_mm=goal_xy,
                      goal_radius_mm=goal_radius, obstacles=obstacles, robot_radius_mm=ROBOT_R)


def run(perception, params, **overrides):
    return decide(perception, params.replace(**overrides) if overrides else params, NavigatorState(), 0.0)


# --- OA layer (2.4.1) ----------------------------------------------------------------

@pytest.mark.parametrize("model", ["closest_point", "pies", "circles"])
def test_obstacle_dead_ahead_takes_full_weight_and_turns_90_toward_goal_side(params, model):
    goal_left = (800.0, 300.0)
    obstacles = [Obstacle(x_mm=250.0, y_mm=0.0, radius_mm=50.0, contour_mm=circle_outline(250.0, 0.0, 50.0, 10.0))]
    for arb in ("original", "modified"):
        d = run(view(goal_left, obstacles), params, obstacle_model=model, arbitration=arb,
                goal_distance_rule=False)
        assert d.trace["theta_oa_rad"] == pytest.approx(90 * DEG)
        if arb == "original":
            assert d.trace["weight_oa"] == pytest.approx(1.0)
    goal_right = (800.0, -300.0)
    d = run(view(goal_right, obstacles), params, obstacle_model=model, arbitration="original")
    assert d.trace["weight_oa"] == pytest.approx(1.0)
    assert d.trace["theta_oa_rad"] == pytest.approx(-90 * DEG)
    assert d.vl_mm_s > d.vr_mm_s  # turning right


def test_obstacle_30_degrees_left_asks_for_60_degrees_right(params):
    d = run(view((1000.0, 0.0), [at_bearing(30, 200)]), params, oa_gain=1.0, obstacle_model="closest_point")
    assert d.trace["theta_oa_rad"] == pytest.approx(-60 * DEG)
    d = run(view((1000.0, 0.0), [at_bearing(-30, 200)]), params, oa_gain=1.0, obstacle_model="closest_point")
    assert d.trace["theta_oa_rad"] == pytest.approx(60 * DEG)


def test_oa_gain_bends_the_arctan_but_stays_within_90_degrees():
    f_r, f_theta = layers.obstacle_force(100.0, 30 * DEG, 2000.0)
    assert layers.oa_heading_change(f_r, f_theta, 3.0, 1.0) == pytest.approx(-math.atan(3 / math.tan(30 * DEG)))
    assert abs(layers.oa_heading_change(f_r, f_theta, 1e6, 1.0)) < math.pi / 2 + 1e-12
    # Abeam: nothing to correct.
    f_r, f_theta = layers.obstacle_force(100.0, 90 * DEG, 2000.0)
    assert layers.oa_heading_change(f_r, f_theta, 1.0, 1.0) == pytest.approx(0.0, abs=1e-12)


def test_repulsion_points_away_from_the_obstacle_and_falls_with_distance_squared():
    f_r, f_theta = layers.obstacle_force(100.0, 0.0, 2000.0)
    assert (f_r, f_theta) == pytest.approx((-0.2, 0.0))
    assert layers.obstacle_force(200.0, 0.0, 2000.0)[0] == pytest.approx(-0.05)
    assert math.isfinite(layers.obstacle_force(-5.0, 0.0, 2000.0)[0])  # overlapping stays finite


# --- DTG layer (2.4.2) and motion control (2.4.4) ----------------------------------

def test_goal_straight_ahead_without_obstacles_drives_straight(params):
    d = run(view((1000.0, 0.0), []), params)
    assert d.ctrl == "drive"
    assert d.trace["theta_ref_rad"] == 0.0
    assert d.vl_mm_s == d.vr_mm_s == params.max_speed_mm_s
    assert d.trace["obs_point_mm"] is None and d.trace["weight_oa"] == 0.0


def test_goal_to_the_left_speeds_up_the_right_wheel(params):
    d = run(view((600.0, 400.0), []), params)
    assert d.trace["theta_dtg_rad"] == pytest.approx(math.atan2(400, 600))
    assert d.vr_mm_s > d.vl_mm_s


@pytest.mark.parametrize("goal_xy, left", [((-600.0, 200.0), True), ((-600.0, -200.0), False),
                                           ((-600.0, 0.0), True)])
def test_goal_behind_still_turns_toward_the_goals_side(params, goal_xy, left):
    d = run(view(goal_xy, []), params)
    assert d.trace["theta_dtg_rad"] == pytest.approx((90 if left else -90) * DEG)
    assert (d.vr_mm_s > d.vl_mm_s) == left


def test_heading_is_respected(params):
    # Facing +y, a goal at +x lies 90° to the right.
    d = run(view((800.0, 0.0), [], theta=math.pi / 2), params)
    assert d.trace["theta_dtg_rad"] == pytest.approx(-90 * DEG)
    assert d.vl_mm_s > d.vr_mm_s


def test_wheel_limit_scales_both_wheels_and_keeps_the_turn(params):
    vl, vr = wheel_speeds(120.0, 60 * DEG, params)
    free = params.replace(wheel_max_mm_s=10_000.0)
    fl, fr = wheel_speeds(120.0, 60 * DEG, free)
    assert max(abs(vl), abs(vr)) == pytest.approx(params.wheel_max_mm_s)
    assert vl / vr == pytest.approx(fl / fr)
    assert fr - fl == pytest.approx(params.turn_gain_per_s * 60 * DEG * params.wheel_base_mm)


def test_goal_reached_or_absent_stops(params):
    at_goal = run(view((40.0, 0.0), [], goal_radius=30.0), params)  # r = 10 mm < 20 mm
    assert (at_goal.ctrl, at_goal.vl_mm_s, at_goal.vr_mm_s) == ("stop", 0.0, 0.0)
    assert at_goal.trace["goal_dist_mm"] == pytest.approx(10.0)
    no_goal = run(view(None, [at_bearing(10, 200)]), params)
    assert (no_goal.ctrl, no_goal.vl_mm_s, no_goal.vr_mm_s) == ("stop", 0.0, 0.0)


# --- Speed laws (2.5.2) ---------------------------------------------------------------

def test_cos_speed_law_saturates_at_80_degrees_and_keeps_moving(params):
    p = params.replace(min_speed_mm_s=0.0, max_speed_mm_s=1000.0, speed_gain_per_s=0.5)
    expected = 0.5 * 400.0 * math.cos(80 * DEG)
    assert distance_cos_speed(400.0, 90 * DEG, p) == pytest.approx(expected)
    assert distance_cos_speed(400.0, -85 * DEG, p) == pytest.approx(expected)
    assert 0 < expected < 0.2 * 0.5 * 400.0
    assert distance_cos_speed(400.0, 0.0, p) == pytest.approx(200.0)


def test_speed_laws_through_decide(params):
    goal_left = (300.0, 300.0)   # r = 394 mm, bearing 45°
    r = math.hypot(300, 300) - 30
    p = dict(min_speed_mm_s=0.0, max_speed_mm_s=1000.0, wheel_max_mm_s=10_000.0)
    assert run(view(goal_left, []), params, speed_law="constant", **p).trace["v_mm_s"] == 1000.0
    assert run(view(goal_left, []), params, speed_law="distance", **p).trace["v_mm_s"] == pytest.approx(0.5 * r)
    assert run(view(goal_left, []), params, speed_law="distance_cos", **p).trace["v_mm_s"] == \
        pytest.approx(0.5 * r * math.cos(45 * DEG))


# --- Arbitration (2.4.3, 2.5.1) -------------------------------------------------------

def figure_2_10():
    """Robot moving parallel to a wall on its right; the goal is behind the wall."""
    wall = [(-200.0, -150.0), (400.0, -150.0), (400.0, -250.0), (-200.0, -250.0)]
    outline = np.vstack([np.linspace(p, q, 60, endpoint=False) for p, q in zip(wall, wall[1:] + wall[:1])])
    return view((300.0, -600.0), [Obstacle(x_mm=100.0, y_mm=-200.0, radius_mm=140.0, contour_mm=outline)])


def test_figure_2_10_original_ignores_the_obstacle_modified_does_not(params):
    params = params.replace(proximity_none_mm=0.0)   # the weights of 2.17 / 2.5.1 alone
    original = run(figure_2_10(), params, obstacle_model="closest_point", arbitration="original")
    modified = run(figure_2_10(), params, obstacle_model="closest_point", arbitration="modified")
    assert original.trace["obs_point_mm"] == pytest.approx([0.0, -150.0])
    assert original.trace["weight_oa"] == pytest.approx(0.0)
    goal_bearing = math.atan2(-600, 300)
    assert modified.trace["weight_oa"] == pytest.approx(1 - abs(-90 * DEG - goal_bearing) / (90 * DEG))
    assert modified.trace["weight_oa"] > 0.6
    # Original turns hard toward the goal (into the wall); modified turns much less.
    assert original.trace["theta_ref_rad"] < modified.trace["theta_ref_rad"] < 0
    assert abs(modified.trace["theta_ref_rad"]) < 0.5 * abs(original.trace["theta_ref_rad"])


def test_arbitration_weights_by_formula():
    assert arbitration.original_weight(0.0) == 1.0
    assert arbitration.original_weight(45 * DEG) == pytest.approx(0.5)
    assert arbitration.original_weight(-90 * DEG) == 0.0
    assert arbitration.modified_weight(20 * DEG, 20 * DEG) == 1.0
    assert arbitration.modified_weight(170 * DEG, -170 * DEG) == pytest.approx(1 - 20 / 90)  # wraps
    assert arbitration.modified_weight(90 * DEG, 0.0) == 0.0
    assert arbitration.combine(1.0, -1.0, 0.5, 1.0) == pytest.approx(0.0)
    assert arbitration.combine(1.0, 0.0, 0.5, 2.0) == pytest.approx(0.25)


def test_goal_distance_rule_switches_oa_off_when_goal_is_nearer(params):
    # Goal 150 mm ahead (edge 30 mm from the robot's edge), obstacle point 300 mm ahead behind it (figure 2.12).
    scene = view((150.0, 0.0), [at_bearing(5, 300)], goal_radius=30.0)
    without = run(scene, params, goal_distance_rule=False, arbitration="modified")
    with_rule = run(scene, params, goal_distance_rule=True, arbitration="modified")
    assert without.trace["weight_oa"] > 0.9
    assert with_rule.trace["weight_oa"] == 0.0
    assert with_rule.trace["theta_ref_rad"] == pytest.approx(0.0)
    # The obstacle nearer than the goal: the rule does not apply.
    nearer = run(view((600.0, 0.0), [at_bearing(5, 300)]), params, goal_distance_rule=True)
    assert nearer.trace["weight_oa"] > 0.9


@pytest.mark.parametrize("model", ["closest_point", "pies", "circles"])
def test_goal_distance_rule_measures_both_distances_from_the_robots_edge(params, model):
    """Robot radius 90 mm, goal 300 mm ahead with radius 30: the goal's edge is 180 mm from the
    robot's edge (270 from its centre). Measured from the centre on one side only, the rule
    would give the other answer in each case (thesis 2.5.1, figure 2.12)."""
    p = dict(goal_distance_rule=True, arbitration="modified", obstacle_model=model)
    # Obstacle 220 mm from the robot's edge (310 from its centre): the goal is nearer, OA is off.
    # (The goal from the centre, 270 mm, would not be nearer.)
    behind = run(view((300.0, 0.0), [at_bearing(5, ROBOT_R + 220)]), params, **p)
    assert behind.trace["weight_oa"] == 0.0
    # Obstacle 150 mm from the robot's edge (240 from its centre): the obstacle is nearer, OA stays.
    # (The obstacle from the centre, 240 mm, would be farther than the goal's 180.)
    before = run(view((300.0, 0.0), [at_bearing(5, ROBOT_R + 150)]), params, **p)
    assert before.trace["weight_oa"] > 0.9


def test_squared_weights_follow_the_printed_equation(params):
    scene = view((1000.0, 0.0), [at_bearing(45, 200)])
    d1 = run(scene, params, arbitration="original", weight_exponent=1.0, obstacle_model="closest_point")
    d2 = run(scene, params, arbitration="original", weight_exponent=2.0, obstacle_model="closest_point")
    assert d1.trace["weight_oa"] == pytest.approx(0.5) == d2.trace["weight_oa"]
    assert d1.trace["theta_ref_rad"] == pytest.approx(0.5 * -45 * DEG)
    assert d2.trace["theta_ref_rad"] == pytest.approx(0.25 * -45 * DEG)


# --- Obstacle models (2.5.3) ----------------------------------------------------------

def test_pie_model_takes_the_largest_turn_on_the_side_of_the_closest_point(params):
    obstacles = [at_bearing(60, 130), at_bearing(10, 300), at_bearing(-5, 250), at_bearing(35, 320)]
    scene = view((1000.0, 0.0), obstacles)
    v = pies(scene, params, goal_side=1.0)
    assert v.bearing_rad == pytest.approx(10 * DEG)           # not -5° on the other side
    assert v.nearest_distance_mm == pytest.approx(130 - ROBOT_R)
    assert v.distance_mm == pytest.approx(300 - ROBOT_R)
    assert closest_point(scene, params, 1.0).bearing_rad == pytest.approx(60 * DEG)
    d = run(scene, params, obstacle_model="pies", oa_gain=1.0)
    assert d.trace["theta_oa_rad"] == pytest.approx(-80 * DEG)
    assert run(scene, params, obstacle_model="closest_point").trace["theta_oa_rad"] == pytest.approx(-30 * DEG)


def test_pie_model_keeps_the_closest_point_within_a_pie(params):
    # Two points in the same 15° pie: the nearer one represents it even though the other is more frontal.
    scene = view((1000.0, 0.0), [at_bearing(14, 120), at_bearing(1, 300)])
    assert pies(scene, params, 1.0).bearing_rad == pytest.approx(14 * DEG)


def test_circles_model_uses_centre_distance_minus_both_radii(params):
    big = Obstacle(x_mm=300.0, y_mm=100.0, radius_mm=80.0)
    small = Obstacle(x_mm=200.0, y_mm=-250.0, radius_mm=20.0)
    d = run(view((1000.0, 0.0), [big, small]), params, obstacle_model="circles")
    assert d.trace["obs_dist_mm"] == pytest.approx(math.hypot(300, 100) - 80 - ROBOT_R)
    assert d.trace["obs_point_mm"] == [300.0, 100.0]


def test_sensor_range_excludes_points_behind_and_beyond(params):
    behind = [at_bearing(135, 150), at_bearing(-100, 150), at_bearing(180, 120)]
    far = [at_bearing(0, params.sensor_range_mm + 5)]  # beyond range, even to the circles' edge
    for model in ("closest_point", "pies", "circles"):
        d = run(view((1000.0, 0.0), behind + far), params, obstacle_model=model)
        assert d.trace["obs_point_mm"] is None, model
        assert d.trace["weight_oa"] == 0.0 and d.trace["theta_ref_rad"] == 0.0
    edge = run(view((1000.0, 0.0), [at_bearing(0, params.sensor_range_mm - 1)]), params)
    assert edge.trace["obs_point_mm"] is not None


# --- Classical baseline (1.2.4.4, 2.3.3) ------------------------------------------------

def test_classical_sums_forces_and_steers_along_the_resultant(params):
    # Two obstacles flanking the path: their sideways pushes cancel, the backward pushes add up.
    pair = [at_bearing(40, 200), at_bearing(-40, 200)]
    nav = get_navigator("classical")
    d = nav(view((1000.0, 0.0), pair), params, NavigatorState(), 0.0)
    assert d.trace["obs_ftheta"] == pytest.approx(0.0, abs=1e-12)
    single = layers.obstacle_force(200 - ROBOT_R, 40 * DEG, params.repulsion_a_mm2)[0]
    assert d.trace["obs_fr"] == pytest.approx(2 * single)
    assert d.trace["theta_ref_rad"] == pytest.approx(0.0, abs=1e-12)
    free = nav(view((1000.0, 0.0), []), params.replace(max_speed_mm_s=10_000.0), NavigatorState(), 0.0)
    assert free.trace["v_mm_s"] == pytest.approx(params.speed_gain_per_s * 970.0)
    # A strong obstacle ahead-left pushes the resultant to the right.
    d = nav(view((1000.0, 0.0), [at_bearing(20, 100)]), params, NavigatorState(), 0.0)
    assert d.trace["theta_ref_rad"] < 0 and d.vl_mm_s > d.vr_mm_s


# --- Perception -----------------------------------------------------------------------

def test_from_poses_finds_the_robot_and_treats_other_robots_as_obstacles():
    poses = FieldPoses(seq=1, stamp_ns=5, robots=[
        RobotPose(id=1, x_mm=100.0, y_mm=50.0, theta_rad=0.3),
        RobotPose(id=2, x_mm=400.0, y_mm=50.0, theta_rad=0.0),
        RobotPose(id=3, x_mm=0.0, y_mm=0.0, theta_rad=0.0, missing=True)],
        goal=Goal(x_mm=600.0, y_mm=0.0, radius_mm=25.0),
        obstacles=[Obstacle(x_mm=300.0, y_mm=-100.0, radius_mm=40.0, contour_mm=[[260.0, -100.0], [300.0, -60.0]])])
    p = Perception.from_poses(poses, 1)
    assert p.robot_xy_mm == (100.0, 50.0) and p.robot_theta_rad == 0.3
    assert p.goal_xy_mm == (600.0, 0.0) and p.goal_radius_mm == 25.0
    assert len(p.obstacles) == 2 and p.obstacles[1].x_mm == 400.0
    points, owners = p.outline_points()
    assert len(points) > 2 and set(owners.tolist()) == {0, 1}
    assert Perception.from_poses(poses, 3) is None      # missing
    assert Perception.from_poses(poses, 9) is None      # not seen
    poses.valid = False
    assert Perception.from_poses(poses, 1) is None


SCENE = textwrap.dedent("""
    name = "t"
    [robot]
    x_mm = -400.0
    y_mm = 0.0
    theta_deg = 0.0
    [goal]
    x_mm = 600.0
    y_mm = 0.0
    [[obstacles]]
    shape = "circle"
    center_mm = [0.0, 0.0]
    radius_mm = 100.0
    velocity_mm_s = [0.0, 100.0]
    [[obstacles]]
    shape = "rect"
    center_mm = [300.0, 300.0]
    size_mm = [200.0, 100.0]
""")


def test_from_scene_moves_obstacles_and_keeps_circles(params):
    import tomllib
    scene = parse_scene(tomllib.loads(SCENE), "t.toml")
    robot = scene.robots[0]
    p0 = Perception.from_scene(scene, robot, 0.0)
    p2 = Perception.from_scene(scene, robot, 2.0)
    assert (p0.obstacles[0].x_mm, p0.obstacles[0].y_mm, p0.obstacles[0].radius_mm) == (0.0, 0.0, 100.0)
    assert p2.obstacles[0].y_mm == pytest.approx(200.0)
    assert p0.obstacles[1].radius_mm == pytest.approx(math.sqrt(200 * 100 / math.pi))
    # At t=0 the circle is straight ahead; its outline has no point exactly on the heading
    # line, so the robot turns away from the nearest sampled point, whichever side it is on.
    d = decide(p0, params, NavigatorState(), 0.0)
    assert d.trace["obs_dist_mm"] == pytest.approx(400 - 100 - ROBOT_R, abs=0.5)
    px, py = d.trace["obs_point_mm"]
    point_bearing = math.atan2(py, px + 400.0)
    assert 0 < abs(point_bearing) < 5 * DEG
    assert d.trace["theta_oa_rad"] == pytest.approx(-math.copysign(90 * DEG - abs(point_bearing), point_bearing))
    assert d.trace["weight_oa"] > 0.9
    # Two seconds later the circle has moved up out of the way: only the goal pulls.
    later = decide(p2, params, NavigatorState(), 2.0)
    assert later.trace["obs_point_mm"] is None or later.trace["weight_oa"] < d.trace["weight_oa"]


# --- Trace, registry, params ------------------------------------------------------------

def test_trace_has_exactly_the_controller_trace_fields_and_encodes(params):
    for name in list_navigators():
        for goal in ((800.0, 100.0), None):
            d = get_navigator(name)(view(goal, [at_bearing(10, 200)]), params, NavigatorState(), 0.0)
            assert set(d.trace) == set(TRACE_FIELDS), name
            msg = d.trace_message(seq=3, stamp_ns=7, robot_id=1)
            assert isinstance(msg, ControllerTrace) and encode(msg)


def test_builtin_navigators_and_the_thesis_combination(params):
    assert {"thesis", "layered", "original", "closest_point", "classical"} <= set(list_navigators())
    d = get_navigator("thesis")(view((800.0, 100.0), []), params.replace(obstacle_model="circles"),
                                NavigatorState(), 0.0)
    assert d.trace["variant"] == "thesis(pies,modified+goal_rule,distance_cos)"
    assert get_navigator("layered")(view((800.0, 100.0), []), params, NavigatorState(), 0.0).trace["variant"] \
        == "layered(pies,modified+goal_rule,distance_cos)"
    with pytest.raises(NavigatorError, match="unknown navigator 'nope'"):
        get_navigator("nope")


PLUGIN = textwrap.dedent("""
    from fieldnav.services.planner.controller import Decision, empty_trace

    def spin(perception, params, state, now_s):
        state.memory["calls"] = state.memory.get("calls", 0) + 1
        trace = empty_trace("spin")
        trace.update(vl_mm_s=-50.0, vr_mm_s=50.0)
        return Decision(-50.0, 50.0, "drive", trace)
""")


def test_plugin_loads_from_a_module_path_and_from_a_file(tmp_path, monkeypatch, params):
    (tmp_path / "my_navs.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    state = NavigatorState()
    by_module = get_navigator("my_navs:spin")
    assert by_module(view((800.0, 0.0), []), params, state, 1.5).vr_mm_s == 50.0
    by_file = get_navigator(f"{tmp_path / 'my_navs.py'}:spin")
    by_file(view((800.0, 0.0), []), params, state, 1.6)
    assert state.memory["calls"] == 2
    with pytest.raises(NavigatorError, match="has no attribute 'fly'"):
        get_navigator("my_navs:fly")
    with pytest.raises(NavigatorError, match="module 'no_such_mod' not found"):
        get_navigator("no_such_mod:spin")
    with pytest.raises(NavigatorError, match="not found"):
        get_navigator(f"{tmp_path / 'absent.py'}:spin")


def test_params_replace_validates_names_and_values(params):
    assert params.replace(oa_gain=2).oa_gain == 2.0
    assert params.oa_gain == 1.0   # frozen: the original is untouched
    with pytest.raises(ParamsError, match="params.replace: oa_gian: unknown field"):
        params.replace(oa_gian=2.0)
    with pytest.raises(ParamsError, match="speed_law: must be one of"):
        params.replace(speed_law="warp")
    with pytest.raises(ParamsError, match="sensor_range_mm: must be > 0"):
        params.replace(sensor_range_mm=-1)
    with pytest.raises(ParamsError, match="goal_distance_rule: expected true or false"):
        params.replace(goal_distance_rule=1)
    with pytest.raises(ParamsError, match="min_speed_mm_s: must be <= max_speed_mm_s"):
        params.replace(min_speed_mm_s=500.0)


def test_load_params_overlays_a_user_file_and_names_file_and_field(tmp_path):
    good = tmp_path / "mine.toml"
    good.write_text('obstacle_model = "circles"\nturn_gain_per_s = 3\n')
    p = load_params(good)
    assert (p.obstacle_model, p.turn_gain_per_s, p.pie_width_deg) == ("circles", 3.0, load_params().pie_width_deg)
    bad = tmp_path / "bad.toml"
    bad.write_text('wheel_base_mm = "wide"\n')
    with pytest.raises(ParamsError, match=r"bad.toml: wheel_base_mm: expected a number"):
        load_params(bad)
    bad.write_text('wheelbase = 1.0\n')
    with pytest.raises(ParamsError, match=r"bad.toml: wheelbase: unknown field"):
        load_params(bad)
    with pytest.raises(ParamsError, match="file not found"):
        load_params(tmp_path / "absent.toml")


def test_state_records_decisions(params):
    state = new_state()
    for t in (0.0, 0.1, 0.2):
        decide(view((800.0, 0.0), []), params, state, t)
    assert state.decisions == 3 and state.last_decision_s == 0.2


def test_malformed_contour_is_a_clear_error():
    bad = view((800.0, 0.0), [Obstacle(x_mm=0.0, y_mm=0.0, radius_mm=5.0, contour_mm=[[1.0, 2.0, 3.0], [4.0]])])
    with pytest.raises(ValueError, match=r"obstacles\[0\].contour_mm: expected a list of \[x, y\] points"):
        bad.outline_points()


# --- Proximity (4.2.2, 2.5.2) -----------------------------------------------------------

def test_near_wall_the_obstacle_weight_is_at_least_the_proximity_floor(params):
    """Figure 2.10's wall 60 mm from the robot's edge: the original weight alone is 0,
    the proximity floor makes it (160 - 60) / (160 - 40)."""
    near = run(figure_2_10(), params, obstacle_model="closest_point", arbitration="original")
    assert near.trace["weight_oa"] == pytest.approx((160 - 60) / (160 - 40))
    off = run(figure_2_10(), params.replace(proximity_none_mm=0.0), obstacle_model="closest_point",
              arbitration="original")
    assert off.trace["weight_oa"] == 0.0


def test_speed_is_capped_near_an_obstacle(params):
    from fieldnav.services.planner.speed_laws import proximity_speed_cap
    assert proximity_speed_cap(10.0, params) == params.min_speed_mm_s
    assert proximity_speed_cap(55.0, params) == pytest.approx(
        params.min_speed_mm_s + (params.max_speed_mm_s - params.min_speed_mm_s) * 0.5)
    assert proximity_speed_cap(500.0, params) == params.max_speed_mm_s
    assert proximity_speed_cap(10.0, params.replace(slowdown_full_mm=0.0)) == params.max_speed_mm_s
    near = run(figure_2_10(), params, obstacle_model="closest_point")
    assert near.trace["v_mm_s"] <= proximity_speed_cap(60.0, params) + 1e-9


def test_proximity_ranges_are_validated(params):
    from fieldnav.services.planner.params import ParamsError
    with pytest.raises(ParamsError, match="proximity_none_mm: must be > proximity_full_mm"):
        params.replace(proximity_full_mm=100.0, proximity_none_mm=50.0)
    with pytest.raises(ParamsError, match="slowdown_full_mm: must be > slowdown_stop_mm"):
        params.replace(slowdown_stop_mm=100.0, slowdown_full_mm=50.0)


def test_sliding_along_a_wall_is_slowed_by_the_nearest_point_not_the_pie_representative(params):
    """A wall 10 mm from the body along the whole left side: the pie model steers by a
    representative point far ahead, but the proximity floor and the speed cap must read
    the nearest point (a wall slid along at full speed is soon touched)."""
    wall_y = 90.0 + 10.0
    outline = [[x, wall_y + dy] for x in range(-400, 1201, 10) for dy in (0.0, 40.0)]
    wall = Obstacle(x_mm=400.0, y_mm=wall_y + 20.0, radius_mm=400.0, contour_mm=outline)
    pies = params.replace(obstacle_model="pies", max_speed_mm_s=130.0)
    d = get_navigator("layered")(view((1500.0, 60.0), [wall]), pies, new_state(), 0.0)
    assert d.trace["obs_dist_mm"] > 10.0 + 1.0            # the representative is not the nearest point
    assert d.trace["v_mm_s"] <= proximity_speed_cap(10.0, pies) + 1e-6
    assert d.trace["weight_oa"] >= arbitration.proximity_floor(10.0, pies.proximity_full_mm, pies.proximity_none_mm)
